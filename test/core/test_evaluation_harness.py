"""The harness's configuration, per-episode records, curves and run notes."""

import math

import numpy as np
import pytest

from seeknet_core.evaluation.cli import curve_rows, notes, trajectory_runs
from seeknet_core.evaluation.harness import TABLE1_CELLS, EpisodeResult, EvalConfig


def test_table1_cells_cover_both_trainings_every_testing_path_and_seeknet_seeknet():
    assert len(TABLE1_CELLS) == 11
    assert ("ShortestPath", "Greedy") in TABLE1_CELLS and ("Passive", "SeekNet") in TABLE1_CELLS
    assert TABLE1_CELLS[-1] == ("SeekNet", "SeekNet")


def test_default_config_puts_frames_on_the_paper_horizons():
    config = EvalConfig()
    assert config.dt == 0.04 and config.steps == 125  # 5 s
    assert [round(h / config.dt) for h in config.horizons] == [2, 4, 8, 25, 75, 125]
    assert len(config.episode_seeds()) == 200  # 100 per family, families 5 and 6
    assert config.episode_seeds()[:2] == [(5, 0), (5, 1)]
    assert config.perception_checkpoint("ShortestPath").endswith("perception_shortestpath.pt")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"horizons": (0.05,)}, "whole number"),
        ({"families": (7,)}, "families"),
        ({"table1_cells": (("Passive", "Teleport"),)}, "testing"),
        ({"dt": 0.5}, "dt"),
        ({"episodes_per_family": 0}, "episodes_per_family"),
    ],
)
def test_bad_config(kwargs, match):
    with pytest.raises(ValueError, match=match):
        EvalConfig(**kwargs)


def episode(training="ShortestPath", testing="SeekNet", seed=0, accuracy=(0.5, 0.5, 1.0)):
    n = len(accuracy)
    return EpisodeResult(
        training=training, testing=testing, family=5, seed=seed, acc_cls=0.5, miou=0.6,
        visible_miou=0.7, targets=2, times=np.arange(n) * 0.04, accuracy=np.array(accuracy),
        target_confidence=np.linspace(0.2, 0.9, n), trajectory=np.zeros((n, 2)),
        tracking={"mota": 0.8, "idf1": 0.9, "hota": 0.7, "id_switches": 1.0},
    )  # fmt: skip


def test_episode_row_reads_horizons_on_exact_frames():
    result = episode()
    assert result.horizon_accuracy(0.08) == 1.0
    assert math.isnan(result.horizon_accuracy(1.0))  # past the end of a 3-frame episode
    row = result.row((0.04, 0.08))
    assert row["acc_40ms"] == 0.5 and row["acc_80ms"] == 1.0
    assert row["delta_80ms"] == pytest.approx(0.5)
    assert row["acc_tr"] == 0.8 and row["idf1"] == 0.9 and math.isnan(row["acc_c19"])


def test_curves_average_episodes_per_cell():
    rows = curve_rows([episode(seed=0), episode(seed=1, accuracy=(1.0, 0.5, 1.0))])
    assert [r["mean"] for r in rows] == pytest.approx([75.0, 50.0, 100.0])
    assert rows[0]["label"] == "ShortestPath/SeekNet"
    assert rows[1]["lo"] == pytest.approx(50.0) and rows[1]["hi"] == pytest.approx(50.0)


def test_trajectory_runs_pick_one_episode_per_testing_path():
    config = EvalConfig(dt=0.04, horizons=(0.04, 0.08))
    n = 51  # 2 s at 0.04 s
    runs = trajectory_runs(
        [
            episode(training="Passive", accuracy=np.ones(n)),
            episode(accuracy=np.ones(n)),
            episode(seed=1, accuracy=np.ones(n)),
            episode(testing="Passive", accuracy=np.ones(n)),
        ],
        config,
    )
    # The ShortestPath-trained cell is preferred; seed 1 is not the first seed.
    assert [r["label"].split(" ")[0] for r in runs] == ["ShortestPath/SeekNet",
                                                         "ShortestPath/Passive"]  # fmt: skip
    assert len(runs[0]["viewpoints"][0]) == 3  # one robot; t = 0, 1, 2 s
    np.testing.assert_allclose(runs[0]["confidences"][0], np.linspace(0.2, 0.9, n)[[0, 25, 50]])


def test_notes_say_when_training_paths_share_a_checkpoint():
    config = EvalConfig(perception_passive="", perception_shortestpath="")
    text = " ".join(notes(config, [("Passive", "Passive"), ("ShortestPath", "SeekNet")]))
    assert "Passive, ShortestPath" in text and "same perception checkpoint" in text
    # distinct checkpoints: only the missing SeekNet/SeekNet row is noted
    (note,) = notes(EvalConfig(), [("Passive", "Passive"), ("ShortestPath", "SeekNet")])
    assert "SeekNet/SeekNet row" in note and "deployed" not in note
    assert "deployed system" in notes(EvalConfig(), [("Default", "SeekNet")])[-1]
    assert not any("SeekNet/SeekNet" in n for n in notes(EvalConfig(), [("SeekNet", "SeekNet")]))


def test_reported_track_boxes_are_clipped_to_the_image_like_the_ground_truth():
    from types import SimpleNamespace

    from seeknet_core.evaluation.harness import FrameRecord, frame_truth
    from seeknet_core.records import GT_PERSON_DTYPE, TRACK_CONFIRMED, TRACK_DTYPE

    people = np.zeros(1, GT_PERSON_DTYPE)
    people["person_id"], people["visible_fraction"] = 4, 0.5
    tracks = np.zeros(1, TRACK_DTYPE)
    tracks["track_id"], tracks["state"] = 9, TRACK_CONFIRMED
    for key, truth, track in zip(("x_min", "y_min", "x_max", "y_max"), (300, 50, 320, 240),
                                 (290, 40, 350, 260), strict=True):  # fmt: skip
        people[key], tracks[key] = truth, track  # the track runs past the right and bottom edges
    frame = SimpleNamespace(people=people, rgb=np.zeros((240, 320, 3), np.uint8))
    truth = frame_truth(FrameRecord(frame, None, np.zeros(0)), tracks, min_visible=0.1)
    np.testing.assert_allclose(truth.gt_boxes, [[300.0, 50.0, 320.0, 240.0]])
    np.testing.assert_allclose(truth.track_boxes, [[290.0, 40.0, 320.0, 240.0]])


def test_the_default_training_column_models_are_the_committed_ones():
    """``seeknet eval`` run from a fresh clone's root finds its perception models."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    config = EvalConfig()
    for path in (config.perception_passive, config.perception_shortestpath,
                 config.perception_seeknet):  # fmt: skip
        assert (root / path).is_file(), path
