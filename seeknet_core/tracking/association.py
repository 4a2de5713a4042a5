"""Association cues between tracks and detections, and the gated Hungarian assignment.

Cues, each a cost in ``[0, 1]`` or a distance (lower is more alike):

- box IoU distance ``1 - IoU`` between the predicted track box and the detection box;
- the paper's relative-change distance ``d_change`` (section "SSD Adaptation";
  ``seeknet_core.perception.priors.d_change``), the detection box as the reference box;
- visible-mask overlap: ``1 - IoU`` of the detection's visible mask and the track's last
  visible mask moved by the track's predicted displacement;
- appearance: Bhattacharyya distance between hue-saturation histograms of visible pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

# A cost that no gate admits; finite so that linear_sum_assignment always has a solution.
INFEASIBLE = 1.0e6


def iou_matrix(boxes_a: np.ndarray, boxes_b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of ``(A, 4)`` and ``(B, 4)`` boxes ``(x_min, y_min, x_max, y_max)``.

    Returns:
        ``(A, B)`` IoU in ``[0, 1]``; 0 where either box has no area.
    """
    a = np.asarray(boxes_a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(boxes_b, dtype=np.float64).reshape(-1, 4)
    x0 = np.maximum(a[:, None, 0], b[None, :, 0])
    y0 = np.maximum(a[:, None, 1], b[None, :, 1])
    x1 = np.minimum(a[:, None, 2], b[None, :, 2])
    y1 = np.minimum(a[:, None, 3], b[None, :, 3])
    # np.maximum rather than np.clip: the same values, without np.clip's Python overhead.
    inter = np.maximum(x1 - x0, 0.0) * np.maximum(y1 - y0, 0.0)
    area_a = np.maximum(a[:, 2] - a[:, 0], 0.0) * np.maximum(a[:, 3] - a[:, 1], 0.0)
    area_b = np.maximum(b[:, 2] - b[:, 0], 0.0) * np.maximum(b[:, 3] - b[:, 1], 0.0)
    union = area_a[:, None] + area_b[None, :] - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0.0)


@dataclass(frozen=True)
class MaskCrop:
    """A boolean mask kept as a crop: ``mask[r, c]`` is image pixel ``(y0 + r, x0 + c)``."""

    x0: int
    y0: int
    mask: np.ndarray  # (h, w) bool
    area: int  # number of True pixels

    @classmethod
    def of(cls, x0: int, y0: int, mask: np.ndarray) -> MaskCrop | None:
        """The crop of ``mask`` at ``(x0, y0)``, or ``None`` if it has no True pixel."""
        area = int(np.count_nonzero(mask))
        return cls(x0, y0, mask, area) if area else None


def _pixel_windows(boxes: np.ndarray, shape: tuple[int, ...]) -> list[list[int]]:
    """Integer pixel windows ``[x0, y0, x1, y1]`` covering ``(D, 4)`` boxes, inside the image."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    height, width = shape[0], shape[1]
    limits = np.array([width, height, width, height])
    corners = np.concatenate([np.floor(boxes[:, :2]), np.ceil(boxes[:, 2:])], axis=1)
    return np.minimum(np.maximum(corners, 0), limits).astype(int).tolist()


def mask_crops_from_labels(
    labels: np.ndarray, boxes: np.ndarray, label_values: np.ndarray
) -> list[MaskCrop | None]:
    """Visible masks of detections, cut from a label image within each detection's box.

    Args:
        labels: ``(H, W)`` uint16 label image (detection index + 1 per visible pixel).
        boxes: ``(D, 4)`` amodal boxes in pixels; the visible pixels are looked for inside.
        label_values: ``(D,)`` the label value of each detection.

    Returns:
        One ``MaskCrop`` per detection, ``None`` where it has no visible pixel in its box.
    """
    crops: list[MaskCrop | None] = []
    windows = _pixel_windows(boxes, labels.shape)
    for (x0, y0, x1, y1), value in zip(windows, np.asarray(label_values).tolist(), strict=True):
        crops.append(MaskCrop.of(x0, y0, labels[y0:y1, x0:x1] == value))
    return crops


def mask_crops_from_stack(masks: np.ndarray, boxes: np.ndarray) -> list[MaskCrop | None]:
    """Masks of a ``(D, H, W)`` bool stack as crops within each detection's ``(D, 4)`` box."""
    crops: list[MaskCrop | None] = []
    for mask_image, (x0, y0, x1, y1) in zip(
        masks, _pixel_windows(boxes, masks.shape[1:]), strict=True
    ):
        crops.append(MaskCrop.of(x0, y0, mask_image[y0:y1, x0:x1].copy()))
    return crops


def shifted_mask_iou(track: MaskCrop, shift: tuple[int, int], detection: MaskCrop) -> float:
    """IoU of ``track`` moved by ``shift = (dx, dy)`` pixels and ``detection``."""
    ax0, ay0 = track.x0 + shift[0], track.y0 + shift[1]
    ah, aw = track.mask.shape
    bh, bw = detection.mask.shape
    x0, y0 = max(ax0, detection.x0), max(ay0, detection.y0)
    x1 = min(ax0 + aw, detection.x0 + bw)
    y1 = min(ay0 + ah, detection.y0 + bh)
    inter = 0
    if x1 > x0 and y1 > y0:
        a = track.mask[y0 - ay0 : y1 - ay0, x0 - ax0 : x1 - ax0]
        bx0, by0 = detection.x0, detection.y0
        b = detection.mask[y0 - by0 : y1 - by0, x0 - bx0 : x1 - bx0]
        inter = int(np.count_nonzero(a & b))
    union = track.area + detection.area - inter
    return inter / union if union > 0 else 0.0


def hue_saturation_histograms(
    hsv_image: np.ndarray, crops: list[MaskCrop | None], bins: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Normalised hue-saturation histograms of the pixels under each mask crop.

    Hue and saturation ignore most of the brightness change between views of a person.

    Args:
        hsv_image: ``(H, W, 3)`` uint8 image in OpenCV's HSV (hue 0-179).
        crops: masks of the visible pixels, ``None`` for none.
        bins: ``(hue bins, saturation bins)``.

    Returns:
        ``(histograms (D, hue_bins * saturation_bins) float64 summing to 1, valid (D,) bool)``.
    """
    histograms = np.zeros((len(crops), bins[0] * bins[1]))
    valid = np.zeros(len(crops), dtype=bool)
    for i, crop in enumerate(crops):
        if crop is None:
            continue
        h, w = crop.mask.shape
        patch = hsv_image[crop.y0 : crop.y0 + h, crop.x0 : crop.x0 + w]
        hist = cv2.calcHist(
            [patch], [0, 1], crop.mask.view(np.uint8), list(bins), [0, 180, 0, 256]
        ).ravel()
        total = float(hist.sum())
        if total > 0.0:
            histograms[i] = hist / total
            valid[i] = True
    return histograms, valid


def bhattacharyya_matrix(hist_a: np.ndarray, hist_b: np.ndarray) -> np.ndarray:
    """Pairwise Bhattacharyya distance ``sqrt(1 - sum(sqrt(p * q)))`` of normalised histograms.

    This is OpenCV's ``HISTCMP_BHATTACHARYYA`` for histograms that sum to one.

    Returns:
        ``(A, B)`` distances in ``[0, 1]`` (0 = identical colour distributions).
    """
    coefficient = np.sqrt(hist_a) @ np.sqrt(hist_b).T
    return np.sqrt(np.minimum(np.maximum(1.0 - coefficient, 0.0), 1.0))


def assign(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-cost one-to-one assignment that never uses an ``INFEASIBLE`` pair.

    Args:
        cost: ``(A, B)`` costs; entries ``>= INFEASIBLE`` are forbidden.

    Returns:
        ``(matches (M, 2) int rows (a, b), unmatched_a, unmatched_b)``.
    """
    n_a, n_b = cost.shape
    if n_a == 0 or n_b == 0:
        return np.zeros((0, 2), dtype=int), np.arange(n_a), np.arange(n_b)
    rows, cols = linear_sum_assignment(cost)
    keep = cost[rows, cols] < INFEASIBLE
    matches = np.stack([rows[keep], cols[keep]], axis=1)
    free_a = np.ones(n_a, dtype=bool)
    free_b = np.ones(n_b, dtype=bool)
    free_a[matches[:, 0]] = False
    free_b[matches[:, 1]] = False
    return matches, np.flatnonzero(free_a), np.flatnonzero(free_b)
