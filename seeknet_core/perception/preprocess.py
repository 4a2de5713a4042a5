"""Letterboxing: fit an image of any size into the network input, and map results back.

The image is scaled by one factor (aspect ratio kept) to fit inside the input, centred, and the
border filled with mid grey. :class:`Letterbox` holds the transform so that boxes and masks
computed at the network resolution go back to the source image exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from seeknet_core.errors import UserError

PAD_VALUE = 128


@dataclass(frozen=True)
class Letterbox:
    """Source (width, height) -> network input (width, height): ``dst = src * scale + pad``."""

    src_width: int
    src_height: int
    dst_width: int
    dst_height: int
    scale: float
    pad_x: int
    pad_y: int
    inner_width: int  # size of the scaled image inside the input, pixels
    inner_height: int

    @classmethod
    def fit(cls, src_width: int, src_height: int, dst_width: int, dst_height: int) -> Letterbox:
        """The transform of a ``src_width x src_height`` source into the network input."""
        if src_width < 1 or src_height < 1:
            raise UserError(f"image must be at least 1x1 pixels, got {src_width}x{src_height}")
        scale = min(dst_width / src_width, dst_height / src_height)
        inner_w = max(1, min(dst_width, round(src_width * scale)))
        inner_h = max(1, min(dst_height, round(src_height * scale)))
        return cls(
            src_width, src_height, dst_width, dst_height, scale,
            (dst_width - inner_w) // 2, (dst_height - inner_h) // 2, inner_w, inner_h,
        )  # fmt: skip

    def image(self, image: np.ndarray) -> np.ndarray:
        """Letterbox an ``(H, W, 3)`` uint8 image to ``(dst_height, dst_width, 3)`` uint8."""
        interp = cv2.INTER_AREA if self.scale < 1.0 else cv2.INTER_LINEAR
        inner = cv2.resize(image, (self.inner_width, self.inner_height), interpolation=interp)
        out = np.full((self.dst_height, self.dst_width, 3), PAD_VALUE, np.uint8)
        out[
            self.pad_y : self.pad_y + self.inner_height, self.pad_x : self.pad_x + self.inner_width
        ] = inner
        return out

    def labels(self, labels: np.ndarray) -> np.ndarray:
        """Letterbox an integer label image (nearest neighbour), border 0."""
        inner = cv2.resize(
            labels, (self.inner_width, self.inner_height), interpolation=cv2.INTER_NEAREST
        )
        out = np.zeros((self.dst_height, self.dst_width), labels.dtype)
        out[
            self.pad_y : self.pad_y + self.inner_height, self.pad_x : self.pad_x + self.inner_width
        ] = inner
        return out

    def boxes_to_input(self, boxes: np.ndarray) -> np.ndarray:
        """``(N, 4)`` source-pixel boxes -> network-input pixels."""
        offset = np.array([self.pad_x, self.pad_y, self.pad_x, self.pad_y], np.float32)
        return np.asarray(boxes, np.float32) * self.scale + offset

    def boxes_to_source(self, boxes: np.ndarray) -> np.ndarray:
        """``(N, 4)`` network-input boxes -> source pixels (not clipped: amodal boxes may leave
        the image)."""
        offset = np.array([self.pad_x, self.pad_y, self.pad_x, self.pad_y], np.float32)
        return (np.asarray(boxes, np.float32) - offset) / self.scale

    def maps_to_source(self, maps: np.ndarray) -> np.ndarray:
        """``(C, dst_height, dst_width)`` float maps -> ``(C, src_height, src_width)``, bilinear.

        Used for the network's logits and offsets, so that masks are decided at the source
        resolution (thin limbs survive, edges align) instead of upsampling label images.
        """
        inner = np.asarray(maps, np.float32)[
            :,
            self.pad_y : self.pad_y + self.inner_height,
            self.pad_x : self.pad_x + self.inner_width,
        ]
        # Channel by channel: the same values as one interleaved resize, without transposing
        # the maps there and back.
        size = (self.src_width, self.src_height)
        return np.stack([cv2.resize(c, size, interpolation=cv2.INTER_LINEAR) for c in inner])

    def labels_to_source(self, labels: np.ndarray) -> np.ndarray:
        """A ``(dst_height, dst_width)`` label image -> ``(src_height, src_width)`` (nearest)."""
        inner = labels[
            self.pad_y : self.pad_y + self.inner_height, self.pad_x : self.pad_x + self.inner_width
        ]
        return cv2.resize(
            inner, (self.src_width, self.src_height), interpolation=cv2.INTER_NEAREST
        )
