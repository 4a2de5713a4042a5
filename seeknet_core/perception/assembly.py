"""Box2Pix instance assembly (Uhrig et al. 2018, section 3.3) with amodal boxes and masks.

1. Decoded prior boxes above the score threshold, clipped to the image (the ground truth the
   network learns from is clipped to it), go through linear Soft-NMS (Bodla et al. 2017): a box
   overlapping an already selected, higher-scoring box by IoU above the NMS threshold keeps its
   place with its score multiplied by ``1 - IoU``, and is dropped only when that score falls
   below the score threshold. People standing in a group have amodal boxes that overlap as
   much as duplicates of one person do; hard NMS removed the one behind, Soft-NMS keeps a
   confident one at a lowered confidence (measured on validation frames, docs/perception.md).
2. Every person pixel (semantic argmax) votes for a centre: its own position plus its predicted
   offset. It joins the detection whose amodal box centre is nearest to that vote (Euclidean
   distance in pixels, as in Box2Pix), provided the pixel lies inside that box grown by
   ``BOX_MARGIN``; otherwise it is left as background. Then each detection's centre moves to
   the median vote of the pixels it got and the pixels are assigned once more
   (``CENTRE_REFINEMENTS``): the votes locate a person's centre better than its regressed box
   does. The pixels of a detection are its visible mask. (Distances in box-size units, and
   restricting each pixel to the boxes that contain it, were measured no better on validation
   frames.)
3. The amodal mask of a detection is its visible mask united with the amodal shape prior (the
   mean training amodal mask of people seen whole, in box-normalised coordinates, stored with
   the checkpoint) binarised at ``PRIOR_THRESHOLD`` and placed in its amodal box; a box cut by
   the image border is first grown to the median whole-figure aspect ratio on the cut side.
   Masks of different people may overlap.
4. Detections with fewer than ``min_mask_pixels`` visible pixels are dropped; the rest are
   numbered 0..N-1 in descending score, and the label image carries index + 1.

The confidence of a detection is its classification score (focal-loss sigmoid). The visible
fraction estimate is visible mask area / amodal mask area.
"""

from __future__ import annotations

import cv2
import numba
import numpy as np

from seeknet_core.records import DETECTION_DTYPE

BOX_MARGIN = 0.1  # fraction of box width/height a pixel may lie outside its box and still join
BORDER_TOLERANCE = 2.0  # pixels: a box edge this close to the image border is cut by it
# Rounds of "centre = median vote of its pixels, then reassign" after the first assignment.
# One round raised the visible mIoU on validation frames of families 1-4 by about one point;
# a second gave nothing more (docs/perception.md).
CENTRE_REFINEMENTS = 1
MIN_REFINE_VOTES = 3  # a detection with fewer pixels keeps its box centre
# The mean amodal mask is a probability of "inside the figure"; the prior covers the pixels
# above this. The visible mask is added to it, so the prior only has to fill hidden parts, and
# its safe core scores best: 0.8 gave the highest amodal mIoU on validation frames of
# families 1-4 among 0.4-0.85 (0.5: 4 points lower; docs/perception.md).
PRIOR_THRESHOLD = 0.8


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU ``(N, M)`` of ``(N, 4)`` and ``(M, 4)`` boxes (x_min, y_min, x_max, y_max)."""
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    x0 = np.maximum(a[:, None, 0], b[None, :, 0])
    y0 = np.maximum(a[:, None, 1], b[None, :, 1])
    x1 = np.minimum(a[:, None, 2], b[None, :, 2])
    y1 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    area_a = np.clip(a[:, 2] - a[:, 0], 0, None) * np.clip(a[:, 3] - a[:, 1], 0, None)
    area_b = np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def soft_nms(
    boxes: np.ndarray, scores: np.ndarray, iou_threshold: float, min_score: float, max_keep: int
) -> tuple[np.ndarray, np.ndarray]:
    """Linear Soft-NMS (Bodla et al. 2017, "Soft-NMS", eq. 2).

    Repeatedly selects the box of highest current score; every box not yet selected that
    overlaps it by IoU > ``iou_threshold`` has its score multiplied by ``1 - IoU``. A box whose
    score falls below ``min_score`` is dropped. A near-duplicate (IoU close to 1) is thereby
    removed as by hard NMS, while a box overlapping moderately (a second person of a group)
    stays if it was confident enough. A lower-scoring box never lowers a higher-scoring one,
    so the selection above any score ``t >= min_score`` does not depend on boxes scored
    below ``t``.

    Args:
        boxes: ``(N, 4)`` boxes (x_min, y_min, x_max, y_max).
        scores: ``(N,)`` scores.
        iou_threshold: overlap above which a lower-scoring box's score is decayed, in [0, 1].
        min_score: boxes whose (decayed) score is below this are dropped.
        max_keep: keep at most this many.

    Returns:
        ``(K,)`` int64 indices of the kept boxes in descending decayed score, and their
        ``(K,)`` float32 decayed scores.
    """
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    current = np.asarray(scores, np.float64).copy()
    live = np.flatnonzero(current >= min_score)
    keep: list[int] = []
    while len(live) and len(keep) < max_keep:
        j = int(np.argmax(current[live]))
        i = int(live[j])
        keep.append(i)
        live = np.delete(live, j)
        if len(live) == 0:
            break
        overlap = box_iou(boxes[i : i + 1], boxes[live])[0]
        current[live] *= np.where(overlap > iou_threshold, 1.0 - overlap, 1.0)
        live = live[current[live] >= min_score]
    kept = np.asarray(keep, dtype=np.int64)
    return kept, current[kept].astype(np.float32)


def assign_pixels(
    foreground: np.ndarray,
    offsets: np.ndarray,
    boxes: np.ndarray,
    refinements: int = CENTRE_REFINEMENTS,
) -> np.ndarray:
    """Box2Pix pixel-to-instance assignment (step 2 of the module docstring).

    Args:
        foreground: ``(H, W)`` bool person pixels.
        offsets: ``(2, H, W)`` float (dx, dy) from each pixel centre to its amodal box centre,
            pixels.
        boxes: ``(K, 4)`` detection boxes in the same pixel frame.
        refinements: rounds of moving each centre to the median vote of its pixels and
            assigning again; 0 = plain Box2Pix (centres of the boxes).

    Returns:
        ``(H, W)`` int32 label image: detection index + 1, 0 for background.
    """
    h, w = foreground.shape
    labels = np.zeros((h, w), np.int32)
    if len(boxes) == 0:
        return labels
    ys, xs = np.nonzero(foreground)
    if len(ys) == 0:
        return labels
    px = xs.astype(np.float32) + 0.5
    py = ys.astype(np.float32) + 0.5
    vote_x = px + offsets[0, ys, xs]
    vote_y = py + offsets[1, ys, xs]
    boxes = np.ascontiguousarray(boxes, np.float32)
    mx = BOX_MARGIN * np.maximum(boxes[:, 2] - boxes[:, 0], 1.0)
    my = BOX_MARGIN * np.maximum(boxes[:, 3] - boxes[:, 1], 1.0)
    cx = 0.5 * (boxes[:, 0] + boxes[:, 2])
    cy = 0.5 * (boxes[:, 1] + boxes[:, 3])
    grown = np.stack([boxes[:, 0] - mx, boxes[:, 1] - my, boxes[:, 2] + mx, boxes[:, 3] + my], 1)
    choice = np.empty(len(px), np.int64)
    _nearest_kernel(px, py, vote_x, vote_y, cx, cy, grown, choice)
    for _ in range(refinements):
        _median_centres(vote_x, vote_y, choice, cx, cy)
        _nearest_kernel(px, py, vote_x, vote_y, cx, cy, grown, choice)
    hit = choice >= 0
    labels[ys[hit], xs[hit]] = choice[hit] + 1
    return labels


# One frame has thousands of person pixels and a handful of detections: the distance matrix,
# its argmin and the box test in numpy made the assignment the largest post-processing step.
# The arithmetic keeps numpy's precision (float32 for the network's maps): the same labels.
@numba.njit(cache=True, nogil=True)
def _nearest_kernel(px, py, vote_x, vote_y, cx, cy, grown, choice) -> None:
    """Per pixel: the index of the centre nearest to its vote (the first one on a tie), or -1
    if the pixel lies outside that detection's grown box ``grown[k]`` (x0, y0, x1, y1)."""
    for i in range(px.shape[0]):
        best = 0
        dx, dy = vote_x[i] - cx[0], vote_y[i] - cy[0]
        best_d = dx * dx + dy * dy
        for k in range(1, cx.shape[0]):
            dx, dy = vote_x[i] - cx[k], vote_y[i] - cy[k]
            d = dx * dx + dy * dy
            if d < best_d:
                best, best_d = k, d
        inside = (
            grown[best, 0] <= px[i] <= grown[best, 2] and grown[best, 1] <= py[i] <= grown[best, 3]
        )
        choice[i] = best if inside else -1


@numba.njit(cache=True, nogil=True)
def _median_centres(vote_x, vote_y, choice, cx, cy) -> None:
    """Move each centre with at least ``MIN_REFINE_VOTES`` pixels to their median vote.

    Stored into the float32 centres, numba's median equals numpy's: the middle value, or the
    two middle ones' sum rounded once and halved (exactly).
    """
    for k in range(cx.shape[0]):
        mine = np.flatnonzero(choice == k)
        if mine.shape[0] >= MIN_REFINE_VOTES:
            cx[k] = np.median(vote_x[mine])
            cy[k] = np.median(vote_y[mine])


def compile_kernels() -> None:
    """Compile the assignment kernels now (or load them from numba's cache), with the argument
    types of a real frame, not at the first frame with a person: 3 s on a fresh install."""
    foreground = np.ones((4, 4), bool)
    assign_pixels(
        foreground, np.zeros((2, 4, 4), np.float32), np.array([[0, 0, 4, 4]], np.float32)
    )


def full_extent(box: np.ndarray, width: int, height: int, aspect: float) -> np.ndarray:
    """Extend a box cut by the image border to the whole figure, from the typical aspect ratio.

    A box touching the bottom (top) border, but not both, is grown downwards (upwards) to height
    ``box width / aspect``; then a box touching the left (right) border is grown to width
    ``height * aspect``. A box is only ever grown. ``aspect <= 0`` returns the box unchanged.

    Args:
        box: ``(4,)`` box, pixels.
        width: image width, pixels.
        height: image height, pixels.
        aspect: median width / height of whole figures.
    """
    x0, y0, x1, y1 = (float(v) for v in box)
    if aspect <= 0.0:
        return np.array([x0, y0, x1, y1])
    tol = BORDER_TOLERANCE
    top, bottom = y0 <= tol, y1 >= height - tol
    left, right = x0 <= tol, x1 >= width - tol
    if top != bottom:
        full_h = max(y1 - y0, (x1 - x0) / aspect)
        y0, y1 = (y1 - full_h, y1) if top else (y0, y0 + full_h)
    if left != right:
        full_w = max(x1 - x0, (y1 - y0) * aspect)
        x0, x1 = (x1 - full_w, x1) if left else (x0, x0 + full_w)
    return np.array([x0, y0, x1, y1])


def amodal_masks(
    boxes: np.ndarray, template: np.ndarray, visible_labels: np.ndarray, aspect: float = 0.0
) -> np.ndarray:
    """Amodal masks: visible mask of each detection united with the shape prior in its box.

    Args:
        boxes: ``(K, 4)`` amodal boxes, pixels of the label image.
        template: ``(th, tw)`` float in [0, 1], mean amodal mask of whole figures in
            box-normalised coordinates; the prior is where it exceeds ``PRIOR_THRESHOLD``.
        visible_labels: ``(H, W)`` detection index + 1 per visible pixel.
        aspect: median width / height of whole figures; boxes cut by the image border are
            grown to it (:func:`full_extent`) before the prior is placed. 0 = do not grow.

    Returns:
        ``(K, H, W)`` bool, clipped to the image; overlaps between people allowed.
    """
    h, w = visible_labels.shape
    out = np.zeros((len(boxes), h, w), bool)
    for k, box in enumerate(np.asarray(boxes, np.float64)):
        box = full_extent(box, w, h, aspect)
        x0, y0 = int(np.floor(box[0])), int(np.floor(box[1]))
        x1, y1 = int(np.ceil(box[2])), int(np.ceil(box[3]))
        if x1 - x0 >= 1 and y1 - y0 >= 1:
            prior = cv2.resize(template, (x1 - x0, y1 - y0), interpolation=cv2.INTER_LINEAR)
            shape = prior > PRIOR_THRESHOLD
            cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
            if cx1 > cx0 and cy1 > cy0:
                out[k, cy0:cy1, cx0:cx1] = shape[cy0 - y0 : cy1 - y0, cx0 - x0 : cx1 - x0]
        out[k] |= visible_labels == k + 1
    return out


def select_detections(
    boxes: np.ndarray,
    scores: np.ndarray,
    score_threshold: float,
    nms_threshold: float,
    max_detections: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Boxes whose score, after Soft-NMS (:func:`soft_nms`), is at least the score threshold.

    Returns:
        ``(K, 4)`` boxes and their ``(K,)`` decayed scores, in descending score.
    """
    keep, decayed = soft_nms(boxes, scores, nms_threshold, score_threshold, max_detections)
    return np.asarray(boxes)[keep], decayed


def drop_small(labels: np.ndarray, min_pixels: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Remove instances with fewer than ``min_pixels`` pixels and renumber the rest 1..K'.

    Returns:
        the relabelled image (same dtype) and ``(K',)`` int64 indices of the kept instances.
    """
    sizes = np.bincount(labels.ravel(), minlength=count + 1)[1 : count + 1]
    kept = np.flatnonzero(sizes >= max(min_pixels, 1))
    lut = np.zeros(count + 1, labels.dtype)
    lut[kept + 1] = np.arange(1, len(kept) + 1)
    return lut[labels], kept


def make_detections(
    boxes: np.ndarray, scores: np.ndarray, visible_labels: np.ndarray, amodal: np.ndarray
) -> np.ndarray:
    """The ``DETECTION_DTYPE`` table of ``K`` detections (boxes in source pixels).

    ``visible_fraction`` = visible pixels / amodal pixels, in [0, 1].
    """
    k = len(boxes)
    table = np.zeros(k, DETECTION_DTYPE)
    if k == 0:
        return table
    visible = np.bincount(visible_labels.ravel(), minlength=k + 1)[1 : k + 1]
    area = amodal.reshape(k, -1).sum(axis=1)
    table["x_min"], table["y_min"], table["x_max"], table["y_max"] = np.asarray(boxes).T
    table["score"] = scores
    table["visible_fraction"] = np.clip(visible / np.maximum(area, 1), 0.0, 1.0)
    table["index"] = np.arange(k)
    return table
