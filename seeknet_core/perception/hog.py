"""Baseline: OpenCV's HOG + linear SVM people detector (Dalal and Triggs 2005).

``cv2.HOGDescriptor_getDefaultPeopleDetector()`` scans 64x128 windows, so people shorter than
about 128 pixels are only found after upscaling; ``upscale`` enlarges the image first. The
detector gives window boxes, shrunk by the training margin (see ``HogConfig``); its "visible
mask" is the box (later, higher-scoring boxes painted on top) and its "amodal mask" the box as
well, so that it produces the same ``SegmentationResult`` as the network and is scored by the
same metrics. Scores are the SVM margins squashed by a logistic function.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from seeknet_core.config import help_field
from seeknet_core.perception.assembly import make_detections, select_detections
from seeknet_core.perception.inference import SegmentationResult


@dataclass(frozen=True)
class HogConfig:
    """Settings of the HOG people detector baseline."""

    upscale: float = help_field(2.0, "image scale factor before detection (window is 64x128)")
    win_stride: int = help_field(8, "sliding-window stride, pixels of the scaled image")
    scale: float = help_field(1.05, "pyramid scale step")
    hit_threshold: float = help_field(0.0, "SVM margin threshold (OpenCV hitThreshold)")
    # Dalal and Triggs 2005, section 4: the 64x128 training windows hold the person with about
    # 16 pixels of margin on all four sides (a ~96 px tall, ~32 px wide body); removing it turns
    # a window into a person box comparable to the ground-truth boxes.
    margin_x: float = help_field(0.25, "window width removed on each side, fraction")
    margin_y: float = help_field(0.125, "window height removed on top and bottom, fraction")
    score_threshold: float = help_field(0.5, "minimum logistic score of a kept detection")
    nms_threshold: float = help_field(
        0.45, "Soft-NMS: IoU above which a lower-scoring box's score is multiplied by 1 - IoU"
    )
    max_detections: int = help_field(32, "at most this many detections per image")


class HogDetector:
    """HOG people detector with the segmenter's output type."""

    def __init__(self, config: HogConfig | None = None) -> None:
        self.config = config or HogConfig()
        self.hog = cv2.HOGDescriptor()
        self.hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())

    def _detect(self, image: np.ndarray, score_threshold: float) -> np.ndarray:
        """``(K, 5)`` float32 (x_min, y_min, x_max, y_max, score) after Soft-NMS, source pixels."""
        c = self.config
        grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        if c.upscale != 1.0:
            grey = cv2.resize(
                grey, None, fx=c.upscale, fy=c.upscale, interpolation=cv2.INTER_LINEAR
            )
        rects, weights = self.hog.detectMultiScale(
            grey, hitThreshold=c.hit_threshold, winStride=(c.win_stride, c.win_stride),
            scale=c.scale,
        )  # fmt: skip
        if len(rects) == 0:
            return np.zeros((0, 5), np.float32)
        rects = np.asarray(rects, np.float32).reshape(-1, 4) / c.upscale
        margin = rects[:, 2:] * np.array([c.margin_x, c.margin_y], np.float32)
        boxes = np.concatenate([rects[:, :2] + margin, rects[:, :2] + rects[:, 2:] - margin], 1)
        scores = 1.0 / (1.0 + np.exp(-np.asarray(weights, np.float32).ravel()))
        boxes, scores = select_detections(
            boxes, scores, score_threshold, c.nms_threshold, c.max_detections
        )
        return np.concatenate([boxes, scores[:, None]], 1).astype(np.float32)

    def __call__(self, image: np.ndarray) -> SegmentationResult:
        """Detect people in an ``(H, W, 3)`` uint8 RGB image (any size)."""
        return self.result_and_boxes(image, self.config.score_threshold)[0]

    def result_and_boxes(
        self, image: np.ndarray, low_threshold: float
    ) -> tuple[SegmentationResult, np.ndarray]:
        """The result at the score threshold and all boxes down to ``low_threshold`` (one scan).

        Returns:
            the result and ``(K, 5)`` float32 (x_min, y_min, x_max, y_max, score) rows.
        """
        h, w = image.shape[:2]
        found = self._detect(image, min(low_threshold, self.config.score_threshold))
        scored = found[found[:, 4] >= low_threshold]
        found = found[found[:, 4] >= self.config.score_threshold]
        boxes, scores = found[:, :4], found[:, 4]
        labels = np.zeros((h, w), np.uint16)
        amodal = np.zeros((len(boxes), h, w), bool)
        for k in range(len(boxes) - 1, -1, -1):  # lowest score first: higher ones on top
            x0, y0 = max(int(boxes[k, 0]), 0), max(int(boxes[k, 1]), 0)
            x1, y1 = min(int(np.ceil(boxes[k, 2])), w), min(int(np.ceil(boxes[k, 3])), h)
            labels[y0:y1, x0:x1] = k + 1
            amodal[k, y0:y1, x0:x1] = True
        result = SegmentationResult(make_detections(boxes, scores, labels, amodal), labels, amodal)
        return result, scored
