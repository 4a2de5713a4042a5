"""Late fusion, screening confidence and Acc_C19 against hand-computed values."""

import math

import numpy as np
import pytest

from seeknet_core.records import GT_PERSON_DTYPE
from seeknet_core.screening.ensemble import (
    PersonViews,
    ScreeningConfig,
    ScreeningState,
    person_views,
)
from seeknet_core.screening.fusion import (
    fuse,
    observed_markers,
    screening_confidence,
    screening_outcome_correct,
    sigmoid,
    temporal_mean,
)
from seeknet_core.screening.observation import ScreenerConfig

NAN = float("nan")
PAIR_MARKERS = ("cough", "cough", "flush", "flush", "mask_worn", "mask_worn")


def test_temporal_mean_is_quality_weighted():
    # Frames (q, s): (1.0, 2.0) and (0.25, -2.0) -> (2.0 - 0.5) / 1.25 = 1.2.
    means = temporal_mean(np.array([[2.0 - 0.5, 0.0]]), np.array([[1.25, 0.0]]))
    assert means[0, 0] == pytest.approx(1.2)
    assert np.isnan(means[0, 1])


def test_fuse_adds_observed_screeners_to_the_prior_log_odds():
    means = np.array([[1.0, NAN, 0.5, -2.0, NAN, NAN], [NAN] * 6])
    fused = fuse(means, PAIR_MARKERS, prior=0.5)
    np.testing.assert_allclose(fused, [[1.0, -1.5, 0.0], [0.0, 0.0, 0.0]])
    fused = fuse(means, PAIR_MARKERS, prior=0.25)
    np.testing.assert_allclose(fused[1], [math.log(1 / 3)] * 3)
    np.testing.assert_allclose(fused[0], np.array([1.0, -1.5, 0.0]) + math.log(1 / 3))
    np.testing.assert_array_equal(
        observed_markers(means, PAIR_MARKERS), [[True, True, False], [False, False, False]]
    )


def test_fuse_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match="mean_scores"):
        fuse(np.zeros((2, 3)), PAIR_MARKERS, prior=0.5)
    with pytest.raises(ValueError, match="prior"):
        fuse(np.zeros((2, 6)), PAIR_MARKERS, prior=1.0)


def test_confidence_is_the_weakest_marker_decision():
    p = np.array([[0.9, 0.2, 0.6], [0.5, 0.99, 0.01]])
    np.testing.assert_allclose(screening_confidence(p), [0.6, 0.5])
    assert sigmoid(np.array([0.0]))[0] == 0.5
    assert sigmoid(np.array([math.log(4.0)]))[0] == pytest.approx(0.8)


def test_outcome_correct():
    # Columns: cough, flush, mask. Symptoms: cough and flush.
    p = np.array(
        [
            [0.9, 0.1, 0.5],  # predicted positive, truth cough -> right
            [0.2, 0.3, 0.9],  # predicted negative, truth negative -> right (mask is no symptom)
            [0.2, 0.3, 0.9],  # predicted negative, truth flush -> wrong
            [0.9, 0.5, 0.5],  # flush never observed -> no outcome -> wrong
        ]
    )
    observed = np.array([[1, 1, 0], [1, 1, 1], [1, 1, 1], [1, 0, 0]], bool)
    truth = np.array([[1, 0, 0], [0, 0, 1], [0, 1, 0], [1, 0, 0]], bool)
    np.testing.assert_array_equal(
        screening_outcome_correct(p, observed, truth, (0, 1)), [True, True, False, False]
    )


def noiseless(bias_cough: float = 0.0) -> ScreeningConfig:
    base = {
        "region_top": 1.0,
        "min_pixels": 0.0,
        "full_pixels": 100.0,
        "full_distance": 2.0,
        "max_distance": 6.0,
        "full_facing": 0.5,
        "max_facing": 1.5,
        "gain": 2.0,
        "noise_std": 0.0,
    }
    return ScreeningConfig(
        screeners=(
            ScreenerConfig(name="c", marker="cough", bias=bias_cough, **base),
            ScreenerConfig(name="f", marker="flush", bias=0.0, **base),
        ),
        threshold=0.8,
    )


def views(ids, pixels, distance, facing, k=2):
    return PersonViews(
        person_ids=np.asarray(ids, np.uint32),
        region_pixels=np.repeat(np.asarray(pixels, float)[:, None], k, axis=1),
        distance=np.asarray(distance, float),
        facing=np.asarray(facing, float),
    )


def test_state_fuses_frames_and_counts_unseen_people_as_wrong():
    config = noiseless(bias_cough=0.5)
    truth = np.array([[1, 0, 0], [0, 0, 0], [0, 1, 0]], bool)
    state = ScreeningState(config, np.array([4, 7, 9]), truth)
    rng = np.random.default_rng(0)
    # Frame 1: person 4 seen perfectly (q = 1), person 7 at half area (q = 0.5), 9 unseen.
    state.observe_frame(views([4, 7, 9], [100, 50, 0], [1, 1, 1], [0, 0, 0]), rng)
    # Frame 2: person 4 again at q = 0.25 (distance 5 m).
    state.observe_frame(views([4], [100], [5.0], [0.0]), rng)
    # Person 4: cough frames 2.5 (q 1) and 0.25*2+0.5 = 1.0 (q 0.25):
    # mean = (2.5 + 0.25) / 1.25 = 2.2; flush: -2 and -0.5 -> (-2 - 0.125) / 1.25 = -1.7.
    # Person 7: cough 0.5*(-2)+0.5 = -0.5; flush -1.0.
    np.testing.assert_allclose(state.mean_scores()[:2], [[2.2, -1.7], [-0.5, -1.0]])
    p = state.probability()
    np.testing.assert_allclose(p[0, :2], sigmoid(np.array([2.2, -1.7])))
    np.testing.assert_allclose(p[2], [0.5, 0.5, 0.5])
    confidence = state.confidence()
    # Column 3 (mask_worn) has no screener: stays at the prior, confidence 0.5 for everyone.
    np.testing.assert_allclose(confidence, [0.5, 0.5, 0.5])
    np.testing.assert_array_equal(state.correct(), [True, True, False])
    assert state.acc_c19() == pytest.approx(2 / 3)
    np.testing.assert_array_equal(state.frames_observed[:, 0], [2, 1, 0])


def test_screened_uses_lambda_on_the_weakest_marker():
    base = noiseless()
    config = ScreeningConfig(
        screeners=(
            *base.screeners,
            ScreenerConfig(**{**base.screeners[0].__dict__, "name": "m", "marker": "mask_worn"}),
        ),
        threshold=0.8,
    )
    truth = np.array([[1, 0, 1], [0, 0, 0]], bool)
    state = ScreeningState(config, np.array([0, 1]), truth)
    # Person 0 at q = 1: |2| log-odds on every marker -> confidence sigmoid(2) = 0.881 > 0.8.
    # Person 1 at q = 0.5: |1| -> sigmoid(1) = 0.731 < 0.8.
    state.observe_frame(views([0, 1], [100, 50], [1, 1], [0, 0], k=3), np.random.default_rng(0))
    np.testing.assert_allclose(state.confidence(), sigmoid(np.array([2.0, 1.0])))
    np.testing.assert_array_equal(state.screened(), [True, False])


def test_a_screened_person_is_frozen_and_stays_screened():
    config = noiseless()
    truth = np.array([[1, 0, 0]], bool)
    base = noiseless().screeners[0].__dict__
    config = ScreeningConfig(
        screeners=(
            *config.screeners,
            ScreenerConfig(**{**base, "name": "m", "marker": "mask_worn"}),
        ),
        threshold=0.8,
    )
    state = ScreeningState(config, np.array([0]), truth)
    rng = np.random.default_rng(0)
    state.observe_frame(views([0], [100], [1], [0], k=3), rng)  # q = 1: screened (0.881)
    assert state.screened().tolist() == [True]
    frozen = state.mean_scores().copy()
    # A later poor view would pull the mean down; it is not added any more.
    used = state.observe_frame(views([0], [10], [5.5], [1.4], k=3), rng)
    assert used.max() == 0.0
    np.testing.assert_array_equal(state.mean_scores(), frozen)
    assert state.screened().tolist() == [True] and state.frames_observed.max() == 1


def test_undetected_people_are_not_screened_and_strangers_are_ignored():
    config = noiseless()
    state = ScreeningState(config, np.array([1, 2]), np.zeros((2, 3), bool))
    used = state.observe_frame(
        views([1, 2, 99], [100, 100, 100], [1, 1, 1], [0, 0, 0]),
        np.random.default_rng(0),
        detected=np.array([True, False, True]),
    )
    np.testing.assert_array_equal(used[:, 0], [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(state.frames_observed[:, 0], [1, 0])


def test_default_ensemble_rewards_closer_frontal_views():
    config = ScreeningConfig()
    n = 400
    truth = np.random.default_rng(1).random((n, 3)) < 0.4
    results = {}
    for label, distance, facing in (("far_side", 4.0, 1.2), ("close_front", 1.5, 0.1)):
        state = ScreeningState(config, np.arange(n), truth)
        pixels = np.full((n, len(config.screeners)), 2000.0)
        view = PersonViews(np.arange(n, dtype=np.uint32), pixels, np.full(n, distance),
                           np.full(n, facing))  # fmt: skip
        rng = np.random.default_rng(2)
        for _ in range(5):
            state.observe_frame(view, rng)
        results[label] = (state.confidence().mean(), state.acc_c19())
    assert results["close_front"][0] > results["far_side"][0] + 0.1
    assert results["close_front"][1] > results["far_side"][1] + 0.1
    assert results["close_front"][1] > 0.8


def test_person_views_from_ground_truth_rows():
    config = noiseless()
    rows = np.zeros(2, GT_PERSON_DTYPE)
    rows["person_id"] = [3, 5]
    rows["x_min"], rows["y_min"], rows["x_max"], rows["y_max"] = [0, 0], [10, 0], [10, 0], [50, 0]
    rows["visible_fraction"] = [0.5, 0.0]
    rows["distance"] = [2.0, 3.0]
    rows["map_x"], rows["map_y"] = [1.0, 0.0], [0.0, 3.0]
    mask = np.zeros((60, 20), bool)
    mask[10:30, 0:5] = True
    v = person_views(config, rows, {3: mask}, np.array([math.pi, 0.0]), np.array([0.0, 0.0]))
    np.testing.assert_array_equal(v.person_ids, [3, 5])
    np.testing.assert_array_equal(v.region_pixels, [[100, 100], [0, 0]])
    # Person 3 at (1, 0) faces -x, toward the camera at the origin; person 5 at (0, 3) faces +x,
    # the camera is straight below it: facing angle pi/2.
    np.testing.assert_allclose(v.facing, [0.0, math.pi / 2], atol=1e-12)
    with pytest.raises(ValueError, match="headings"):
        person_views(config, rows, {}, np.zeros(3), np.zeros(2))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"threshold": 0.4}, "threshold"),
        ({"prior": 0.0}, "prior"),
        ({"symptom_markers": ("fever",)}, "symptom_markers"),
        ({"screeners": ()}, "screeners"),
    ],
)
def test_bad_screening_config(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ScreeningConfig(**kwargs)
