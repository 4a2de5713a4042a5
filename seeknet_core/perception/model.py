"""The Box2Pix-style amodal person network (Uhrig et al. 2018, as adapted by the SeekNet paper).

One fully convolutional pass gives four outputs:

- semantic logits ``(B, 2, H, W)`` (background, person) at the input resolution,
- centre offsets ``(B, 2, H, W)``: for each person pixel, the vector (dx, dy) to the centre of
  that person's *amodal* box, divided by ``offset_scale`` pixels,
- box corner deltas ``(B, A, 4)`` for the A priors placed over several backbone levels (SSD
  style), relative to the prior size,
- person logits ``(B, A)`` for the same priors.

The backbone is GoogLeNet-style: a strided stem, then inception modules at strides 8, 16, 32
and an extra inception stage at stride 64 that Box2Pix adds for a larger receptive field. The
semantic/offset decoder fuses 1x1 skip connections from strides 32, 16, 8 and 4 by element-wise
addition after deconvolution upsampling ("Segmentation", Network Structure). Box heads are 1x1
convolutions on the stride 8..64 levels; each prior goes to the level whose theoretical receptive
field, computed with ``RF_out = (RF_in - 1) * s + k``, is closest to twice the prior's larger side
(the paper's rule, after Luo et al. 2016).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from seeknet_core.config import help_field

# Backbone levels that carry box heads, as strides in input pixels.
BOX_LEVEL_STRIDES = (8, 16, 32, 64)
# Strides of the feature maps the semantic/offset decoder fuses (coarse to fine).
DECODER_STRIDES = (32, 16, 8, 4)
# The input must be a multiple of this so that the decoder's upsampled maps align exactly.
INPUT_MULTIPLE = 32
# (height, width) of the amodal shape prior: mean amodal mask in box-normalised coordinates.
TEMPLATE_SIZE = (48, 24)


@dataclass(frozen=True)
class NetworkConfig:
    """Architecture of the network; stored in the checkpoint card and rebuilt from it."""

    width_multiplier: float = help_field(
        0.25, "scales every channel count of the GoogLeNet-style backbone (1.0 = 64..512)"
    )
    decoder_channels: int = help_field(16, "channels of the semantic/offset decoder")
    num_priors: int = help_field(21, "number of prior boxes (the paper uses 21 from k-means)")
    offset_scale: float = help_field(
        32.0, "centre offsets are regressed divided by this, input pixels"
    )

    def __post_init__(self) -> None:
        if not 0.05 <= self.width_multiplier <= 4.0:
            raise ValueError(f"width_multiplier must be in [0.05, 4], got {self.width_multiplier}")
        if self.decoder_channels < 4:
            raise ValueError(f"decoder_channels must be >= 4, got {self.decoder_channels}")
        if self.num_priors < 1:
            raise ValueError(f"num_priors must be >= 1, got {self.num_priors}")
        if self.offset_scale <= 0.0:
            raise ValueError(f"offset_scale must be > 0, got {self.offset_scale}")


@dataclass(frozen=True)
class SegmenterConfig:
    """Inference settings of the segmenter (the node's ROS parameters, the CLI's options)."""

    checkpoint: str = help_field(
        "", "path of the .pt checkpoint (card: same name, .json); empty = the packaged default"
    )
    input_width: int = help_field(
        0, "network input width, pixels, a multiple of 32; 0 = the checkpoint's training size"
    )
    input_height: int = help_field(
        0, "network input height, pixels, a multiple of 32; 0 = the checkpoint's training size"
    )
    # Both chosen on the 300 validation frames of the training families 1-4, never on the
    # held-out ones (docs/perception.md, "Group-aware suppression"): linear Soft-NMS at IoU 0.35
    # had, with the previous (256x192) network and a score threshold of 0.28, the precision of
    # the former hard NMS (IoU 0.45) at 0.35 (83.1 %) and found 1.1 % more people. The packaged
    # 320x256 network reaches that precision from 0.30 (83.8 %; 82.8 % at 0.29).
    score_threshold: float = help_field(
        0.30, "minimum person confidence of a detection after Soft-NMS decay, [0, 1]"
    )
    nms_threshold: float = help_field(
        0.35,
        "Soft-NMS IoU: a box overlapping a higher-scoring detection by more than this has its "
        "score multiplied by 1 - IoU (and is dropped if it falls below score_threshold), [0, 1]",
    )
    min_mask_pixels: int = help_field(
        6, "detections with fewer visible pixels (source image resolution) are dropped"
    )
    max_detections: int = help_field(32, "at most this many detections per frame")
    backend: Literal["onnx", "torch"] = help_field(
        "onnx", "inference engine: onnx (onnxruntime, the faster on CPU) or torch (eager)"
    )
    threads: int = help_field(1, "CPU threads for inference")

    def __post_init__(self) -> None:
        for name in ("input_width", "input_height"):
            value = getattr(self, name)
            if value < 0 or value % INPUT_MULTIPLE:
                raise ValueError(f"{name} must be 0 or a positive multiple of 32, got {value}")
        if not 0.0 <= self.score_threshold <= 1.0:
            raise ValueError(f"score_threshold must be in [0, 1], got {self.score_threshold}")
        if not 0.0 <= self.nms_threshold <= 1.0:
            raise ValueError(f"nms_threshold must be in [0, 1], got {self.nms_threshold}")
        if self.min_mask_pixels < 0 or self.max_detections < 1:
            raise ValueError("min_mask_pixels must be >= 0 and max_detections >= 1")
        if self.threads < 1:
            raise ValueError(f"threads must be >= 1, got {self.threads}")


def channels(base: int, width_multiplier: float) -> int:
    """A channel count ``base * width_multiplier`` rounded to a multiple of 4 (at least 4)."""
    return max(4, round(base * width_multiplier / 4.0) * 4)


def receptive_field(layers: list[tuple[int, int]]) -> int:
    """Theoretical receptive field (input pixels) of one output unit after ``layers``.

    Args:
        layers: (kernel size, stride) of each layer from the input to the output.

    Applies the paper's recursion ``RF_out = (RF_in - 1) * s + k`` from the output unit
    (RF = 1) back through the layers to the input.
    """
    rf = 1
    for kernel, stride in reversed(layers):
        rf = (rf - 1) * stride + kernel
    return rf


class ConvBN(nn.Sequential):
    """Convolution, batch norm, ReLU."""

    def __init__(self, c_in: int, c_out: int, kernel: int, stride: int = 1) -> None:
        super().__init__(
            nn.Conv2d(c_in, c_out, kernel, stride, kernel // 2, bias=False),
            nn.BatchNorm2d(c_out),
            nn.ReLU(inplace=True),
        )


class Inception(nn.Module):
    """A GoogLeNet inception module with the 5x5 branch factorised into two 3x3 (Inception-v2).

    Branches: 1x1; 1x1 -> 3x3; 1x1 -> 3x3 -> 3x3; 3x3 max-pool -> 1x1; outputs concatenated.
    Its largest effective kernel is 5 (for the receptive-field rule).
    """

    kernel = 5

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__()
        quarter = max(4, c_out // 4)
        last = c_out - 3 * quarter
        self.b1 = ConvBN(c_in, quarter, 1)
        self.b3 = nn.Sequential(ConvBN(c_in, quarter, 1), ConvBN(quarter, quarter, 3))
        self.b5 = nn.Sequential(
            ConvBN(c_in, quarter // 2 or 1, 1),
            ConvBN(quarter // 2 or 1, quarter, 3),
            ConvBN(quarter, quarter, 3),
        )
        self.bp = nn.Sequential(nn.MaxPool2d(3, 1, 1), ConvBN(c_in, last, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.b1(x), self.b3(x), self.b5(x), self.bp(x)], dim=1)


class Box2PixNet(nn.Module):
    """GoogLeNet-style backbone with Box2Pix heads; see the module docstring for the outputs.

    Args:
        config: the architecture.
        priors: ``(P, 2)`` float prior (width, height) in input pixels, from k-means.

    The priors and the assignment of priors to levels are buffers, so they travel with the
    state dict. ``forward`` returns ``(semantic, offsets, box_deltas, class_logits)`` with the A
    anchors ordered level by level, then row, column, prior (see :func:`anchor_boxes`).
    """

    def __init__(self, config: NetworkConfig, priors: np.ndarray) -> None:
        super().__init__()
        priors = np.asarray(priors, dtype=np.float32)
        if priors.ndim != 2 or priors.shape[1] != 2 or len(priors) != config.num_priors:
            raise ValueError(f"priors must be ({config.num_priors}, 2), got {priors.shape}")
        self.config = config
        m = config.width_multiplier
        c2, c4 = channels(32, m), channels(64, m)
        c8, c16, c32, c64 = channels(128, m), channels(192, m), channels(256, m), channels(256, m)
        self.stem = nn.Sequential(ConvBN(3, c2, 3, 2), ConvBN(c2, c4, 3, 2))  # stride 4
        self.stage8 = nn.Sequential(nn.MaxPool2d(3, 2, 1), Inception(c4, c8), Inception(c8, c8))
        self.stage16 = nn.Sequential(
            nn.MaxPool2d(3, 2, 1), Inception(c8, c16), Inception(c16, c16)
        )
        self.stage32 = nn.Sequential(
            nn.MaxPool2d(3, 2, 1), Inception(c16, c32), Inception(c32, c32)
        )
        # Box2Pix's extra inception stage: a larger receptive field for people close by.
        self.stage64 = nn.Sequential(nn.MaxPool2d(3, 2, 1), Inception(c32, c64))
        level_channels = {4: c4, 8: c8, 16: c16, 32: c32, 64: c64}
        # Layers (kernel, stride) from the input to each level's output, for the RF rule.
        stem = [(3, 2), (3, 2)]
        stage = [(3, 2), (Inception.kernel, 1), (Inception.kernel, 1)]
        layers = {
            8: stem + stage,
            16: stem + stage * 2,
            32: stem + stage * 3,
            64: [*(stem + stage * 3), (3, 2), (Inception.kernel, 1)],
        }
        self.level_rf = {s: receptive_field(layers[s]) for s in BOX_LEVEL_STRIDES}
        assignment = assign_priors_to_levels(priors, [self.level_rf[s] for s in BOX_LEVEL_STRIDES])
        self.register_buffer("priors", torch.from_numpy(priors))
        self.register_buffer("prior_level", torch.from_numpy(assignment.astype(np.int64)))
        # Data statistics set by the trainer, used by the assembly only: the mean amodal mask of
        # people seen whole, in box-normalised coordinates, and their median box width / height
        # (0 = unknown: boxes cut by the image border are then not extended).
        self.register_buffer("amodal_template", torch.zeros(TEMPLATE_SIZE))
        self.register_buffer("amodal_aspect", torch.zeros(()))
        self.box_heads = nn.ModuleList()
        self.cls_heads = nn.ModuleList()
        for level, stride in enumerate(BOX_LEVEL_STRIDES):
            n = int((assignment == level).sum())
            c = level_channels[stride]
            self.box_heads.append(nn.Conv2d(c, 4 * n, 1) if n else nn.Identity())
            self.cls_heads.append(nn.Conv2d(c, n, 1) if n else nn.Identity())
        # Focal-loss prior init (Lin et al. 2017, section 4.1): p(person) = 0.01 at start.
        for head in self.cls_heads:
            if isinstance(head, nn.Conv2d):
                nn.init.normal_(head.weight, std=0.01)
                nn.init.constant_(head.bias, -math.log((1 - 0.01) / 0.01))
        d = config.decoder_channels
        self.lateral = nn.ModuleDict(
            {str(s): nn.Conv2d(level_channels[s], d, 1) for s in DECODER_STRIDES}
        )
        self.up = nn.ModuleList(
            nn.ConvTranspose2d(d, d, 4, 2, 1, groups=d, bias=False) for _ in DECODER_STRIDES[1:]
        )
        self.pixel_head = nn.Sequential(ConvBN(d, d, 3), nn.Conv2d(d, 4, 1))
        self.final_up = nn.ConvTranspose2d(4, 4, 8, 4, 2, groups=4, bias=False)
        for conv in [*self.up, self.final_up]:
            _bilinear_deconv_grouped(conv)

    def forward(
        self, image: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Args: image ``(B, 3, H, W)`` float RGB in [0, 1], H and W multiples of 32."""
        x = (image - 0.5) / 0.25
        f4 = self.stem(x)
        f8 = self.stage8(f4)
        f16 = self.stage16(f8)
        f32 = self.stage32(f16)
        feats = {4: f4, 8: f8, 16: f16, 32: f32}
        if isinstance(self.box_heads[-1], nn.Conv2d):  # only computed when a prior uses it
            feats[64] = self.stage64(f32)
        y = self.lateral["32"](f32)
        for up, stride in zip(self.up, DECODER_STRIDES[1:], strict=True):
            y = F.relu(up(y) + self.lateral[str(stride)](feats[stride]))
        pixel = self.final_up(self.pixel_head(y))
        semantic, offsets = pixel[:, :2], pixel[:, 2:]
        batch = image.shape[0]
        boxes, logits = [], []
        for level, stride in enumerate(BOX_LEVEL_STRIDES):
            head = self.box_heads[level]
            if not isinstance(head, nn.Conv2d):
                continue
            b = head(feats[stride])  # (B, 4n, h, w)
            c = self.cls_heads[level](feats[stride])  # (B, n, h, w)
            n = c.shape[1]
            boxes.append(b.view(batch, n, 4, -1).permute(0, 3, 1, 2).reshape(batch, -1, 4))
            logits.append(c.view(batch, n, -1).permute(0, 2, 1).reshape(batch, -1))
        return semantic, offsets, torch.cat(boxes, 1), torch.cat(logits, 1)


def _bilinear_deconv_grouped(conv: nn.ConvTranspose2d) -> None:
    """Bilinear init for a depth-wise (groups = channels) transposed convolution."""
    k = conv.kernel_size[0]
    factor = (k + 1) // 2
    center = factor - 1 if k % 2 == 1 else factor - 0.5
    og = np.ogrid[:k, :k]
    filt = (1 - abs(og[0] - center) / factor) * (1 - abs(og[1] - center) / factor)
    with torch.no_grad():
        conv.weight.copy_(torch.from_numpy(filt.astype(np.float32)).expand_as(conv.weight))


def assign_priors_to_levels(priors: np.ndarray, level_rf: list[int]) -> np.ndarray:
    """The level index of each prior: theoretical RF closest (in log scale) to 2 * larger side.

    Args:
        priors: ``(P, 2)`` prior (width, height), input pixels.
        level_rf: theoretical receptive field of each box level, input pixels.

    Returns:
        ``(P,)`` int level indices.
    """
    want = 2.0 * np.max(np.asarray(priors, dtype=np.float64), axis=1)
    rf = np.asarray(level_rf, dtype=np.float64)
    return np.argmin(np.abs(np.log(want[:, None]) - np.log(rf[None, :])), axis=1)


def anchor_boxes(
    priors: np.ndarray, prior_level: np.ndarray, input_width: int, input_height: int
) -> np.ndarray:
    """Every prior placed at every cell centre of its level, in the network's output order.

    Args:
        priors: ``(P, 2)`` (width, height), input pixels.
        prior_level: ``(P,)`` level index into ``BOX_LEVEL_STRIDES``.
        input_width: network input width, pixels.
        input_height: network input height, pixels.

    Returns:
        ``(A, 4)`` float32 anchors (x_min, y_min, x_max, y_max), input pixels.
    """
    out = []
    for level, stride in enumerate(BOX_LEVEL_STRIDES):
        sizes = priors[prior_level == level]
        if len(sizes) == 0:
            continue
        h = math.ceil(input_height / stride)
        w = math.ceil(input_width / stride)
        cy, cx = np.meshgrid(
            (np.arange(h) + 0.5) * stride, (np.arange(w) + 0.5) * stride, indexing="ij"
        )
        centres = np.stack([cx.ravel(), cy.ravel()], axis=1)  # (h*w, 2)
        half = 0.5 * sizes[None, :, :]  # (1, n, 2)
        c = centres[:, None, :]
        boxes = np.concatenate([c - half, c + half], axis=2)  # (h*w, n, 4)
        out.append(boxes.reshape(-1, 4))
    return np.concatenate(out, 0).astype(np.float32)


def encode_boxes(boxes: np.ndarray | torch.Tensor, anchors: np.ndarray | torch.Tensor):
    """Corner deltas of ``boxes`` relative to ``anchors`` (both ``(..., 4)``), per prior size."""
    aw = anchors[..., 2] - anchors[..., 0]
    ah = anchors[..., 3] - anchors[..., 1]
    scale = [aw, ah, aw, ah]
    parts = [(boxes[..., i] - anchors[..., i]) / scale[i] for i in range(4)]
    stack = torch.stack if isinstance(boxes, torch.Tensor) else np.stack
    return stack(parts, -1)


def decode_boxes(deltas: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """Inverse of :func:`encode_boxes`: ``(..., 4)`` boxes in input pixels."""
    aw = anchors[..., 2] - anchors[..., 0]
    ah = anchors[..., 3] - anchors[..., 1]
    scale = np.stack([aw, ah, aw, ah], -1)
    return anchors + deltas * scale
