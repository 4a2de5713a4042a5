"""``seeknet train-perception``: train the Box2Pix-style segmenter on CPU, resumable.

Data: a synthetic dataset folder (``seeknet make-perception-data``) and optionally COCO/OCHuman
and JTA files in their native formats (JTA has no masks; its semantic and offset losses are
masked out). Every image is letterboxed once to the network input and kept in memory.

Each step draws a batch with the seeded generator, mirrors images at random and jitters their
brightness, matches priors to the amodal boxes by d_change, and minimises the paper's hybrid
loss (cross-entropy, offset L2, corner L2, focal loss) weighted by learned task uncertainties
with Adam. Progress shows in tqdm and a JSON-lines log; every ``checkpoint_every_s`` seconds the
full training state (network, uncertainties, optimiser, step, generator) goes to
``<out>.train.pt`` and the inference checkpoint ``<out>`` + card is refreshed, so an
interrupted run resumes with ``--resume`` and a usable model always exists. SIGINT or SIGTERM
stops the run after the current step with a final checkpoint. ``--init`` fine-tunes an
existing checkpoint (its weights, priors and task uncertainties; a fresh optimiser).
"""

from __future__ import annotations

import argparse
import json
import shlex
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from seeknet_core.config import (
    errors_naming,
    from_dict,
    help_field,
    load_yaml,
    non_negative_int,
    positive_float,
    to_dict,
)
from seeknet_core.errors import UserError, check_output_file
from seeknet_core.perception.datasets.common import Sample, build_targets
from seeknet_core.perception.datasets.synthetic import SyntheticDataset
from seeknet_core.perception.inference import git_revision, load_network, save_checkpoint
from seeknet_core.perception.losses import (
    UncertaintyWeighting,
    box_loss,
    focal_loss,
    offset_loss,
    semantic_loss,
)
from seeknet_core.perception.model import (
    INPUT_MULTIPLE,
    TEMPLATE_SIZE,
    Box2PixNet,
    NetworkConfig,
    anchor_boxes,
    encode_boxes,
)
from seeknet_core.perception.preprocess import Letterbox
from seeknet_core.perception.priors import (
    kmeans_priors,
    load_priors,
    match_priors,
    save_priors,
)


@dataclass(frozen=True)
class TrainConfig:
    """Training settings (YAML via ``--config``; flags override)."""

    network: NetworkConfig = help_field(NetworkConfig(), "architecture")
    input_width: int = help_field(192, "network input width, pixels (multiple of 32)")
    input_height: int = help_field(160, "network input height, pixels (multiple of 32)")
    data: str = help_field("", "synthetic dataset folder (seeknet make-perception-data)")
    families: tuple[int, ...] = help_field((1, 2, 3, 4), "scenario families used for training")
    coco_annotations: str = help_field("", "optional COCO/OCHuman JSON file to mix in")
    coco_images: str = help_field("", "image folder of coco_annotations")
    jta_annotations: str = help_field("", "optional JTA seq_<n>.json to mix in (boxes only)")
    jta_frames: str = help_field("", "frame folder (<frame>.jpg) of jta_annotations")
    priors: str = help_field("", "priors JSON (seeknet compute-priors); empty = compute here")
    init: str = help_field(
        "",
        "fine-tune: start from this segmenter checkpoint's weights, priors and task"
        " uncertainties (its network and input size must be this config's); the optimiser and"
        " the learning-rate schedule start afresh at step 0",
    )
    batch_size: int = help_field(16, "images per step")
    learning_rate: float = help_field(0.003, "Adam initial learning rate")
    lr_decay: float = help_field(
        0.9, "learning rate factor every lr_decay_steps (paper: 10 % decay per period)"
    )
    lr_decay_steps: int = help_field(500, "steps between learning-rate decays")
    max_steps: int = help_field(20000, "stop after this many steps")
    time_budget_s: float = help_field(0.0, "stop after this many seconds of training (0 = none)")
    checkpoint_every_s: float = help_field(180.0, "seconds between checkpoints")
    log_every: int = help_field(25, "steps between log lines")
    min_visible_pixels: int = help_field(
        6, "people with fewer visible pixels at the input resolution are ignored"
    )
    positive_d_change: float = help_field(
        2.0, "priors closer than this d_change (sqrt pixels) to a box are positive"
    )
    ignore_d_change: float = help_field(
        3.0, "non-positive priors closer than this d_change are ignored by the focal loss"
    )
    min_positives: int = help_field(2, "closest priors forced positive per box")
    flip: bool = help_field(True, "random horizontal mirroring")
    brightness_jitter: float = help_field(0.2, "images scaled by 1 +- this (uniform)")
    threads: int = help_field(1, "torch CPU threads")
    seed: int = help_field(0, "seed of initialisation, batches and augmentation")

    def __post_init__(self) -> None:
        if (self.input_width % INPUT_MULTIPLE or self.input_height % INPUT_MULTIPLE
                or min(self.input_width, self.input_height) < INPUT_MULTIPLE):  # fmt: skip
            raise ValueError(f"input size must be positive multiples of {INPUT_MULTIPLE}")
        counts = ("batch_size", "max_steps", "threads", "lr_decay_steps", "log_every")
        if any(getattr(self, name) < 1 for name in counts):
            raise ValueError(f"{', '.join(counts)} must be >= 1")
        if self.time_budget_s < 0.0:
            raise ValueError(f"time_budget_s must be >= 0 (0 = none), got {self.time_budget_s}")
        if self.learning_rate <= 0:
            raise ValueError(f"learning_rate must be > 0, got {self.learning_rate}")


def letterbox_sample(sample: Sample, lb: Letterbox) -> Sample:
    """The sample at the network input resolution (image, labels, boxes; no amodal masks)."""
    labels = lb.labels(sample.instance_labels) if sample.instance_labels is not None else None
    return Sample(
        image=lb.image(sample.image),
        boxes=lb.boxes_to_input(sample.boxes),
        instance_labels=labels,
        amodal_masks=None,
        visible_fraction=sample.visible_fraction,
        ignore=sample.ignore,
        source=sample.source,
    )


def accumulate_template(sum_: np.ndarray, aspects: list[float], sample: Sample) -> None:
    """Add the box-normalised amodal masks of a sample's whole figures to a running sum.

    Only people whose amodal box does not touch the image border (seen whole, though maybe
    occluded) count; their box width / height goes to ``aspects``.
    """
    if sample.amodal_masks is None:
        return
    th, tw = TEMPLATE_SIZE
    h, w = sample.image.shape[:2]
    for k, box in enumerate(sample.boxes):
        if sample.ignore[k]:
            continue
        x0, y0 = int(np.floor(box[0])), int(np.floor(box[1]))
        x1, y1 = int(np.ceil(box[2])), int(np.ceil(box[3]))
        if y1 - y0 < 12 or x1 - x0 < 3 or x0 <= 0 or y0 <= 0 or x1 >= w or y1 >= h:
            continue
        crop = sample.amodal_masks[k, y0:y1, x0:x1].astype(np.float32)
        sum_ += cv2.resize(crop, (tw, th), interpolation=cv2.INTER_AREA)
        aspects.append((box[2] - box[0]) / (box[3] - box[1]))


def load_training_samples(config: TrainConfig) -> tuple[list[Sample], np.ndarray, float]:
    """All training samples at the input resolution, the amodal shape prior ``(48, 24)`` and
    the median width / height of whole figures (0 without amodal masks)."""
    from seeknet_core.perception.datasets.coco import CocoPersons
    from seeknet_core.perception.datasets.jta import JtaSequence

    samples: list[Sample] = []
    template_sum = np.zeros(TEMPLATE_SIZE, np.float64)
    aspects: list[float] = []
    cache: dict[tuple[int, int], Letterbox] = {}

    def add(sample: Sample) -> None:
        h, w = sample.image.shape[:2]
        if (w, h) not in cache:
            cache[(w, h)] = Letterbox.fit(w, h, config.input_width, config.input_height)
        accumulate_template(template_sum, aspects, sample)
        samples.append(letterbox_sample(sample, cache[(w, h)]))

    if config.data:
        for frame in SyntheticDataset(config.data, tuple(config.families)):
            add(frame.sample)
    if config.coco_annotations:
        coco = CocoPersons(config.coco_annotations, config.coco_images)
        for i in range(len(coco)):
            add(coco[i])
    if config.jta_annotations:
        jta = JtaSequence(config.jta_annotations, config.jta_frames)
        for i in range(len(jta)):
            add(jta[i])
    if not samples:
        raise UserError("no training data: give --data (and/or coco_/jta_ files in the config)")
    template = template_sum / max(len(aspects), 1)
    template = 0.5 * (template + template[:, ::-1])  # mirroring is an augmentation
    aspect = float(np.median(aspects)) if aspects else 0.0
    return samples, template.astype(np.float32), aspect


def make_batch(
    samples: list[Sample],
    indices: np.ndarray,
    anchors: np.ndarray,
    config: TrainConfig,
    rng: np.random.Generator,
) -> dict[str, torch.Tensor]:
    """Targets of a batch: images, semantic, offsets, prior classes and corner deltas."""
    w, h = config.input_width, config.input_height
    off = config.network.offset_scale
    keys = ("image", "semantic", "offsets", "offset_valid", "cls", "cls_valid", "box", "positive")
    out: dict[str, list] = {k: [] for k in keys}
    for i in indices:
        flip = bool(config.flip and rng.random() < 0.5)
        t = build_targets(samples[i], w, h, off, config.min_visible_pixels, flip)
        image = t.image
        if config.brightness_jitter > 0:
            gain = 1.0 + rng.uniform(-config.brightness_jitter, config.brightness_jitter)
            image = np.clip(image * gain, 0.0, 1.0)
        matched, _ = match_priors(
            anchors, t.boxes, t.ignore, config.positive_d_change, config.ignore_d_change,
            config.min_positives,
        )  # fmt: skip
        positive = matched >= 0
        box_target = np.zeros((len(anchors), 4), np.float32)
        if positive.any():
            box_target[positive] = encode_boxes(t.boxes[matched[positive]], anchors[positive])
        out["image"].append(image)
        out["semantic"].append(t.semantic)
        out["offsets"].append(t.offsets)
        out["offset_valid"].append(t.offset_valid)
        out["cls"].append(positive.astype(np.float32))
        out["cls_valid"].append(matched != -2)
        out["box"].append(box_target)
        out["positive"].append(positive)
    return {k: torch.from_numpy(np.stack(v)) for k, v in out.items()}


def compute_losses(net: Box2PixNet, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The four task losses of a batch (see ``losses.py``)."""
    semantic, offsets, deltas, logits = net(batch["image"])
    return {
        "sem": semantic_loss(semantic, batch["semantic"]),
        "off": offset_loss(offsets, batch["offsets"], batch["offset_valid"]),
        "bbox": box_loss(deltas, batch["box"], batch["positive"]),
        "cls": focal_loss(logits, batch["cls"], batch["cls_valid"]),
    }


class Trainer:
    """Holds the network, the uncertainty weights, the optimiser and the data of one run."""

    def __init__(self, config: TrainConfig, out: Path, command: str, resume: bool = False) -> None:
        self.config = config
        self.out = out
        self.out.parent.mkdir(parents=True, exist_ok=True)
        self.command = command
        self.resuming = resume
        torch.set_num_threads(config.threads)
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng(config.seed)
        self.samples, self.template, self.aspect = load_training_samples(config)
        self.data_meta = SyntheticDataset(config.data).describe() if config.data else {}
        initial, self.initial_card = self._check_init() if config.init else (None, None)
        self.priors = self._priors()
        self.net = Box2PixNet(config.network, self.priors)
        self.weighting = UncertaintyWeighting()
        if initial is not None:
            self._load_init(initial)
        self._set_data_statistics()
        params = list(self.net.parameters()) + list(self.weighting.parameters())
        self.optimizer = torch.optim.Adam(params, lr=config.learning_rate, betas=(0.9, 0.999))
        self.anchors = anchor_boxes(
            self.priors, self.net.prior_level.numpy(), config.input_width, config.input_height
        )
        self.step = 0
        self.train_seconds = 0.0
        self.stop_requested = False  # set by a signal handler: stop after this step, save

    def _set_data_statistics(self) -> None:
        with torch.no_grad():
            self.net.amodal_template.copy_(torch.from_numpy(self.template))
            self.net.amodal_aspect.fill_(self.aspect)

    def _check_init(self) -> tuple[Box2PixNet, dict]:
        """The network and card of the ``init`` checkpoint, checked against this run's
        settings."""
        c = self.config
        if c.priors:
            raise UserError("give --init or --priors, not both: a fine-tune keeps its priors")
        net, card = load_network(c.init)
        if card["network"] != to_dict(c.network):
            raise UserError(
                f"{c.init}: network {card['network']} differs from the config's "
                f"{to_dict(c.network)}"
            )
        if list(card.get("input_size", [])) != [c.input_width, c.input_height]:
            raise UserError(
                f"{c.init}: trained at input {card.get('input_size')}, the config says "
                f"{[c.input_width, c.input_height]}"
            )
        return net, card

    def _load_init(self, net: Box2PixNet) -> None:
        """Weights and task uncertainties of the ``init`` checkpoint (the data statistics, the
        amodal shape prior and aspect, are recomputed from this run's data afterwards)."""
        self.net.load_state_dict(net.state_dict())
        sigma = self.initial_card.get("training", {}).get("task_log_sigma", {})
        with torch.no_grad():
            for i, task in enumerate(self.weighting.tasks):
                if task in sigma:
                    self.weighting.log_sigma[i] = float(sigma[task])

    def _priors(self) -> np.ndarray:
        k = self.config.network.num_priors
        computed = self.out.with_suffix(".priors.json")
        if self.initial_card is not None:
            priors = np.asarray(self.initial_card["priors"], np.float32)
            # Kept beside the run as well, so that a --resume without --init finds them.
            save_priors(computed, priors, {"init": self.config.init})
            return priors
        if self.config.priors:
            priors = load_priors(self.config.priors)
            if len(priors) != k:
                raise UserError(f"{self.config.priors}: {len(priors)} priors, config wants {k}")
            return priors
        if self.resuming and computed.is_file():
            return load_priors(computed)
        sizes = []
        for s in self.samples:
            b = s.boxes[~s.ignore]
            sizes.append(np.stack([b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]], 1))
        sizes = np.concatenate(sizes)
        sizes = sizes[(sizes[:, 0] >= 1) & (sizes[:, 1] >= 1)]
        priors = kmeans_priors(sizes, k, np.random.default_rng(self.config.seed))
        save_priors(
            computed, priors,
            {"data": self.config.data, "boxes": len(sizes), "seed": self.config.seed},
        )  # fmt: skip
        return priors

    @property
    def state_path(self) -> Path:
        return self.out.with_suffix(".train.pt")

    def save(self) -> None:
        state = {
            "net": self.net.state_dict(),
            "weighting": self.weighting.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "step": self.step,
            "train_seconds": self.train_seconds,
            "rng": json.dumps(self.rng.bit_generator.state),
            "torch_rng": torch.get_rng_state(),
        }
        tmp = self.state_path.with_suffix(".tmp")
        torch.save(state, tmp)
        tmp.replace(self.state_path)
        save_checkpoint(self.out, self.net, self.card())

    def resume(self) -> None:
        if not self.state_path.is_file():
            raise UserError(f"{self.state_path}: no training state to resume from")
        state = torch.load(self.state_path, map_location="cpu", weights_only=True)
        # The shape prior and aspect are statistics of the data, recomputed from it at start-up
        # (so a state saved before they existed still resumes); everything else must match.
        statistics = {"amodal_template", "amodal_aspect"}
        weights = {k: v for k, v in state["net"].items() if k not in statistics}
        missing, unexpected = self.net.load_state_dict(weights, strict=False)
        if set(missing) - statistics or unexpected:
            raise UserError(
                f"{self.state_path}: does not match the network (missing {missing}, "
                f"unexpected {unexpected})"
            )
        self._set_data_statistics()
        self.weighting.load_state_dict(state["weighting"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.step = int(state["step"])
        self.train_seconds = float(state["train_seconds"])
        self.rng.bit_generator.state = json.loads(state["rng"])
        torch.set_rng_state(state["torch_rng"])

    def card(self) -> dict:
        c = self.config
        return {
            "network": to_dict(c.network),
            "input_size": [c.input_width, c.input_height],
            "priors": np.asarray(self.priors, np.float64).round(2).tolist(),
            "amodal_aspect": round(self.aspect, 4),
            "prior_level_rf": {str(k): v for k, v in self.net.level_rf.items()},
            "training": {
                "data": c.data,
                "data_meta": self.data_meta,
                "families": list(c.families),
                "frames": len(self.samples),
                "command": self.command,
                "config": to_dict(c),
                "seed": c.seed,
                "steps": self.step,
                "wall_time_s": round(self.train_seconds, 1),
                "threads": c.threads,
                "device": "cpu",
                "git_revision": git_revision(),
                "task_log_sigma": dict(
                    zip(
                        self.weighting.tasks,
                        self.weighting.log_sigma.detach().tolist(),
                        strict=True,
                    )
                ),
                **({"init": self._init_record()} if self.initial_card is not None else {}),
            },
            "metrics": {},
        }

    def _init_record(self) -> dict:
        """Where a fine-tune started: the checkpoint and how it was trained (``steps`` of
        this card count this run only)."""
        earlier = self.initial_card.get("training", {})
        return {
            "checkpoint": self.config.init,
            "steps": earlier.get("steps"),
            "wall_time_s": earlier.get("wall_time_s"),
            "command": earlier.get("command"),
            "git_revision": earlier.get("git_revision"),
        }

    def learning_rate(self) -> float:
        c = self.config
        return c.learning_rate * c.lr_decay ** (self.step // c.lr_decay_steps)

    def train_step(self) -> dict[str, float]:
        """One optimisation step; returns the task losses and the total."""
        self.net.train()
        idx = self.rng.integers(len(self.samples), size=self.config.batch_size)
        batch = make_batch(self.samples, idx, self.anchors, self.config, self.rng)
        losses = compute_losses(self.net, batch)
        total = self.weighting(losses)
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate()
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.optimizer.step()
        self.step += 1
        return {**{k: v.item() for k, v in losses.items()}, "total": total.item()}

    def fit(self, log_file: Path | None = None, progress: bool = True) -> list[dict]:
        """Train until ``max_steps`` or the time budget; returns the logged rows."""
        from tqdm import tqdm

        c = self.config
        rows: list[dict] = []
        last_save = time.monotonic()
        bar = tqdm(total=c.max_steps, initial=self.step, unit="step", disable=not progress)
        log = log_file.open("a") if log_file else None
        try:
            while self.step < c.max_steps and not self.stop_requested:
                if c.time_budget_s and self.train_seconds >= c.time_budget_s:
                    break
                start = time.monotonic()
                row = self.train_step()
                self.train_seconds += time.monotonic() - start
                bar.update(1)
                if self.step % c.log_every == 0 or self.step == 1:
                    losses = {k: round(v, 5) for k, v in row.items()}
                    row = {"step": self.step, "seconds": round(self.train_seconds, 1),
                           "lr": self.learning_rate(), **losses}  # fmt: skip
                    rows.append(row)
                    bar.set_postfix(loss=f"{row['total']:.3f}", cls=f"{row['cls']:.3f}")
                    if log:
                        log.write(json.dumps(row) + "\n")
                        log.flush()
                if time.monotonic() - last_save >= c.checkpoint_every_s:
                    self.save()
                    last_save = time.monotonic()
        finally:
            bar.close()
            if log:
                log.close()
        self.save()
        return rows


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default="", help="YAML file of TrainConfig fields")
    parser.add_argument("--data", default=None, help="synthetic dataset folder")
    parser.add_argument("--out", required=True, help="checkpoint .pt to write (card beside it)")
    parser.add_argument("--priors", default=None, help="priors JSON from seeknet compute-priors")
    parser.add_argument(
        "--init", default=None, help="fine-tune from this segmenter checkpoint (.pt + card)"
    )
    parser.add_argument(
        "--max-steps", type=int, default=None, help="optimiser steps (default: config)"
    )
    parser.add_argument(
        "--time-budget", type=positive_float, default=None, help="seconds of training"
    )
    parser.add_argument(
        "--seed", type=non_negative_int, default=None, help="training seed (default: config)"
    )
    parser.add_argument(
        "--threads", type=int, default=None, help="torch threads (default: config)"
    )
    parser.add_argument("--resume", action="store_true", help="continue from <out>.train.pt")
    parser.add_argument("--log", default="", help="JSON-lines loss log (default <out>.log.jsonl)")


def run(args: argparse.Namespace) -> int:
    data = load_yaml(args.config) if args.config else {}
    overrides = {
        "data": args.data, "priors": args.priors, "init": args.init, "max_steps": args.max_steps,
        "time_budget_s": args.time_budget, "seed": args.seed, "threads": args.threads,
    }  # fmt: skip
    data.update({k: v for k, v in overrides.items() if v is not None})
    with errors_naming(args.config):
        config = from_dict(TrainConfig, data)
    out = Path(args.out)
    if out.suffix != ".pt":
        raise UserError(f"--out must end in .pt, got {out}")
    check_output_file(out)  # before training, not after it
    log = Path(args.log) if args.log else out.with_suffix(".log.jsonl")
    check_output_file(log)
    command = "seeknet train-perception " + shlex.join(sys.argv[2:])
    trainer = Trainer(config, out, command, resume=args.resume)
    if args.resume:
        trainer.resume()

    def stop(signum, frame) -> None:
        trainer.stop_requested = True

    # Ctrl-C or `kill` ends the run after the current step, with a final checkpoint (also for
    # background jobs, which start with SIGINT ignored).
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    rows = trainer.fit(log)
    print(json.dumps({"out": str(out), "steps": trainer.step,
                      "wall_time_s": round(trainer.train_seconds, 1),
                      "last": rows[-1] if rows else None}))  # fmt: skip
    return 0
