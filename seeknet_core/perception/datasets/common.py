"""The one sample type every loader returns, and the training targets built from it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seeknet_core.perception.losses import IGNORE_LABEL
from seeknet_core.perception.preprocess import Letterbox


@dataclass
class Sample:
    """One annotated image.

    Attributes:
        image: ``(H, W, 3)`` uint8 RGB.
        boxes: ``(G, 4)`` float32 amodal boxes (x_min, y_min, x_max, y_max), pixels; for real
            datasets without amodal annotation the annotated (visible) box.
        instance_labels: ``(H, W)`` uint16, person index + 1 on its visible pixels, 0 elsewhere;
            None when the dataset has no masks (JTA): mask losses are then masked out.
        amodal_masks: ``(G, H, W)`` bool full-extent masks, or None when not annotated.
        visible_fraction: ``(G,)`` float32 visible / amodal area in [0, 1] (NaN if unknown).
        ignore: ``(G,)`` bool, people the detector should neither be rewarded nor punished for
            (crowd regions, too few visible pixels).
        source: where it came from (file name), for messages.
    """

    image: np.ndarray
    boxes: np.ndarray
    instance_labels: np.ndarray | None
    amodal_masks: np.ndarray | None
    visible_fraction: np.ndarray
    ignore: np.ndarray
    source: str = ""

    @property
    def has_masks(self) -> bool:
        return self.instance_labels is not None


@dataclass
class Targets:
    """Training targets of one sample at the network input resolution.

    Attributes:
        image: ``(3, h, w)`` float32 RGB in [0, 1].
        semantic: ``(h, w)`` int64, 1 person, 0 background, ``IGNORE_LABEL`` without masks.
        offsets: ``(2, h, w)`` float32 (dx, dy) to the amodal box centre / offset_scale.
        offset_valid: ``(h, w)`` bool, person pixels of a sample with masks.
        boxes: ``(G, 4)`` float32 amodal boxes, input pixels.
        ignore: ``(G,)`` bool.
    """

    image: np.ndarray
    semantic: np.ndarray
    offsets: np.ndarray
    offset_valid: np.ndarray
    boxes: np.ndarray
    ignore: np.ndarray


def build_targets(
    sample: Sample,
    input_width: int,
    input_height: int,
    offset_scale: float,
    min_visible_pixels: int,
    flip: bool = False,
) -> Targets:
    """Letterbox a sample to the network input and build every target.

    People with fewer than ``min_visible_pixels`` visible pixels at the input resolution are
    marked ignored (they are findable neither by a person nor by the network).

    Args:
        sample: the annotated image.
        input_width: network input width, pixels.
        input_height: network input height, pixels.
        offset_scale: offsets are divided by this, input pixels.
        min_visible_pixels: see above; 0 disables it.
        flip: mirror horizontally (data augmentation).
    """
    h0, w0 = sample.image.shape[:2]
    lb = Letterbox.fit(w0, h0, input_width, input_height)
    image = lb.image(sample.image)
    boxes = lb.boxes_to_input(sample.boxes.reshape(-1, 4))
    ignore = np.asarray(sample.ignore, bool).copy()
    if sample.instance_labels is not None:
        labels = lb.labels(sample.instance_labels.astype(np.uint16))
    else:
        labels = None
    if flip:
        image = image[:, ::-1]
        boxes = np.stack(
            [input_width - boxes[:, 2], boxes[:, 1], input_width - boxes[:, 0], boxes[:, 3]], 1
        )
        labels = labels[:, ::-1] if labels is not None else None
    offsets = np.zeros((2, input_height, input_width), np.float32)
    if labels is None:
        semantic = np.full((input_height, input_width), IGNORE_LABEL, np.int64)
        valid = np.zeros((input_height, input_width), bool)
    else:
        semantic = (labels > 0).astype(np.int64)
        valid = labels > 0
        counts = np.bincount(labels.ravel(), minlength=len(boxes) + 1)[1:]
        if min_visible_pixels > 0:
            ignore |= counts[: len(boxes)] < min_visible_pixels
        centres = np.stack(
            [0.5 * (boxes[:, 0] + boxes[:, 2]), 0.5 * (boxes[:, 1] + boxes[:, 3])], 1
        )
        ys, xs = np.nonzero(valid)
        idx = labels[ys, xs].astype(np.int64) - 1
        offsets[0, ys, xs] = (centres[idx, 0] - (xs + 0.5)) / offset_scale
        offsets[1, ys, xs] = (centres[idx, 1] - (ys + 0.5)) / offset_scale
    return Targets(
        image=np.ascontiguousarray(image.transpose(2, 0, 1), dtype=np.float32) / 255.0,
        semantic=np.ascontiguousarray(semantic),
        offsets=offsets,
        offset_valid=np.ascontiguousarray(valid),
        boxes=boxes.astype(np.float32),
        ignore=ignore,
    )
