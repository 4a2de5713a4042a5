"""Association cues between tracks and detections, and the gated Hungarian assignment.

Cues, each a cost in ``[0, 1]`` or a distance (lower is more alike):

- box IoU distance ``1 - IoU`` between the predicted track box and the detection box;
- the paper's relative-change distance ``d_change`` (section "SSD Adaptation";
  ``seeknet_core.perception.priors.d_change``), the detection box as the reference box;
- visible-mask overlap: ``1 - IoU`` of the detection's visible mask and the track's last
  visible mask moved by the track's predicted displacement;
- appearance: Bhattacharyya distance between soft-binned hue-saturation histograms of the
  visible pixels (``ColourHistograms``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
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
    return _iou_kernel(a, b)


# The tracker calls this a few times a frame on a few dozen boxes, where a dozen numpy calls
# cost far more than the arithmetic: one compiled loop instead.
@numba.njit(cache=True, nogil=True)
def _iou_kernel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``iou_matrix`` of float64 ``(A, 4)`` and ``(B, 4)`` arrays, one compiled loop."""
    out = np.empty((a.shape[0], b.shape[0]))
    for i in range(a.shape[0]):
        for j in range(b.shape[0]):
            out[i, j] = box_iou(a[i], b[j])
    return out


@numba.njit(cache=True, nogil=True)
def box_iou(a: np.ndarray, b: np.ndarray) -> float:
    """IoU of two ``(4,)`` boxes ``(x_min, y_min, x_max, y_max)``, 0 if their union has no area;
    compiled code (the tracker's) calls it directly."""
    area_a = max(a[2] - a[0], 0.0) * max(a[3] - a[1], 0.0)
    area_b = max(b[2] - b[0], 0.0) * max(b[3] - b[1], 0.0)
    width = min(a[2], b[2]) - max(a[0], b[0])
    height = min(a[3], b[3]) - max(a[1], b[1])
    inter = max(width, 0.0) * max(height, 0.0)
    union = area_a + area_b - inter
    return inter / union if union > 0.0 else 0.0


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


def _pixel_windows(boxes: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``(D, 4)`` integer pixel windows ``[x0, y0, x1, y1]`` covering boxes, inside the image."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    height, width = shape[0], shape[1]
    limits = np.array([width, height, width, height])
    corners = np.concatenate([np.floor(boxes[:, :2]), np.ceil(boxes[:, 2:])], axis=1)
    return np.minimum(np.maximum(corners, 0), limits).astype(int)


class FrameMasks:
    """One frame's per-detection masks, each cut out as a ``MaskCrop`` the first time it is used.

    Only the pairs the association actually compares need a mask, so most are never cut.
    Build with ``from_labels`` (visible masks from a label image) or ``from_stack`` (amodal
    masks); ``crop(row)`` looks inside detection ``row``'s box only.
    """

    def __init__(
        self,
        boxes: np.ndarray,
        labels: np.ndarray | None = None,
        label_values: np.ndarray | None = None,
        stack: np.ndarray | None = None,
        slots: np.ndarray | None = None,
    ) -> None:
        shape = labels.shape if labels is not None else stack.shape[1:]
        self._windows = _pixel_windows(boxes, shape).tolist()
        self._labels, self._values = labels, label_values
        self._stack, self._slots = stack, slots
        self._crops: dict[int, MaskCrop | None] = {}

    @classmethod
    def from_labels(
        cls, labels: np.ndarray, boxes: np.ndarray, label_values: np.ndarray
    ) -> FrameMasks:
        """Visible masks: the pixels of ``labels`` (``(H, W)`` uint16) equal to each detection's
        label value (``(D,)``), inside its ``(D, 4)`` amodal box."""
        return cls(boxes, labels=labels, label_values=np.asarray(label_values).tolist())

    @classmethod
    def from_stack(cls, masks: np.ndarray, boxes: np.ndarray, slots: np.ndarray) -> FrameMasks:
        """Masks of a ``(N, H, W)`` bool stack, detection ``d`` being slot ``slots[d]``."""
        return cls(boxes, stack=masks, slots=np.asarray(slots).tolist())

    def __len__(self) -> int:
        return len(self._windows)

    def crop(self, row: int) -> MaskCrop | None:
        """Detection ``row``'s mask inside its box, or ``None`` if it has no pixel there."""
        if row not in self._crops:
            x0, y0, x1, y1 = self._windows[row]
            if self._labels is not None:
                mask = self._labels[y0:y1, x0:x1] == self._values[row]
            else:
                mask = self._stack[self._slots[row], y0:y1, x0:x1].copy()
            self._crops[row] = MaskCrop.of(x0, y0, mask)
        return self._crops[row]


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


def soft_binning(fine: int, coarse: int, circular: bool) -> np.ndarray:
    """``(fine, coarse)`` weights that spread each fine bin over its two nearest coarse bins.

    A fine bin whose centre lies a fraction ``w`` of the way from coarse centre ``k`` to
    ``k + 1`` gives ``1 - w`` of its count to bin ``k`` and ``w`` to ``k + 1`` (linear
    interpolation, as in soft-binned HOG/SIFT histograms). A colour near a coarse boundary then
    splits its vote instead of jumping between bins when the shading changes a little. Hue wraps
    around (``circular``); beyond the first and last centres the vote stays in the end bin.
    """
    centres = (np.arange(fine) + 0.5) * coarse / fine - 0.5  # in units of coarse bins
    low = np.floor(centres).astype(int)
    upper = centres - low
    high = low + 1
    if circular:
        low, high = low % coarse, high % coarse
    else:
        low, high = np.clip(low, 0, coarse - 1), np.clip(high, 0, coarse - 1)
    weights = np.zeros((fine, coarse))
    np.add.at(weights, (np.arange(fine), low), 1.0 - upper)
    np.add.at(weights, (np.arange(fine), high), upper)
    return weights


# OpenCV's 8-bit RGB -> HSV conversion (imgproc color_hsv: fixed point with 12 fraction bits,
# hue in [0, 180)), so that the fused histogram kernel counts exactly the bins that
# cv2.cvtColor + cv2.calcHist would (the tests check every 8-bit colour).
_HSV_SHIFT = 12
_HSV_HALF = 1 << (_HSV_SHIFT - 1)
_SATURATION_DIVISOR = np.concatenate(
    [[0], np.rint((255 << _HSV_SHIFT) / np.arange(1.0, 256.0))]
).astype(np.int32)
_HUE_DIVISOR = np.concatenate(
    [[0], np.rint((180 << _HSV_SHIFT) / (6.0 * np.arange(1.0, 256.0)))]
).astype(np.int32)


@numba.njit(cache=True, nogil=True)
def _hue_saturation(r: int, g: int, b: int, saturation_divisor, hue_divisor) -> tuple[int, int]:
    value = max(r, g, b)
    spread = value - min(r, g, b)
    saturation = (spread * saturation_divisor[value] + _HSV_HALF) >> _HSV_SHIFT
    if value == r:
        hue = g - b
    elif value == g:
        hue = b - r + 2 * spread
    else:
        hue = r - g + 4 * spread
    hue = (hue * hue_divisor[spread] + _HSV_HALF) >> _HSV_SHIFT
    return (hue + 180 if hue < 0 else hue), saturation


@numba.njit(cache=True, nogil=True)
def _label_colour_counts(
    rgb, labels, words, top, hue_bin, saturation_bin, saturation_divisor, hue_divisor
) -> np.ndarray:
    """``(top, hue bins, saturation bins)`` float32 pixel counts per label 1..top.

    ``rgb`` is ``(P, 3)``, the image's pixels in order, and ``labels`` their labels, padded
    with zeros to a multiple of 4; ``words`` is ``labels`` read four at a time as uint64, so
    that the background (most of a frame) is skipped four pixels per test.
    """
    out = np.zeros((top, hue_bin.max() + 1, saturation_bin.max() + 1), np.float32)
    for w in range(len(words)):
        if words[w] == 0:
            continue
        for k in range(4 * w, 4 * w + 4):
            label = np.int32(labels[k])
            if label == 0 or label > top:
                continue
            hue, saturation = _hue_saturation(
                np.int32(rgb[k, 0]), np.int32(rgb[k, 1]), np.int32(rgb[k, 2]),
                saturation_divisor, hue_divisor,
            )  # fmt: skip
            out[label - 1, hue_bin[hue], saturation_bin[saturation]] += 1.0
    return out


def label_words(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A uint16 label image as ``(P,)`` labels in pixel order, padded with background (0) to
    a multiple of 4, and the same memory read as uint64 words of four labels: a compiled pass
    skips a word of background with one test."""
    flat = np.ascontiguousarray(labels, dtype=np.uint16).reshape(-1)
    if len(flat) % 4:  # an odd image size
        flat = np.concatenate([flat, np.zeros(4 - len(flat) % 4, np.uint16)])
    return flat, flat.view(np.uint64)


def uniform_bins(count: int, low: float, high: float) -> np.ndarray:
    """``(256,)`` bin of each 8-bit value in ``count`` equal bins over ``[low, high)``, as
    ``cv2.calcHist`` bins an 8-bit plane (``floor((v - low) * count / (high - low))``);
    -1 outside the range."""
    scale = count / (high - low)
    values = np.arange(256)
    bins = np.minimum(np.floor(values * scale - low * scale), count - 1).astype(np.int32)
    return np.where((values >= low) & (values < high), bins, -1).astype(np.int32)


class ColourHistograms:
    """Soft-binned hue-saturation histograms of every detection's visible pixels in one pass.

    One compiled pass over the image converts each labelled pixel to hue and saturation
    (OpenCV's 8-bit HSV) and counts it by (label, hue, saturation) on a grid ``FINE`` times
    finer than ``bins``; the fine counts are then spread linearly onto the coarse bins
    (``soft_binning``). Hue and saturation ignore most of the brightness change between views
    of a person; soft binning stops a colour that lies near a bin boundary (the hue of dark
    brown cloth, for one) from flipping between bins from frame to frame.

    Args:
        bins: ``(hue bins, saturation bins)``.
    """

    FINE = 4  # fine bins per coarse bin along each axis

    def __init__(self, bins: tuple[int, int]) -> None:
        self.bins = (int(bins[0]), int(bins[1]))
        self._hue = soft_binning(self.FINE * self.bins[0], self.bins[0], circular=True).T
        self._saturation = soft_binning(self.FINE * self.bins[1], self.bins[1], circular=False)
        self._hue, self._saturation = (
            np.ascontiguousarray(self._hue, dtype=np.float32),
            np.ascontiguousarray(self._saturation, dtype=np.float32),
        )
        self._hue_bin = uniform_bins(self.FINE * self.bins[0], 0.0, 180.0)
        self._saturation_bin = uniform_bins(self.FINE * self.bins[1], 0.0, 256.0)

    @property
    def size(self) -> int:
        """Length of one histogram, ``hue bins * saturation bins``."""
        return self.bins[0] * self.bins[1]

    def __call__(
        self, rgb: np.ndarray, labels: np.ndarray, label_values: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Histograms of the pixels of each listed label.

        Args:
            rgb: ``(H, W, 3)`` uint8 RGB image.
            labels: ``(H, W)`` uint16 label image, 0 = background.
            label_values: ``(D,)`` the label value (>= 1) of each detection.

        Returns:
            ``(histograms (D, size) float64, each summing to 1 or all 0 without pixels,
            pixels (D,) int: how many pixels carry each label)``.
        """
        values = np.asarray(label_values, dtype=np.int64).reshape(-1)
        if not len(values):
            return np.zeros((0, self.size)), np.zeros(0, dtype=np.int64)
        if values.min() < 1:
            raise ValueError(f"label values must be >= 1 (0 is background), got {values.min()}")
        if labels.dtype != np.uint16 or labels.shape != rgb.shape[:2]:
            raise ValueError(
                f"labels must be uint16 of the image's size {rgb.shape[:2]}, got {labels.dtype} "
                f"{labels.shape}"
            )
        top = int(values.max())
        if top > len(values):  # sparse label values: count them under compact ones
            labels, values = _compact_labels(labels, values)
            top = int(values.max())
        pixels = np.ascontiguousarray(rgb).reshape(-1, 3)
        flat, words = label_words(labels)
        # (label - 1, fine hue, fine saturation); labels above ``top`` are left out
        fine = _label_colour_counts(
            pixels, flat, words, top, self._hue_bin, self._saturation_bin,
            _SATURATION_DIVISOR, _HUE_DIVISOR,
        )  # fmt: skip
        consecutive = len(values) == top and bool(np.all(values == np.arange(1, top + 1)))
        per_label = fine if consecutive else fine[values - 1]
        coarse = (self._hue @ (per_label @ self._saturation)).reshape(len(values), self.size)
        # Each fine count is spread with weights summing to 1: the coarse sums are the counts.
        counts = coarse.sum(axis=1, dtype=np.float64)
        return coarse / np.maximum(counts, 1.0)[:, None], counts.round().astype(np.int64)


def _compact_labels(labels: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``labels`` and ``values`` renumbered 1..U by the distinct values' order, other labels
    set to 0, so that per-label counts are sized by the detections and not by the largest
    value (another encoder's sparse indices)."""
    distinct, compact = np.unique(values, return_inverse=True)
    lookup = np.zeros(np.iinfo(np.uint16).max + 1, dtype=np.uint16)
    fits = distinct <= np.iinfo(np.uint16).max  # larger values label no pixel
    lookup[distinct[fits]] = np.flatnonzero(fits) + 1
    return lookup[labels], compact.reshape(-1).astype(np.int64) + 1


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
    return _feasible_matches(cost, rows, cols)


@numba.njit(cache=True, nogil=True)
def _feasible_matches(cost, rows, cols):
    """``assign``'s result from the solver's ``rows[i] -> cols[i]``: the pairs below
    ``INFEASIBLE``, and the rows and columns left unmatched, in increasing order."""
    matches = np.empty((len(rows), 2), np.int64)
    matched_a = np.zeros(cost.shape[0], np.bool_)
    matched_b = np.zeros(cost.shape[1], np.bool_)
    count = 0
    for i in range(len(rows)):
        if cost[rows[i], cols[i]] < INFEASIBLE:
            matches[count, 0], matches[count, 1] = rows[i], cols[i]
            matched_a[rows[i]] = matched_b[cols[i]] = True
            count += 1
    return matches[:count], _unset(matched_a), _unset(matched_b)


@numba.njit(cache=True, nogil=True)
def _unset(flags):
    """Indices of the False entries of a bool array, in increasing order."""
    out = np.empty(len(flags), np.int64)
    count = 0
    for i in range(len(flags)):
        if not flags[i]:
            out[count] = i
            count += 1
    return out[:count]
