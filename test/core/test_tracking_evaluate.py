"""seeknet eval-tracking: MOTChallenge files, simulator detectors and the command line."""

import json
from pathlib import Path

import numpy as np
import pytest

from seeknet_core.errors import UserError
from seeknet_core.tracking.evaluate import (
    DetectionNoiseConfig,
    GoalDriver,
    evaluate_mot,
    evaluate_simulator,
    mot_image_size,
    noisy_detections,
    read_mot,
)
from seeknet_core.tracking.tracker import TrackerConfig, censor_at_border
from seeknet_ros.cli import main


def write_mot(tmp_path, frames=20):
    """Two walking people; det.txt = the gt boxes at confidence 0.9; a static person ignored."""
    gt, det = [], []
    for f in range(1, frames + 1):
        for person, (x, y) in enumerate(((20 + 3 * f, 40), (200 - 3 * f, 50))):
            gt.append(f"{f},{person + 1},{x},{y},30,90,1,1,1.0")
            det.append(f"{f},-1,{x},{y},30,90,0.9,-1,-1,-1")
        gt.append(f"{f},9,280,30,20,60,1,7,1.0")  # class 7: static person, not evaluated
        det.append(f"{f},-1,280,30,20,60,0.9,-1,-1,-1")
    (tmp_path / "gt.txt").write_text("\n".join(gt) + "\n")
    (tmp_path / "det.txt").write_text("\n".join(det) + "\n")
    (tmp_path / "res.txt").write_text(
        "\n".join(r.replace(",1,1,1.0", ",1,-1,-1,-1") for r in gt if ",7," not in r)
    )
    return tmp_path


def test_mot_detections_tracked_and_scored(tmp_path):
    write_mot(tmp_path)
    results = evaluate_mot(
        tmp_path / "gt.txt", tmp_path / "det.txt", None, ["seeknet", "sort"], TrackerConfig()
    )
    ours = next(iter(results["seeknet"].values()))
    # min_hits = 2: both people are reported from the second frame on, 38 of 40 boxes.
    assert ours["mota"] == pytest.approx(38 / 40)
    assert ours["false_positives"] == 0 and ours["id_switches"] == 0  # ignored person: no FP
    # SORT reports every track during its first min_hits frames.
    assert results["sort"]["overall"]["mota"] == pytest.approx(1.0)
    scored = evaluate_mot(tmp_path / "gt.txt", None, tmp_path / "res.txt", [], TrackerConfig())
    assert scored["res"]["overall"]["idf1"] == pytest.approx(1.0)


def test_mot_image_size_from_seqinfo_option_or_box_extent(tmp_path, capsys):
    """A person right of x = 320 is tracked (it was censored at the 320 x 240 default)."""
    seq = tmp_path / "MOT-01"
    (seq / "gt").mkdir(parents=True)
    gt, det = [], []
    for f in range(1, 21):
        for person, x in enumerate((100, 500)):
            gt.append(f"{f},{person + 1},{x},40,30,90,1,1,1.0")
            det.append(f"{f},-1,{x},40,30,90,0.9,-1,-1,-1")
    (seq / "gt" / "gt.txt").write_text("\n".join(gt) + "\n")
    (seq / "det.txt").write_text("\n".join(det) + "\n")
    gt_path, det_path = seq / "gt" / "gt.txt", seq / "det.txt"
    assert mot_image_size(gt_path, det_path) == (
        530, 130, "no seqinfo.ini: the extent of the gt and det boxes"
    )  # fmt: skip
    (seq / "seqinfo.ini").write_text("[Sequence]\nname=MOT-01\nimWidth=640\nimHeight=480\n")
    assert mot_image_size(gt_path, det_path) == (640, 480, str(seq / "seqinfo.ini"))
    assert mot_image_size(gt_path, det_path, (800, 600)) == (800, 600, "--image-size")
    results = evaluate_mot(gt_path, det_path, None, ["seeknet", "sort"], TrackerConfig())
    # min_hits = 2: both people are reported from the second frame on, 38 of 40 boxes.
    assert results["seeknet"]["overall"]["mota"] == pytest.approx(38 / 40)
    assert results["sort"]["overall"]["mota"] == pytest.approx(1.0)
    cut = evaluate_mot(gt_path, det_path, None, ["seeknet"], TrackerConfig(), (320, 240))
    assert cut["seeknet"]["overall"]["mota"] < 0.5
    args = ["eval-tracking", "mot", "--gt", str(gt_path), "--det", str(det_path)]
    assert main([*args, "--image-size", "640", "480"]) == 0
    assert "image size: 640 x 480 px (--image-size)" in capsys.readouterr().out
    (seq / "seqinfo.ini").write_text("[Sequence]\nname=MOT-01\n")
    with pytest.raises(UserError, match="no imWidth and imHeight"):
        mot_image_size(gt_path, det_path)


def test_bad_mot_files_are_user_errors(tmp_path):
    with pytest.raises(UserError, match="no such file"):
        read_mot(tmp_path / "missing.txt")
    (tmp_path / "bad.txt").write_text("1,2,three\n")
    with pytest.raises(UserError, match="numbers"):
        read_mot(tmp_path / "bad.txt")
    (tmp_path / "short.txt").write_text("1,2,3\n")
    with pytest.raises(UserError, match="columns"):
        read_mot(tmp_path / "short.txt")
    write_mot(tmp_path)
    (tmp_path / "det.txt").write_text("1,-1,0,0,10,10,35.2\n")
    with pytest.raises(UserError, match=r"\[0, 1\]"):
        evaluate_mot(tmp_path / "gt.txt", tmp_path / "det.txt", None, ["seeknet"], TrackerConfig())
    with pytest.raises(UserError, match="one"):  # --det and --tracks together
        evaluate_mot(tmp_path / "gt.txt", tmp_path / "det.txt", tmp_path / "det.txt", [],
                     TrackerConfig())  # fmt: skip
    (tmp_path / "empty_gt.txt").write_text("1,1,0,0,10,10,0,1,1\n")  # conf 0: not evaluated
    with pytest.raises(UserError, match="no ground-truth person rows"):
        evaluate_mot(tmp_path / "empty_gt.txt", tmp_path / "det.txt", None, ["seeknet"],
                     TrackerConfig())  # fmt: skip


def test_command_line_writes_json_and_fails_cleanly(tmp_path, capsys):
    write_mot(tmp_path)
    out = tmp_path / "metrics.json"
    code = main(
        [
            "eval-tracking",
            "mot",
            "--gt",
            str(tmp_path / "gt.txt"),
            "--det",
            str(tmp_path / "det.txt"),
            "--out",
            str(out),
        ]
    )
    assert code == 0
    saved = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    assert set(saved["results"]) == {"seeknet", "sort"}
    assert saved["arguments"]["det"] == str(tmp_path / "det.txt")
    assert "seeknet" in capsys.readouterr().out
    assert main(["eval-tracking", "mot", "--gt", str(tmp_path / "nope.txt"), "--det", "x"]) == 2


class _Frame:
    """The fields of a sim_bridge CameraFrame that the detectors read."""

    def __init__(self):
        from seeknet_core.records import GT_PERSON_DTYPE

        self.instance_labels = np.zeros((60, 80), np.uint16)
        self.instance_labels[10:50, 10:20] = 1  # person 0
        self.instance_labels[10:50, 40:52] = 3  # person 2 (person 1 hidden)
        self.people = np.zeros(3, GT_PERSON_DTYPE)
        self.people["person_id"] = [0, 1, 2]
        self.people["x_min"], self.people["x_max"] = [10, 25, 40], [20, 35, 52]
        self.people["y_min"], self.people["y_max"] = 10, 50
        self.people["visible_fraction"] = [1.0, 0.0, 1.0]
        self.amodal_masks = {i: self.instance_labels == i + 1 for i in range(3)}
        self.rgb = np.zeros((60, 80, 3), np.uint8)


def test_noisy_detector_misses_and_false_positives():
    frame = _Frame()
    rng = np.random.default_rng(0)
    exact = noisy_detections(frame, DetectionNoiseConfig(0.0, 0.0, 0.0, 0.0, 0.0), rng)
    assert len(exact.detections) == 2  # the hidden person is never detected
    np.testing.assert_allclose(exact.detections["x_min"], [10, 40])
    assert np.all(exact.labels[frame.instance_labels == 3] == 2)
    none = noisy_detections(frame, DetectionNoiseConfig(1.0, 0.0, 0.0, 0.0, 0.0), rng)
    assert len(none.detections) == 0
    ghosts = noisy_detections(frame, DetectionNoiseConfig(1.0, 0.0, 0.0, 0.0, 5.0), rng)
    assert len(ghosts.detections) > 0 and np.all(ghosts.detections["score"] <= 0.75)
    assert np.all(ghosts.labels[frame.instance_labels > 0] == 0)  # painted on background only
    assert ghosts.amodal_masks.shape[0] == len(ghosts.detections)


def test_short_simulator_sequence_with_ground_truth_detections():
    results = evaluate_simulator(
        [5], [0], 12, ["gt"], ["seeknet", "sort"], TrackerConfig(), DetectionNoiseConfig(), 0.1
    )
    ours = results["gt"]["seeknet"]["overall"]
    assert ours["frames"] == 12 and ours["gt_objects"] > 0
    assert ours["mota"] > 0.5 and ours["id_switches"] == 0


def test_censor_at_border_keeps_the_predicted_extent():
    measured = np.array([[300.0, 50.0, 320.0, 150.0], [100.0, 50.0, 130.0, 150.0]])
    predicted = np.array([[295.0, 48.0, 340.0, 152.0], [98.0, 48.0, 132.0, 152.0]])
    out, cut = censor_at_border(measured, predicted, (240, 320))
    np.testing.assert_allclose(out[0], [300.0, 50.0, 340.0, 150.0])  # only the cut edge
    np.testing.assert_allclose(out[1], measured[1])  # inside the image: unchanged
    np.testing.assert_array_equal(cut, [[False, False, True, False], [False] * 4])


@pytest.mark.parametrize("family, seed", [(5, 0), (5, 1), (6, 5), (6, 7)])
def test_the_sequence_driver_moves_the_camera_smoothly(family, seed):
    """Sequences where an earlier driver froze the camera against an obstacle (5/0, 5/1,
    6/7); the next one reversed its turn 92-160 times in each of these 200 frames."""
    from sim_bridge.world import World

    world = World.from_scenario(family, seed=seed)
    driver = GoalDriver(world)
    poses = []
    for _ in range(200):
        poses.append(np.array(world.robots[0].pose, dtype=float))
        world.step(driver(world))
    poses = np.array(poses)
    change = np.abs(np.diff(poses, axis=0)).max(axis=1)
    still = np.convolve(change < 1e-6, np.ones(10), mode="valid")  # 10 steps = 1 s
    assert still.max() < 10, f"the pose stayed put for 1 s from step {int(still.argmax())}"
    turn = np.remainder(np.diff(poses[:, 2]) + np.pi, 2.0 * np.pi) - np.pi
    fast = np.abs(turn) > 0.04  # 0.4 rad/s
    reversals = np.sum(fast[1:] & fast[:-1] & (np.sign(turn[1:]) != np.sign(turn[:-1])))
    assert reversals <= 10, f"the camera reversed its turn {reversals} times in 200 frames"
    assert np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1).sum() > 5.0


def test_the_tracking_nodes_parameter_file_is_a_tracker_config(tmp_path):
    # eval-tracking --config takes config/tracking.yaml as its help says (its node key is
    # /**/seeknet_tracking), or a bare mapping; a bad field names the file.
    from seeknet_core.tracking.evaluate import _tracker_config

    root = Path(__file__).resolve().parents[2]
    config = _tracker_config(str(root / "config" / "tracking.yaml"))
    assert config.high_score == 0.45 and config == TrackerConfig(high_score=0.45)
    bare = tmp_path / "bare.yaml"
    bare.write_text("high_score: 0.4\n")
    assert _tracker_config(str(bare)).high_score == 0.4
    bare.write_text("high_scor: 0.4\n")
    with pytest.raises(UserError, match=r"bare\.yaml: high_scor: unknown field"):
        _tracker_config(str(bare))
