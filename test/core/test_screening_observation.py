"""The screener observation model responds to area, distance and bearing as designed."""

import math

import numpy as np
import pytest

from seeknet_core.screening.observation import (
    ScreenerConfig,
    facing_angle,
    observe,
    region_pixels,
    view_quality,
)

SCREENER = ScreenerConfig(
    name="s",
    marker="flush",
    region_top=0.25,
    min_pixels=100.0,
    full_pixels=300.0,
    full_distance=2.0,
    max_distance=6.0,
    full_facing=math.radians(30.0),
    max_facing=math.radians(90.0),
    gain=2.0,
    bias=0.5,
    noise_std=0.0,
)
GOOD = {"pixels": 300.0, "distance": 1.0, "facing": 0.0}


def quality(pixels=GOOD["pixels"], distance=GOOD["distance"], facing=GOOD["facing"]):
    return float(
        view_quality(SCREENER, np.array([pixels]), np.array([distance]), np.array([facing]))[0]
    )


def test_area_ramp():
    assert quality(pixels=50.0) == 0.0
    assert quality(pixels=100.0) == 0.0
    assert quality(pixels=200.0) == pytest.approx(0.5)
    assert quality(pixels=300.0) == 1.0
    assert quality(pixels=5000.0) == 1.0


def test_distance_ramp():
    assert quality(distance=0.5) == 1.0
    assert quality(distance=2.0) == 1.0
    assert quality(distance=5.0) == pytest.approx(0.25)
    assert quality(distance=6.0) == 0.0
    assert quality(distance=9.0) == 0.0


def test_bearing_ramp_is_symmetric_and_zero_from_behind():
    assert quality(facing=math.radians(20.0)) == 1.0
    assert quality(facing=math.radians(60.0)) == pytest.approx(0.5)
    assert quality(facing=-math.radians(60.0)) == pytest.approx(0.5)
    assert quality(facing=math.radians(90.0)) == 0.0
    assert quality(facing=math.pi) == 0.0


def test_ramps_multiply():
    assert quality(pixels=200.0, distance=5.0, facing=math.radians(60.0)) == pytest.approx(
        0.5 * 0.25 * 0.5
    )


def test_scores_without_noise_are_signal_plus_bias_and_nan_when_unseen():
    present = np.array([True, False, True, False])
    q = np.array([1.0, 1.0, 0.5, 0.0])
    scores = observe(SCREENER, present, q, np.random.default_rng(0))
    np.testing.assert_allclose(scores[:3], [2.0 + 0.5, -2.0 + 0.5, 1.0 + 0.5])
    assert np.isnan(scores[3])


def test_noise_and_bias_statistics():
    noisy = ScreenerConfig(**{**SCREENER.__dict__, "noise_std": 1.5, "bias": -0.7})
    n = 20000
    rng = np.random.default_rng(3)
    q = np.full(n, 0.8)
    positives = observe(noisy, np.ones(n, bool), q, rng)
    negatives = observe(noisy, np.zeros(n, bool), q, rng)
    # Separation 2 * q * gain; the midpoint is the bias; spread is noise_std.
    assert positives.mean() - negatives.mean() == pytest.approx(2 * 0.8 * 2.0, abs=0.06)
    assert 0.5 * (positives.mean() + negatives.mean()) == pytest.approx(-0.7, abs=0.03)
    assert positives.std() == pytest.approx(1.5, rel=0.03)


def test_noise_stream_does_not_depend_on_visibility():
    noisy = ScreenerConfig(**{**SCREENER.__dict__, "noise_std": 1.0})
    present = np.array([True, True])
    a = observe(noisy, present, np.array([1.0, 1.0]), np.random.default_rng(7))
    b = observe(noisy, present, np.array([0.0, 1.0]), np.random.default_rng(7))
    assert a[1] == b[1] and np.isnan(b[0])


def test_region_pixels_counts_only_the_top_of_the_amodal_box():
    mask = np.zeros((100, 50), bool)
    mask[20:80, 10:20] = True  # 60 rows x 10 columns visible
    box = np.array([5.0, 20.0, 25.0, 100.0])  # amodal figure 80 px tall, legs below the mask
    assert region_pixels(mask, box, 1.0) == 600
    assert region_pixels(mask, box, 0.25) == 20 * 10  # rows 20..39
    # A head hidden behind something: no visible pixels in the face region.
    mask[20:40] = False
    assert region_pixels(mask, box, 0.25) == 0
    # Boxes partly outside the image are clipped.
    assert region_pixels(mask, np.array([0.0, -50.0, 10.0, 150.0]), 1.0) == 400


def test_facing_angle():
    person = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    heading = np.array([0.0, math.pi, math.pi / 2, -3 * math.pi / 4])
    camera = np.array([2.0, 0.0])
    angles = facing_angle(person, heading, camera)
    # Facing the camera; back turned; camera to the right side; (1,1) facing back toward -x/-y
    # while the camera is at direction atan2(-1, 1) = -pi/4: difference pi/2.
    np.testing.assert_allclose(angles, [0.0, math.pi, math.pi / 2, math.pi / 2], atol=1e-12)


@pytest.mark.parametrize(
    "field, value",
    [
        ("marker", "fever"),
        ("region_top", 0.0),
        ("min_pixels", 400.0),
        ("max_distance", 1.0),
        ("max_facing", 4.0),
        ("gain", 0.0),
        ("noise_std", -1.0),
    ],
)
def test_bad_screener_config_is_rejected(field, value):
    with pytest.raises(ValueError):
        ScreenerConfig(**{**SCREENER.__dict__, field: value})
