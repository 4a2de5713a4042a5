"""Box2Pix instance assembly on constructed inputs, NMS, letterboxing, and the metrics."""

import numpy as np
import pytest

from seeknet_core.perception.assembly import (
    BOX_MARGIN,
    MIN_REFINE_VOTES,
    PRIOR_THRESHOLD,
    amodal_masks,
    assign_pixels,
    box_iou,
    drop_small,
    full_extent,
    make_detections,
    select_detections,
    soft_nms,
)
from seeknet_core.perception.datasets.common import Sample
from seeknet_core.perception.evaluate import (
    MetricAccumulator,
    average_precision,
    greedy_match,
    spearman,
)
from seeknet_core.perception.inference import SegmentationResult
from seeknet_core.perception.preprocess import Letterbox
from seeknet_core.records import DETECTION_DTYPE, GT_PERSON_DTYPE


def test_box_iou_and_soft_nms_decay():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 11, 11], [20, 20, 30, 30], [0, 0, 10, 10.5]], float)
    assert box_iou(boxes[:1], boxes[1:2])[0, 0] == pytest.approx(81 / 119)
    assert box_iou(boxes[:1], boxes[2:3])[0, 0] == 0.0
    scores = np.array([0.9, 0.8, 0.7, 0.95])
    keep, decayed = soft_nms(boxes, scores, 0.5, 0.3, 10)
    # Box 3 first; box 0 (IoU 100/105 with it) decays to 0.9 * 5/105 < 0.3 and is dropped;
    # box 1 (IoU 85.5/119.5 with box 3) decays to 0.8 * (1 - 85.5/119.5) = 0.228: dropped.
    assert keep.tolist() == [3, 2]
    np.testing.assert_allclose(decayed, [0.95, 0.7], rtol=1e-6)
    keep, decayed = soft_nms(boxes, scores, 0.5, 0.2, 10)
    assert keep.tolist() == [3, 2, 1]  # at a lower floor box 1 survives, ranked by its decay
    np.testing.assert_allclose(decayed[2], 0.8 * (1 - 85.5 / 119.5), rtol=1e-5)
    assert soft_nms(boxes, scores, 0.5, 0.3, 1)[0].tolist() == [3]
    # Above the IoU threshold nothing decays: every box is kept in score order.
    assert soft_nms(boxes, scores, 0.99, 0.0, 10)[0].tolist() == [3, 0, 1, 2]
    assert soft_nms(np.zeros((0, 4)), np.zeros(0), 0.5, 0.3, 10)[0].tolist() == []


def _group_and_duplicate():
    """Two people of a group (amodal boxes at IoU 0.6), and a duplicate box of the first."""
    front = [100, 40, 124, 112]  # 24 x 72 px
    behind = [106, 40, 130, 112]  # shifted 6 px: IoU 18 / 30 = 0.6
    duplicate = [101, 41, 125, 113]  # the same person, 1 px off: IoU 0.92
    return np.array([front, behind, duplicate], np.float32)


def test_soft_nms_keeps_two_people_of_a_group_and_removes_a_duplicate():
    boxes = _group_and_duplicate()
    assert box_iou(boxes[:1], boxes[1:2])[0, 0] == pytest.approx(0.6)
    scores = np.array([0.9, 0.8, 0.85], np.float32)
    out_boxes, out_scores = select_detections(boxes, scores, 0.28, 0.35, 32)
    np.testing.assert_array_equal(out_boxes, boxes[:2])  # both people, not the duplicate
    # The person behind is kept at a lower confidence: 0.8 * (1 - 0.6) = 0.32.
    np.testing.assert_allclose(out_scores, [0.9, 0.32], rtol=1e-5)
    # Above its decayed score the person behind is dropped, as hard NMS would drop it.
    assert len(select_detections(boxes, scores, 0.33, 0.35, 32)[0]) == 1
    # A less confident person behind (0.6 * 0.4 = 0.24) is dropped with the duplicate.
    scores = np.array([0.9, 0.6, 0.85], np.float32)
    np.testing.assert_array_equal(select_detections(boxes, scores, 0.28, 0.35, 32)[0], boxes[:1])


def test_soft_nms_selection_above_a_threshold_ignores_lower_boxes():
    # What result_and_boxes relies on: the detections at the operating threshold are the same
    # whether the weaker candidates (kept for AP) take part or not.
    rng = np.random.default_rng(4)
    xy = rng.uniform(0, 200, (60, 2))
    boxes = np.concatenate([xy, xy + rng.uniform(10, 60, (60, 2))], 1)
    scores = rng.uniform(0.05, 1.0, 60)
    keep_all, dec_all = soft_nms(boxes, scores, 0.35, 0.05, 100)
    strong = np.flatnonzero(scores >= 0.3)
    keep_strong, dec_strong = soft_nms(boxes[strong], scores[strong], 0.35, 0.3, 100)
    np.testing.assert_array_equal(keep_all[dec_all >= 0.3], strong[keep_strong])
    np.testing.assert_allclose(dec_all[dec_all >= 0.3], dec_strong, rtol=1e-6)
    assert np.all(np.diff(dec_all) <= 0)


def _two_people():
    """Two overlapping people; B stands behind A, whose pixels hide B's left half."""
    h, w = 40, 60
    boxes = np.array([[10, 5, 26, 37], [20, 3, 40, 39]], np.float32)  # A, B (amodal)
    truth = np.zeros((h, w), np.int32)
    truth[3:39, 20:40] = 2  # B's body
    truth[5:37, 10:26] = 1  # A in front
    offsets = np.zeros((2, h, w), np.float32)
    ys, xs = np.nonzero(truth)
    centres = np.stack([(boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2], 1)
    k = truth[ys, xs] - 1
    offsets[0, ys, xs] = centres[k, 0] - (xs + 0.5)
    offsets[1, ys, xs] = centres[k, 1] - (ys + 0.5)
    return truth, offsets, boxes


def test_assembly_recovers_instances_from_a_constructed_offset_field():
    truth, offsets, boxes = _two_people()
    labels = assign_pixels(truth > 0, offsets, boxes)
    np.testing.assert_array_equal(labels, truth)
    # Noisy offsets still assign to the nearest centre.
    rng = np.random.default_rng(0)
    noisy = offsets + rng.normal(0, 1.0, offsets.shape).astype(np.float32)
    assert np.mean(assign_pixels(truth > 0, noisy, boxes) == truth) > 0.97
    # A pixel outside every box (plus margin) stays background even if classified person.
    fg = truth > 0
    fg[0, 59] = True
    assert assign_pixels(fg, offsets, boxes)[0, 59] == 0
    # No boxes: nothing assigned.
    assert assign_pixels(fg, offsets, np.zeros((0, 4))).max() == 0


def _assign_reference(foreground, offsets, boxes, refinements):
    """The assignment as plain numpy array operations (what the kernels replaced)."""
    ys, xs = np.nonzero(foreground)
    px, py = xs.astype(np.float32) + 0.5, ys.astype(np.float32) + 0.5
    vote_x, vote_y = px + offsets[0, ys, xs], py + offsets[1, ys, xs]
    mx = BOX_MARGIN * np.maximum(boxes[:, 2] - boxes[:, 0], 1.0)
    my = BOX_MARGIN * np.maximum(boxes[:, 3] - boxes[:, 1], 1.0)
    cx, cy = 0.5 * (boxes[:, 0] + boxes[:, 2]), 0.5 * (boxes[:, 1] + boxes[:, 3])

    def nearest():
        k = np.argmin((vote_x[:, None] - cx) ** 2 + (vote_y[:, None] - cy) ** 2, axis=1)
        inside = (px >= boxes[k, 0] - mx[k]) & (px <= boxes[k, 2] + mx[k])
        inside &= (py >= boxes[k, 1] - my[k]) & (py <= boxes[k, 3] + my[k])
        return np.where(inside, k, -1)

    choice = nearest()
    for _ in range(refinements):
        for k in range(len(boxes)):
            mine = choice == k
            if np.count_nonzero(mine) >= MIN_REFINE_VOTES:
                cx[k], cy[k] = np.median(vote_x[mine]), np.median(vote_y[mine])
        choice = nearest()
    labels = np.zeros(foreground.shape, np.int32)
    labels[ys[choice >= 0], xs[choice >= 0]] = choice[choice >= 0] + 1
    return labels


@pytest.mark.parametrize("refinements", [0, 1, 2])
def test_compiled_assignment_equals_the_numpy_formulation(refinements):
    """float32 maps as the network gives them, crowded boxes, ties on a lattice of centres."""
    rng = np.random.default_rng(refinements)
    for trial in range(20):
        h, w, k = 48, 64, int(rng.integers(1, 7))
        foreground = rng.random((h, w)) < 0.4
        offsets = rng.normal(0, 6, (2, h, w)).astype(np.float32)
        if trial % 4 == 0:  # integer votes and centres: many exact ties
            offsets = np.round(offsets) - 0.5
        x0, y0 = rng.integers(0, w - 8, k), rng.integers(0, h - 8, k)
        boxes = np.stack(
            [x0, y0, x0 + rng.integers(4, 30, k), y0 + rng.integers(4, 40, k)], 1
        ).astype(np.float32)
        np.testing.assert_array_equal(
            assign_pixels(foreground, offsets, boxes, refinements),
            _assign_reference(foreground, offsets, boxes, refinements),
        )


def test_amodal_masks_overlap_and_contain_visible_masks():
    truth, _, boxes = _two_people()
    template = np.ones((8, 4), np.float32)
    masks = amodal_masks(boxes, template, truth)
    assert masks.shape == (2, 40, 60)
    # With a full template the amodal mask is the box; masks overlap where A hides B.
    assert masks[1, 3:39, 20:40].all() and masks[1].sum() == 36 * 20
    assert (masks[0] & masks[1]).sum() == 32 * 6
    assert not np.any((truth == 2) & ~masks[1])
    # An empty template leaves the visible mask only; a box leaving the image is clipped.
    labels = np.zeros_like(truth)
    labels[35:40, 55:60] = 1
    masks = amodal_masks(np.array([[50, 30, 70, 50]], np.float32), np.zeros((8, 4)), labels)
    np.testing.assert_array_equal(masks[0], labels == 1)
    masks = amodal_masks(np.array([[50, 30, 70, 50]], np.float32), np.ones((8, 4)), labels)
    assert masks[0].sum() == 10 * 10  # the part of the box inside the 60 x 40 image


def test_boxes_cut_by_the_border_are_grown_to_the_figure_aspect():
    # A 20 px wide figure cut by the bottom border of a 60 x 40 image, aspect 0.25: 80 px tall.
    np.testing.assert_allclose(full_extent(np.array([10, 20, 30, 40]), 60, 40, 0.25),
                               [10, 20, 30, 100])  # fmt: skip
    # Cut on the left: grown leftwards to height * aspect.
    np.testing.assert_allclose(full_extent(np.array([0, 5, 4, 37]), 60, 40, 0.25), [-4, 5, 4, 37])
    # Whole, cut on both top and bottom, or aspect unknown: unchanged.
    for box, aspect in (([10, 5, 20, 35], 0.25), ([10, 0, 20, 40], 0.25), ([0, 0, 5, 9], 0.0)):
        np.testing.assert_allclose(full_extent(np.array(box, float), 60, 40, aspect), box)
    # The amodal mask then holds only the top of the template: its upper half here.
    template = np.zeros((8, 4), np.float32)
    template[:4] = 1.0
    masks = amodal_masks(np.array([[10, 20, 30, 40]]), template, np.zeros((40, 60)), 0.25)
    assert masks[0, 20:40, 10:30].all() and masks.sum() == 400  # rows 20..60 of 20..100
    masks = amodal_masks(np.array([[10, 20, 30, 40]]), template, np.zeros((40, 60)), 0.0)
    # Squashed into the box: 8 template rows -> 20; the bilinear edge row 29 (0.7) is below
    # PRIOR_THRESHOLD, so the prior is rows 20..28.
    assert masks[0, 20:29, 10:30].all() and not masks[0, 29:].any()


def test_amodal_prior_is_the_template_above_the_threshold():
    # A template falling from 1 (top) to 0 (bottom): the prior is its rows above 0.8.
    template = np.repeat(np.linspace(1.0, 0.0, 11, dtype=np.float32)[:, None], 4, axis=1)
    masks = amodal_masks(np.array([[0, 0, 4, 11]], np.float32), template, np.zeros((11, 8)))
    assert PRIOR_THRESHOLD == 0.8
    assert masks[0, :, 0].tolist() == [
        True,
        True,
        False,
        False,
        False,
        False,
        False,
        False,
        False,
        False,
        False,
    ]  # 1.0, 0.9 > 0.8; 0.8 is not
    # The visible mask is always part of the amodal mask, wherever the template is low.
    visible = np.zeros((11, 8), np.uint16)
    visible[9, 1] = 1
    assert amodal_masks(np.array([[0, 0, 4, 11]]), template, visible)[0, 9, 1]


def test_centre_refinement_moves_a_misplaced_box_centre_to_the_votes():
    # Two people side by side, true centres x = 20 and x = 40. The offsets point to the true
    # centres with noise; A's regressed box is shifted 12 px towards B, so its box centre is 32
    # and B's noisy votes left of 36 go to A. The median of A's votes is near 20: after one
    # refinement round B gets its pixels back. (A's pixels left of its shifted box stay
    # background either way: refinement moves centres, not boxes.)
    h, w = 40, 60
    truth = np.zeros((h, w), np.int32)
    truth[5:35, 12:29] = 1
    truth[5:35, 32:49] = 2
    centres = np.array([20.0, 40.0])
    rng = np.random.default_rng(3)
    ys, xs = np.nonzero(truth)
    offsets = np.zeros((2, h, w), np.float32)
    offsets[0, ys, xs] = centres[truth[ys, xs] - 1] - (xs + 0.5) + rng.normal(0, 4.0, len(ys))
    offsets[1, ys, xs] = 20.0 - (ys + 0.5)
    boxes = np.array([[22, 5, 42, 35], [31, 5, 49, 35]], np.float32)  # A shifted, B right
    plain = assign_pixels(truth > 0, offsets, boxes, refinements=0)
    refined = assign_pixels(truth > 0, offsets, boxes)
    b_pixels = truth == 2
    assert np.mean(plain[b_pixels] == 2) < 0.9  # 0.86 with this seed
    assert np.mean(refined[b_pixels] == 2) > 0.97  # 0.99
    assert np.mean(refined == truth) > np.mean(plain == truth)


def test_drop_small_and_detection_table():
    labels = np.zeros((10, 10), np.int32)
    labels[0:5, 0:5] = 1
    labels[9, 9] = 2
    labels[6:9, 0:3] = 3
    out, kept = drop_small(labels, 4, 3)
    assert kept.tolist() == [0, 2]
    assert out[9, 9] == 0 and out[7, 1] == 2 and out[0, 0] == 1
    boxes = np.array([[0, 0, 5, 5], [0, 6, 3, 9]], np.float32)
    amodal = np.zeros((2, 10, 10), bool)
    amodal[0, 0:5, 0:5] = True
    amodal[1, 4:9, 0:3] = True
    table = make_detections(boxes, np.array([0.9, 0.6]), out, amodal)
    assert table.dtype == DETECTION_DTYPE
    assert table["index"].tolist() == [0, 1]
    np.testing.assert_allclose(table["visible_fraction"], [1.0, 9 / 15], rtol=1e-6)


def test_letterbox_round_trip():
    lb = Letterbox.fit(500, 333, 256, 192)
    assert lb.scale == pytest.approx(256 / 500)
    assert (lb.inner_width, lb.pad_x) == (256, 0) and lb.pad_y == (192 - lb.inner_height) // 2
    image = np.random.default_rng(0).integers(0, 255, (333, 500, 3), dtype=np.uint8)
    out = lb.image(image)
    assert out.shape == (192, 256, 3) and (out[0] == 128).all()
    boxes = np.array([[10.0, 20.0, 300.0, 330.0]])
    np.testing.assert_allclose(lb.boxes_to_source(lb.boxes_to_input(boxes)), boxes, rtol=1e-5)
    labels = np.zeros((192, 256), np.uint16)
    labels[lb.pad_y : lb.pad_y + 20, 0:10] = 3
    back = lb.labels_to_source(labels)
    assert back.shape == (333, 500) and back[0, 0] == 3 and back[-1, -1] == 0


def _frame(h=40, w=60):
    truth, _, boxes = _two_people()
    amodal = np.zeros((2, h, w), bool)
    for k, b in enumerate(boxes.astype(int)):
        amodal[k, b[1] : b[3], b[0] : b[2]] = True
    people = np.zeros(2, GT_PERSON_DTYPE)
    people["person_id"] = [7, 9]
    people["visible_fraction"] = [1.0, (truth == 2).sum() / amodal[1].sum()]
    sample = Sample(
        image=np.zeros((h, w, 3), np.uint8), boxes=boxes, instance_labels=truth.astype(np.uint16),
        amodal_masks=amodal, visible_fraction=people["visible_fraction"],
        ignore=np.zeros(2, bool),
    )  # fmt: skip
    return sample, people


def test_metrics_perfect_and_empty_results():
    sample, people = _frame()
    perfect = SegmentationResult(
        make_detections(sample.boxes, np.array([0.9, 0.4]), sample.instance_labels,
                        sample.amodal_masks),
        sample.instance_labels, sample.amodal_masks,
    )  # fmt: skip
    acc = MetricAccumulator(min_visible_pixels=1)
    scored = np.concatenate([sample.boxes, [[0.9], [0.4]]], 1)
    acc.add(perfect, sample, people, scored)
    summary = acc.summary()
    assert summary["acc_cls"] == 100.0 and summary["precision"] == 100.0
    assert summary["visible_miou"] == 100.0 and summary["amodal_miou"] == 100.0
    assert summary["ap50"] == 100.0
    # B is 1 - 96/720 visible (> 0.6), A fully visible: both in the top bucket.
    assert summary["people_gt_0.6"] == 2 and summary["confidence_gt_0.6"] == pytest.approx(0.65)
    empty = SegmentationResult(np.zeros(0, DETECTION_DTYPE), np.zeros((40, 60), np.uint16),
                               np.zeros((0, 40, 60), bool))  # fmt: skip
    acc = MetricAccumulator(min_visible_pixels=1)
    acc.add(empty, sample, people, np.zeros((0, 5), np.float32))
    summary = acc.summary()
    assert summary["acc_cls"] == 0.0 and summary["visible_miou"] == 0.0
    assert summary["ap50"] == 0.0 and summary["precision"] is None


def test_average_precision_and_matching():
    # Two positives; ranked TP, FP, TP: precision 1 at recall 0.5, 2/3 at recall 1.
    assert average_precision(np.array([0.9, 0.8, 0.7]), np.array([1, 0, 1], bool), 2) == (
        pytest.approx(0.5 * 1.0 + 0.5 * 2 / 3)
    )
    det = np.array([[0, 0, 10, 10], [0, 0, 10, 10], [50, 50, 60, 60]], float)
    gt = np.array([[0, 0, 10, 11]], float)
    # The higher-scoring duplicate takes the person; the other is a false positive.
    assert greedy_match(det, np.array([0.5, 0.9, 0.8]), gt, 0.5).tolist() == [-1, 0, -1]


def test_spearman_gives_tied_values_their_average_rank():
    # Half the people fully visible (tied at 1.0), as in the synthetic frames.
    x = np.array([1.0, 1.0, 1.0, 0.2, 0.5, 1.0])
    y = np.array([0.9, 0.1, 0.8, 0.3, 0.4, 0.7])
    rx = np.array([4.5, 4.5, 4.5, 1, 2, 4.5])  # ranks by hand, ties averaged
    ry = np.array([6, 1, 5, 2, 3, 4])
    assert spearman(x, y) == pytest.approx(np.corrcoef(rx, ry)[0, 1])
    assert spearman(x[::-1], y[::-1]) == pytest.approx(spearman(x, y))  # order-free
    assert spearman(np.array([0.1, 0.5, 0.9]), np.array([1.0, 2.0, 3.0])) == pytest.approx(1.0)
    assert np.isnan(spearman(np.ones(4), np.arange(4.0))) and np.isnan(spearman(x[:2], y[:2]))
