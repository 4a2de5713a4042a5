"""Synthetic frames of box-shaped people, for tracker tests and the speed benchmark.

Each person is a filled amodal box in a flat colour; nearer people (and occluders) paint over
farther ones, so the label image, the visible fractions and the masks are consistent the way a
segmentation network's outputs are.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from seeknet_core.records import DETECTION_DTYPE


class SyntheticFrame(NamedTuple):
    """Tracker inputs for one frame.

    Attributes:
        detections: ``DETECTION_DTYPE`` rows, one per person with a visible pixel.
        labels: ``(H, W)`` uint16, detection index + 1 per visible pixel.
        amodal_masks: ``(D, H, W)`` bool.
        image: ``(H, W, 3)`` uint8 RGB.
        person_ids: ``(D,)`` which input person each detection row is.
    """

    detections: np.ndarray
    labels: np.ndarray
    amodal_masks: np.ndarray
    image: np.ndarray
    person_ids: np.ndarray


def render_people(
    boxes: np.ndarray,
    colours: np.ndarray,
    depths: np.ndarray,
    shape: tuple[int, int] = (240, 320),
    occluders: np.ndarray | None = None,
    scores: np.ndarray | None = None,
) -> SyntheticFrame:
    """Draw people as boxes, far to near, and detect every one with a visible pixel.

    Args:
        boxes: ``(P, 4)`` amodal boxes ``(x_min, y_min, x_max, y_max)``, pixels.
        colours: ``(P, 3)`` uint8 RGB colour of each person.
        depths: ``(P,)`` distance from the camera; nearer people hide farther ones.
        shape: ``(H, W)`` of the image.
        occluders: ``(K, 4)`` grey boxes in front of everybody (obstacles).
        scores: ``(P,)`` detection confidences; default: the visible fraction.

    Returns:
        The frame's detections, label image, amodal masks and RGB image.
    """
    height, width = shape
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    owner = np.full(shape, -1, dtype=np.int64)
    image = np.full((height, width, 3), 235, dtype=np.uint8)
    amodal = np.zeros((len(boxes), height, width), dtype=bool)
    for person in np.argsort(-np.asarray(depths), kind="stable"):
        x0, y0, x1, y1 = np.clip(np.round(boxes[person]), 0, [width, height, width, height])
        region = (slice(int(y0), int(y1)), slice(int(x0), int(x1)))
        amodal[person][region] = True
        owner[region] = person
        image[region] = colours[person]
    for box in np.zeros((0, 4)) if occluders is None else np.asarray(occluders):
        x0, y0, x1, y1 = np.clip(np.round(box), 0, [width, height, width, height]).astype(int)
        owner[y0:y1, x0:x1] = -1
        image[y0:y1, x0:x1] = 90
    visible_pixels = np.bincount(owner[owner >= 0], minlength=len(boxes))
    amodal_pixels = amodal.reshape(len(boxes), height * width).sum(axis=1)
    seen = np.flatnonzero(visible_pixels > 0)
    detections = np.zeros(len(seen), dtype=DETECTION_DTYPE)
    for k, name in enumerate(("x_min", "y_min", "x_max", "y_max")):
        detections[name] = boxes[seen, k]
    fraction = visible_pixels[seen] / np.maximum(amodal_pixels[seen], 1)
    detections["visible_fraction"] = fraction
    detections["score"] = fraction if scores is None else np.asarray(scores)[seen]
    detections["index"] = np.arange(len(seen))
    lookup = np.zeros(len(boxes) + 1, dtype=np.uint16)
    lookup[seen + 1] = np.arange(1, len(seen) + 1)
    labels = lookup[owner + 1]
    return SyntheticFrame(detections, labels, amodal[seen], image, seen)
