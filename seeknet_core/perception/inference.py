"""Run the segmenter on images of any size: checkpoint loading, letterboxing, inference, assembly.

A checkpoint is two files side by side: ``<name>.pt``, the network's state dict written by
``torch.save`` and read with ``torch.load(..., weights_only=True)``, and ``<name>.json``, its card
(architecture, training input size, priors, data, command, seed, wall time, metrics). Nothing is
ever downloaded.

Two engines run the same network: eager PyTorch and onnxruntime (the network exported to ONNX in
memory when the segmenter is built). onnxruntime is the default because it is the faster on CPU
(measured by ``bench/perception_speed.py``, see docs/perception.md); both give the same outputs
up to float rounding (``test/core/test_perception_inference.py``).
"""

from __future__ import annotations

import io
import json
import subprocess
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from seeknet_core.config import ConfigError, from_dict
from seeknet_core.errors import UserError
from seeknet_core.perception import assembly
from seeknet_core.perception.model import (
    INPUT_MULTIPLE,
    Box2PixNet,
    NetworkConfig,
    SegmenterConfig,
    anchor_boxes,
    decode_boxes,
)
from seeknet_core.perception.preprocess import Letterbox
from seeknet_core.weights import load_weights

CARD_FORMAT = "seeknet-segmenter"
CARD_VERSION = 1


def default_checkpoint() -> Path:
    """The packaged default checkpoint, ``seeknet_core/checkpoints/segmenter.pt``."""
    return Path(__file__).resolve().parents[1] / "checkpoints" / "segmenter.pt"


def card_path(checkpoint: str | Path) -> Path:
    """The card beside a checkpoint: same name, ``.json``."""
    return Path(checkpoint).with_suffix(".json")


def git_revision() -> str:
    """The current git commit of this source tree, or '' outside a checkout."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


def save_checkpoint(path: str | Path, net: Box2PixNet, card: dict) -> None:
    """Write the state dict to ``path`` and ``card`` (plus format fields) beside it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".pt.tmp")
    torch.save(net.state_dict(), tmp)
    tmp.replace(path)
    full = {"format": CARD_FORMAT, "version": CARD_VERSION, **card}
    card_path(path).write_text(json.dumps(full, indent=2) + "\n")


def load_network(path: str | Path) -> tuple[Box2PixNet, dict]:
    """Rebuild the network of a checkpoint and load its weights (``weights_only=True``).

    Raises:
        UserError: the checkpoint or its card is missing, unreadable or inconsistent; the
            message names the file.
    """
    path = Path(path)
    card_file = card_path(path)
    if not path.is_file():
        raise UserError(
            f"{path}: no such checkpoint file (nothing is downloaded; train one with "
            "`seeknet train-perception` or use the packaged default)"
        )
    if not card_file.is_file():
        raise UserError(f"{card_file}: checkpoint card missing (expected beside {path.name})")
    try:
        card = json.loads(card_file.read_text())
    except ValueError as exc:
        raise UserError(f"{card_file}: corrupt checkpoint card: {exc}") from exc
    if card.get("format") != CARD_FORMAT:
        raise UserError(f"{card_file}: not a segmenter card (format {card.get('format')!r})")
    try:
        network = from_dict(NetworkConfig, card["network"])
        priors = np.asarray(card["priors"], np.float32)
        net = Box2PixNet(network, priors)
    except (KeyError, ValueError, TypeError, ConfigError) as exc:
        raise UserError(f"{card_file}: invalid network description: {exc}") from exc
    # The training record names the network the weights were trained as; an edited field shows
    # here, also one the weights' shapes do not reveal (offset_scale).
    trained = card.get("training", {}).get("config", {}).get("network", {})
    for name, value in card["network"].items():
        if name in trained and trained[name] != value:
            raise UserError(
                f"{card_file}: network.{name} is {value}, but the weights were trained with "
                f"{trained[name]} (training.config.network)"
            )
    load_weights(net, path)
    net.eval()
    return net, card


@dataclass
class SegmentationResult:
    """The segmenter's output for one image, at the source resolution.

    Attributes:
        detections: ``(N,)`` DETECTION_DTYPE; amodal boxes in source pixels, clipped to the
            image, score = person confidence, visible_fraction estimate, index = row.
        instance_labels: ``(H, W)`` uint16, detection index + 1 on visible pixels, 0 elsewhere.
        amodal_masks: ``(N, H, W)`` bool full-extent masks, clipped to the image, may overlap.
    """

    detections: np.ndarray
    instance_labels: np.ndarray
    amodal_masks: np.ndarray


class Segmenter:
    """The amodal person segmenter: checkpoint + engine + assembly.

    Args:
        config: inference settings; ``config.checkpoint`` empty means the packaged default.
            ``config.threads`` also sets torch's process-wide thread count.

    Raises:
        UserError: missing or corrupt checkpoint, or an input size that is not a multiple of 32.
    """

    def __init__(self, config: SegmenterConfig | None = None) -> None:
        config = config or SegmenterConfig()
        path = Path(config.checkpoint) if config.checkpoint else default_checkpoint()
        self.net, self.card = load_network(path)
        self.checkpoint = path
        width = config.input_width or int(self.card["input_size"][0])
        height = config.input_height or int(self.card["input_size"][1])
        if width % INPUT_MULTIPLE or height % INPUT_MULTIPLE:
            raise UserError(f"input size {width}x{height} must be multiples of {INPUT_MULTIPLE}")
        self.config = replace(config, input_width=width, input_height=height)
        self.offset_scale = self.net.config.offset_scale
        self.anchors = anchor_boxes(
            self.net.priors.numpy(), self.net.prior_level.numpy(), width, height
        )
        self.template = self.net.amodal_template.numpy().astype(np.float32)
        self.aspect = float(self.net.amodal_aspect)
        self._letterboxes: dict[tuple[int, int], Letterbox] = {}
        torch.set_num_threads(config.threads)
        self._session = None
        if config.backend == "onnx":
            self._session = self._onnx_session(config.threads)
        assembly.compile_kernels()

    def _onnx_session(self, threads: int):
        import onnxruntime as ort

        dummy = torch.zeros(1, 3, self.config.input_height, self.config.input_width)
        buffer = io.BytesIO()
        with warnings.catch_warnings():
            # The TorchScript exporter is deprecated in favour of torch.export (needs onnxscript,
            # not a dependency); it exports this static graph exactly.
            warnings.simplefilter("ignore", DeprecationWarning)
            torch.onnx.export(
                self.net, (dummy,), buffer, dynamo=False, opset_version=17,
                input_names=["image"],
                output_names=["semantic", "offsets", "box_deltas", "class_logits"],
            )  # fmt: skip
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        return ort.InferenceSession(buffer.getvalue(), options, providers=["CPUExecutionProvider"])

    def letterbox(self, width: int, height: int) -> Letterbox:
        """The (cached) letterbox transform for a source of ``width x height`` pixels."""
        key = (width, height)
        if key not in self._letterboxes:
            self._letterboxes[key] = Letterbox.fit(
                width, height, self.config.input_width, self.config.input_height
            )
        return self._letterboxes[key]

    def forward(self, batch: np.ndarray) -> tuple[np.ndarray, ...]:
        """Run the network on ``(B, 3, h, w)`` float32 RGB in [0, 1] with the chosen engine.

        Returns:
            numpy ``semantic (B, 2, h, w)``, ``offsets (B, 2, h, w)`` (offset_scale units),
            ``box_deltas (B, A, 4)``, ``class_logits (B, A)``.
        """
        batch = np.ascontiguousarray(batch, dtype=np.float32)
        if self._session is not None:
            return tuple(self._session.run(None, {"image": batch}))
        with torch.inference_mode():
            return tuple(t.numpy() for t in self.net(torch.from_numpy(batch)))

    def _prepare(self, image: np.ndarray) -> tuple[np.ndarray, Letterbox]:
        image = np.asarray(image)
        if image.ndim == 2:
            image = np.repeat(image[:, :, None], 3, axis=2)
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise UserError(
                f"image must be (H, W, 3) or (H, W) uint8, got {image.shape} {image.dtype}"
            )
        lb = self.letterbox(image.shape[1], image.shape[0])
        batch = lb.image(image).transpose(2, 0, 1)[None].astype(np.float32) * (1.0 / 255.0)
        return batch, lb

    def _boxes(self, deltas: np.ndarray, logits: np.ndarray, threshold: float, lb: Letterbox):
        scores = 1.0 / (1.0 + np.exp(-logits))
        candidates = np.flatnonzero(scores >= threshold)
        boxes = decode_boxes(deltas[candidates], self.anchors[candidates])
        # Clipped to the image, as the ground truth the network learnt from is: it never
        # learnt the part of a person outside the frame (measured on validation frames:
        # clipping before NMS raised Acc_cls 0.3 and AP50 0.3 points).
        x0, y0, x1, y1 = lb.boxes_to_input([[0, 0, lb.src_width, lb.src_height]])[0]
        boxes = np.clip(boxes, (x0, y0, x0, y0), (x1, y1, x1, y1)).astype(np.float32)
        return assembly.select_detections(
            boxes,
            scores[candidates],
            threshold,
            self.config.nms_threshold,
            self.config.max_detections,
        )

    def __call__(self, image: np.ndarray) -> SegmentationResult:
        """Segment the people of one image.

        Args:
            image: ``(H, W, 3)`` uint8 RGB (or ``(H, W)`` uint8 grey), any size.
        """
        return self.result_and_boxes(image, self.config.score_threshold)[0]

    def result_and_boxes(
        self, image: np.ndarray, low_threshold: float
    ) -> tuple[SegmentationResult, np.ndarray]:
        """The result at the operating threshold and, from the same pass, all boxes down to
        ``low_threshold`` (for average precision).

        Soft-NMS never lets a lower score decay a higher one, so the detections above the
        operating threshold are the same as when Soft-NMS runs on them alone.

        Returns:
            the result and ``(K, 5)`` float32 rows (x_min, y_min, x_max, y_max, score) after
            Soft-NMS (decayed scores), source pixels.
        """
        batch, lb = self._prepare(image)
        semantic, offsets, deltas, logits = self.forward(batch)
        threshold = self.config.score_threshold
        boxes, scores = self._boxes(deltas[0], logits[0], min(low_threshold, threshold), lb)
        low = scores >= low_threshold
        scored = np.concatenate([lb.boxes_to_source(boxes[low]), scores[low, None]], 1)
        keep = scores >= threshold
        boxes, scores = lb.boxes_to_source(boxes[keep]), scores[keep]
        # Logits and offsets are resampled to the source image and assembled there.
        maps = lb.maps_to_source(np.concatenate([semantic[0], offsets[0]], 0))
        foreground = maps[1] > maps[0]
        offsets_src = maps[2:] * (self.offset_scale / lb.scale)
        labels = assembly.assign_pixels(foreground, offsets_src, boxes)
        labels, kept = assembly.drop_small(labels, self.config.min_mask_pixels, len(boxes))
        boxes_src = boxes[kept]
        labels_src = labels.astype(np.uint16)
        amodal = assembly.amodal_masks(boxes_src, self.template, labels_src, self.aspect)
        detections = assembly.make_detections(boxes_src, scores[kept], labels_src, amodal)
        return SegmentationResult(detections, labels_src, amodal), scored.astype(np.float32)

    def camera_frame(self, frame) -> tuple[SegmentationResult, np.ndarray]:
        """Segment a ``sim_bridge.camera.CameraFrame`` and match the result to its ground truth.

        Returns:
            the result and one ``PERSON_MATCH_DTYPE`` row per person with pixels in the image
            (see :func:`seeknet_core.perception.evaluate.match_people`): visible fraction,
            distance, bearing, whether detected, confidence, mask IoUs.
        """
        from seeknet_core.perception.datasets.synthetic import sample_from_camera_frame
        from seeknet_core.perception.evaluate import match_people

        sample, rows = sample_from_camera_frame(frame)
        result = self(frame.rgb)
        return result, match_people(result, sample, rows)
