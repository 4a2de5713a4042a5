"""Tracking metrics against small cases computed by hand."""

import math

import numpy as np
import pytest

from seeknet_core.tracking.metrics import FrameTruth, hota_metrics, tracking_metrics

BOX = np.array([[0.0, 0.0, 10.0, 20.0]])
OTHER = np.array([[100.0, 0.0, 110.0, 20.0]])
NONE = np.zeros((0, 4))


def frame(gt_ids, gt_boxes, track_ids, track_boxes, ignore=NONE):
    return FrameTruth(np.array(gt_ids), gt_boxes, np.array(track_ids), track_boxes, ignore)


def test_perfect_tracking_scores_one():
    boxes = np.vstack([BOX, OTHER])
    frames = [frame([1, 2], boxes, [7, 8], boxes) for _ in range(5)]
    m = tracking_metrics({"seq": frames})["seq"]
    assert m["mota"] == pytest.approx(1.0)
    assert m["idf1"] == pytest.approx(1.0)
    assert m["hota"] == pytest.approx(1.0)
    assert m["id_switches"] == 0 and m["frames"] == 5


def test_one_id_switch():
    # One person for 4 frames; the tracker calls them 1 then 2 from the third frame on.
    frames = [frame([1], BOX, [1 if f < 2 else 2], BOX) for f in range(4)]
    m = tracking_metrics({"seq": frames})["seq"]
    assert m["id_switches"] == 1
    assert m["mota"] == pytest.approx(1 - 1 / 4)  # 1 - (FN + FP + IDSW) / GT
    assert m["idf1"] == pytest.approx(2 * 2 / (4 + 4))  # IDTP = 2 of 4 gt and 4 tracker boxes
    # DetA = 1; each half is a TP with TPA = 2, FNA = 2, FPA = 0: AssA = 0.5.
    assert m["assa"] == pytest.approx(0.5)
    assert m["hota"] == pytest.approx(math.sqrt(0.5))
    assert m["id_switches_per_100_frames"] == pytest.approx(25.0)


def test_a_miss_and_a_false_positive():
    frames = [frame([1], BOX, [5], BOX), frame([1], BOX, [9], OTHER)]
    m = tracking_metrics({"seq": frames})["seq"]
    assert (m["misses"], m["false_positives"]) == (1, 1)
    assert m["mota"] == pytest.approx(0.0)  # 1 - (1 + 1) / 2
    assert m["idf1"] == pytest.approx(2 * 1 / (2 + 2))  # IDTP 1; 2 gt boxes, 2 tracker boxes
    # DetA = 1 / (1 + 1 + 1); the TP pair has TPA 1, FNA 1, FPA 0: AssA = 1/2.
    assert m["deta"] == pytest.approx(1 / 3)
    assert m["hota"] == pytest.approx(math.sqrt(1 / 6))


def test_hota_averages_over_localisation_thresholds():
    # IoU exactly 0.5: a TP for alpha 0.05 ... 0.50 (10 of 19 thresholds), nothing above.
    frames = [
        frame([1], np.array([[0.0, 0.0, 10.0, 10.0]]), [1], np.array([[0.0, 0.0, 10.0, 5.0]]))
    ]
    m = hota_metrics({"seq": frames})["seq"]
    assert m["hota"] == pytest.approx(10 / 19)
    assert m["hota_050"] == pytest.approx(1.0)


def test_tracker_boxes_on_ignored_people_are_not_false_positives():
    frames = [frame([1], BOX, [1, 2], np.vstack([BOX, OTHER]), ignore=OTHER) for _ in range(3)]
    m = tracking_metrics({"seq": frames})["seq"]
    assert m["false_positives"] == 0 and m["mota"] == pytest.approx(1.0)
    assert m["hota"] == pytest.approx(1.0)


def test_overall_combines_sequences_by_counts():
    perfect = [frame([1], BOX, [1], BOX) for _ in range(4)]
    switch = [frame([1], BOX, [1 if f < 2 else 2], BOX) for f in range(4)]
    m = tracking_metrics({"a": perfect, "b": switch})
    # 8 TPs; AssA = (4 * 1 + 4 * 0.5) / 8 = 0.75.
    assert m["overall"]["hota"] == pytest.approx(math.sqrt(0.75))
    assert m["overall"]["mota"] == pytest.approx(1 - 1 / 8)
    assert m["overall"]["id_switches"] == 1 and m["overall"]["frames"] == 8


def test_overall_motp_ignores_a_sequence_without_people():
    half = np.array([[0.0, 0.0, 10.0, 15.0]])  # IoU 0.75 with BOX: MOTP = 1 - 0.75
    seen = [frame([1], BOX, [1], half) for _ in range(3)]
    nobody = [frame([], NONE, [], NONE) for _ in range(3)]
    m = tracking_metrics({"seen": seen, "nobody": nobody})
    assert m["overall"]["motp"] == pytest.approx(0.25)
    assert m["overall"]["frames"] == 6
