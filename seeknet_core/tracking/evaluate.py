"""``seeknet eval-tracking``: tracking accuracy on simulator sequences or MOTChallenge files.

Simulator mode drives one robot through scenario families (held-out 5 and 6 by default) with a
goal-seeking, obstacle-avoiding controller, renders every camera frame with its ground truth,
and feeds each tracker variant the same detections from one or more detectors:

- ``gt``: every person with a visible pixel, the true amodal box, mask and label (the tracker
  alone is measured);
- ``noisy``: the ground truth degraded the way a detector fails (misses that grow with
  occlusion, box jitter, confidence that falls with the visible fraction, false positives);
- ``segmenter``: the perception network (``seeknet_core.perception.inference.Segmenter``).

Ground truth per frame: the people whose visible fraction is at least ``--min-visible`` (amodal
boxes); people with a few visible pixels below that are "ignore" regions (a tracker box on them
is neither a hit nor a false positive). Reported tracks: confirmed tracks matched this frame.

MOT mode reads MOTChallenge ``gt.txt`` (``frame,id,x,y,w,h,conf,class,visibility``) and either
runs the trackers on a ``det.txt`` (``frame,-1,x,y,w,h,score,...``; boxes only) or scores an
existing results file in the same format. The trackers need the image size (boxes at its
border are censored, see ``censor_at_border``): ``--image-size``, else the sequence's
``seqinfo.ini``, else the extent of the ground-truth and detection boxes (``mot_image_size``).
"""

from __future__ import annotations

import argparse
import configparser
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from seeknet_core.config import (
    errors_naming,
    from_dict,
    help_field,
    load_yaml,
    non_negative_int,
    positive_int,
    to_dict,
    unit_interval,
)
from seeknet_core.errors import UserError, check_output_file
from seeknet_core.policy.safety import SafetyConfig, obstacle_ahead
from seeknet_core.records import DETECTION_DTYPE, TRACK_CONFIRMED
from seeknet_core.tracking.metrics import FrameTruth, tracking_metrics
from seeknet_core.tracking.tracker import SortConfig, SortTracker, Tracker, TrackerConfig

DETECTORS = ("gt", "noisy", "segmenter")
# MOTChallenge 17 classes that are people but must not count (person on vehicle, static
# person, distractor, reflection): tracker boxes on them are ignored, as in the benchmark.
MOT_IGNORE_CLASSES = (2, 7, 8, 12)


@dataclass(frozen=True)
class DetectionNoiseConfig:
    """How the ``noisy`` detector degrades ground truth."""

    miss_rate: float = help_field(0.05, "probability of missing a fully visible person")
    occlusion_miss: float = help_field(
        0.5, "extra miss probability at zero visibility, falling linearly to 0 when fully seen"
    )
    box_noise: float = help_field(0.04, "standard deviation of each box edge, fraction of size")
    score_noise: float = help_field(0.1, "standard deviation of the confidence noise")
    false_positives: float = help_field(0.1, "mean number of false detections per frame")

    def __post_init__(self) -> None:
        for name in ("miss_rate", "occlusion_miss"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1]")
        if min(self.box_noise, self.score_noise, self.false_positives) < 0.0:
            raise ValueError("box_noise, score_noise and false_positives must be >= 0")


@dataclass
class FrameInputs:
    """One frame as the trackers see it (see ``Tracker.update``)."""

    detections: np.ndarray
    labels: np.ndarray | None = None
    amodal_masks: np.ndarray | None = None
    image: np.ndarray | None = None
    odometry: tuple[float, float, float] | None = None


# -- detectors on simulator frames ---------------------------------------------------------


def ground_truth_detections(frame: Any) -> FrameInputs:
    """Every person with a visible pixel, with the true amodal box, mask and label.

    Args:
        frame: a ``sim_bridge.camera.CameraFrame``.
    """
    people = frame.people[frame.people["visible_fraction"] > 0.0]
    detections = np.zeros(len(people), dtype=DETECTION_DTYPE)
    for name in ("x_min", "y_min", "x_max", "y_max", "visible_fraction"):
        detections[name] = people[name]
    detections["score"] = 1.0
    detections["index"] = np.arange(len(people))
    return FrameInputs(
        detections,
        _relabel_people(frame.instance_labels, people["person_id"]),
        _mask_stack(frame, people["person_id"]),
        frame.rgb,
    )


def noisy_detections(
    frame: Any, noise: DetectionNoiseConfig, rng: np.random.Generator
) -> FrameInputs:
    """Ground truth degraded like a detector: misses, jitter, weak scores, false positives.

    A person is missed with probability ``miss_rate + occlusion_miss * (1 - visible)``; the
    confidence is ``0.3 + 0.65 * visible`` plus noise, so occluded people fall into ByteTrack's
    low-confidence stage. A false positive is a box of background pixels with confidence in
    ``[0.3, 0.75]``.
    """
    height, width = frame.instance_labels.shape
    people = frame.people[frame.people["visible_fraction"] > 0.0]
    visible = people["visible_fraction"].astype(np.float64)
    missed = rng.random(len(people)) < noise.miss_rate + noise.occlusion_miss * (1.0 - visible)
    people, visible = people[~missed], visible[~missed]
    boxes = np.stack([people[k] for k in ("x_min", "y_min", "x_max", "y_max")], 1).astype(float)
    wh = boxes[:, 2:] - boxes[:, :2]
    size = np.concatenate([wh, wh], axis=1)  # (w, h, w, h)
    boxes += rng.normal(0.0, noise.box_noise, boxes.shape) * size
    scores = np.clip(
        0.3 + 0.65 * visible + rng.normal(0.0, noise.score_noise, len(people)), 0.05, 1.0
    )
    labels = _relabel_people(frame.instance_labels, people["person_id"])
    masks = _mask_stack(frame, people["person_id"])
    extra_boxes, extra_scores = [], []
    for _ in range(rng.poisson(noise.false_positives)):
        box_h = rng.uniform(30.0, 0.6 * height)
        box_w = box_h * rng.uniform(0.25, 0.45)
        x0, y0 = rng.uniform(0, width - box_w), rng.uniform(0, height - box_h)
        extra_boxes.append([x0, y0, x0 + box_w, y0 + box_h])
        extra_scores.append(rng.uniform(0.3, 0.75))
    if extra_boxes:
        fp_masks = np.zeros((len(extra_boxes), height, width), dtype=bool)
        for k, (x0, y0, x1, y1) in enumerate(np.round(extra_boxes).astype(int)):
            fp_masks[k, y0:y1, x0:x1] = True
            region = fp_masks[k] & (labels == 0) & (frame.instance_labels == 0)
            labels[region] = len(people) + k + 1
        masks = np.concatenate([masks, fp_masks])
        boxes = np.concatenate([boxes, np.array(extra_boxes)])
        scores = np.concatenate([scores, extra_scores])
        visible = np.concatenate([visible, np.ones(len(extra_boxes))])
    detections = np.zeros(len(boxes), dtype=DETECTION_DTYPE)
    for k, name in enumerate(("x_min", "y_min", "x_max", "y_max")):
        detections[name] = boxes[:, k]
    detections["score"] = scores
    detections["visible_fraction"] = visible
    detections["index"] = np.arange(len(boxes))
    return FrameInputs(detections, labels, masks, frame.rgb)


def _relabel_people(instance_labels: np.ndarray, person_ids: np.ndarray) -> np.ndarray:
    """Instance labels (person id + 1) -> detection labels (row + 1) for the listed people."""
    lookup = np.zeros(int(instance_labels.max(initial=0)) + 2, dtype=np.uint16)
    for row, person in enumerate(person_ids):
        if person + 1 < len(lookup):
            lookup[person + 1] = row + 1
    return lookup[instance_labels]


def _mask_stack(frame: Any, person_ids: np.ndarray) -> np.ndarray:
    height, width = frame.instance_labels.shape
    if not len(person_ids):
        return np.zeros((0, height, width), dtype=bool)
    return np.stack([frame.amodal_masks[int(p)] for p in person_ids])


def frame_truth(frame: Any, min_visible: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(ids, amodal boxes, ignore boxes)`` of a simulator frame's ground truth."""
    people = frame.people
    boxes = np.stack([people[k] for k in ("x_min", "y_min", "x_max", "y_max")], 1).astype(float)
    counted = people["visible_fraction"] >= min_visible
    ignored = (people["visible_fraction"] > 0.0) & ~counted
    return people["person_id"][counted].astype(int), boxes[counted], boxes[ignored]


# -- the robot's motion in simulator sequences ---------------------------------------------


class GoalDriver:
    """Robot 0 shuttles between its start and its goal, avoiding obstacles with its LiDAR.

    Proportional steering toward the current target. When something is within ``near`` (0.8 m)
    in the front 40 degrees it slows down and turns toward the freer side, and keeps turning
    that way until that cone is clear to ``release`` (1.5 m); it then drives straight on for
    ``commit_steps`` (1.5 s) before it steers toward the target again. A return in the policy
    node's safety corridor (``obstacle_ahead``, default ``SafetyConfig``: robot-wide, 0.35 m
    ahead) also starts that turn, in place. Without the corridor test the driver pushed into
    obstacles beside its front cone, where the simulator refuses a move that deepens a
    contact, and the camera froze for the rest of the sequence. Without the release distance
    and the straight run, one step of turning cleared the cone and the next steered back into
    it: the camera reversed its turn in 40 % of the frames (docs/tracking.md).
    """

    near = 0.8
    release = 1.5
    commit_steps = 15

    def __init__(self, world: Any) -> None:
        from sim_bridge.lidar import scan_angles

        robot = world.robots[0]
        self.targets = [np.asarray(robot.goal, dtype=float), np.asarray(robot.start, dtype=float)]
        self.turn = 0.0  # rad/s of the avoidance turn in progress, 0 when none
        self.straight = 0  # steps left of the straight run after a turn
        self.safety = SafetyConfig()
        self.angle_min, _, self.increment = scan_angles(world.config.lidar)

    def __call__(self, world: Any) -> np.ndarray:
        """The ``(1, 2)`` action ``[v, w]`` for the world's current state."""
        x, y, theta = world.robots[0].pose
        if math.hypot(self.targets[0][0] - x, self.targets[0][1] - y) < 0.5:
            self.targets.reverse()
        goal = self.targets[0]
        error = math.remainder(math.atan2(goal[1] - y, goal[0] - x) - theta, 2.0 * math.pi)
        ranges = world.scan(0)
        angles = self.angle_min + self.increment * np.arange(len(ranges))
        # With the default lookahead_time 0 the corridor's length does not depend on |v|.
        corridor = obstacle_ahead(ranges, self.angle_min, self.increment, 1.0, self.safety)
        front = np.min(ranges[np.abs(angles) < math.radians(20.0)])
        if corridor or front < self.near or (self.turn != 0.0 and front < self.release):
            if self.turn == 0.0:
                left = np.mean(np.minimum(ranges[angles > 0], 3.0))
                right = np.mean(np.minimum(ranges[angles < 0], 3.0))
                self.turn = 0.8 if left > right else -0.8
            self.straight = self.commit_steps
            return np.array([[0.0 if corridor else 0.05, self.turn]])
        self.turn = 0.0
        if self.straight:
            self.straight -= 1
            return np.array([[0.6, 0.0]])
        speed = 0.6 if abs(error) < 0.6 else 0.2
        return np.array([[speed, float(np.clip(1.5 * error, -1.0, 1.0))]])


def simulate(
    family: int, seed: int, frames: int
) -> Iterator[tuple[Any, tuple[float, float, float]]]:
    """Camera frames of robot 0 and its odometry ``(x, y, yaw)`` over a moving-robot episode.

    The robot is driven by ``GoalDriver``; the world's people walk or stand as the scenario
    says.
    """
    from sim_bridge.world import World

    world = World.from_scenario(family, seed=seed)
    driver = GoalDriver(world)
    for _ in range(frames):
        x, y, yaw = (float(v) for v in world.robots[0].pose)
        yield world.camera(0), (x, y, yaw)
        world.step(driver(world))


# -- running trackers -----------------------------------------------------------------------


def tracker_variants(base: TrackerConfig) -> dict[str, Callable[[], Any]]:
    """Named tracker factories: the full tracker, cue ablations and the SORT baseline."""
    return {
        "seeknet": lambda: Tracker(base),
        "seeknet_boxes_only": lambda: Tracker(
            dataclasses.replace(base, mask_weight=0.0, appearance_weight=0.0)
        ),
        "seeknet_with_masks": lambda: Tracker(dataclasses.replace(base, mask_weight=1.0)),
        "seeknet_no_ego_motion": lambda: Tracker(dataclasses.replace(base, ego_motion=False)),
        "seeknet_d_change": lambda: Tracker(dataclasses.replace(base, motion_cost="d_change")),
        "seeknet_amodal_masks": lambda: Tracker(
            dataclasses.replace(base, mask_weight=max(base.mask_weight, 1.0), mask_source="amodal")
        ),
        "sort": lambda: SortTracker(SortConfig()),
    }


def reported(
    tracks: np.ndarray, shape: tuple[int, int] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``(ids, boxes)`` of the confirmed tracks matched in this frame.

    With ``shape = (H, W)`` the boxes are clipped to the image, as the simulator's amodal
    ground truth is.
    """
    keep = (tracks["state"] == TRACK_CONFIRMED) & (tracks["frames_since_seen"] == 0)
    rows = tracks[keep]
    boxes = np.stack([rows[k] for k in ("x_min", "y_min", "x_max", "y_max")], 1).astype(float)
    if shape is not None:
        boxes = np.clip(boxes, 0.0, [shape[1], shape[0], shape[1], shape[0]])
    return rows["track_id"].astype(int), boxes


def evaluate_simulator(
    families: list[int],
    seeds: list[int],
    frames: int,
    detectors: list[str],
    variants: list[str],
    config: TrackerConfig,
    noise: DetectionNoiseConfig,
    min_visible: float,
    checkpoint: str = "",
    progress: Callable[[str], None] | None = None,
) -> dict[str, dict[str, dict[str, dict[str, float]]]]:
    """Metrics per detector, per tracker variant, per sequence (and ``overall``).

    Every (detector, variant) pair sees the same frames; the noisy detector draws from a
    generator seeded by the sequence's seed, so runs are repeatable.
    """
    segmenter = None
    if "segmenter" in detectors:
        from seeknet_core.perception.inference import Segmenter
        from seeknet_core.perception.model import SegmenterConfig

        segmenter = Segmenter(SegmenterConfig(checkpoint=checkpoint))
    sequences: dict[tuple[str, str], dict[str, list[FrameTruth]]] = {}
    for family in families:
        for seed in seeds:
            name = f"family{family}_seed{seed}"
            rng = np.random.default_rng([family, seed])
            trackers: dict[tuple[str, str], Any] = {}
            outputs: dict[tuple[str, str], list[FrameTruth]] = {}
            started = time.perf_counter()
            for frame, odometry in simulate(family, seed, frames):
                ids, boxes, ignore = frame_truth(frame, min_visible)
                K = frame.K
                camera = dataclasses.replace(
                    config,
                    focal_px=float(K[0, 0]),
                    principal_x=float(K[0, 2]),
                    principal_y=float(K[1, 2]),
                    image_width=frame.rgb.shape[1],
                    image_height=frame.rgb.shape[0],
                )
                factories = tracker_variants(camera)
                for detector in detectors:
                    if detector == "gt":
                        inputs = ground_truth_detections(frame)
                    elif detector == "noisy":
                        inputs = noisy_detections(frame, noise, rng)
                    else:
                        result = segmenter(frame.rgb)
                        inputs = FrameInputs(
                            result.detections,
                            result.instance_labels,
                            result.amodal_masks,
                            frame.rgb,
                        )
                    inputs.odometry = odometry
                    for variant in variants:
                        key = (detector, variant)
                        if key not in trackers:
                            trackers[key] = factories[variant]()
                        out = trackers[key].update(
                            inputs.detections,
                            inputs.labels,
                            inputs.amodal_masks,
                            inputs.image,
                            inputs.odometry,
                        )
                        track_ids, track_boxes = reported(out.tracks, frame.rgb.shape[:2])
                        outputs.setdefault(key, []).append(
                            FrameTruth(ids, boxes, track_ids, track_boxes, ignore)
                        )
            for key, frames_out in outputs.items():
                sequences.setdefault(key, {})[name] = frames_out
            if progress is not None:
                progress(f"{name}: {frames} frames in {time.perf_counter() - started:.1f} s")
    results: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
    for (detector, variant), per_sequence in sequences.items():
        results.setdefault(detector, {})[variant] = tracking_metrics(per_sequence)
    return results


# -- MOTChallenge files ---------------------------------------------------------------------


def read_mot(path: str | Path, min_columns: int = 6) -> np.ndarray:
    """A MOTChallenge text file as an ``(N, C)`` float array (comma or space separated).

    Raises:
        UserError: missing file, unparsable rows or fewer than ``min_columns`` columns.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    try:
        text = path.read_text().replace(",", " ")
        rows = [[float(v) for v in line.split()] for line in text.splitlines() if line.strip()]
    except ValueError as exc:
        raise UserError(f"{path}: not a MOTChallenge file of numbers: {exc}") from exc
    if not rows:
        return np.zeros((0, min_columns))
    width = min(len(r) for r in rows)
    if width < min_columns:
        raise UserError(
            f"{path}: expected at least {min_columns} columns (frame,id,x,y,w,h,...), got {width}"
        )
    return np.array([r[:width] for r in rows])


def _xywh_to_xyxy(rows: np.ndarray) -> np.ndarray:
    return np.concatenate([rows[:, 2:4], rows[:, 2:4] + rows[:, 4:6]], axis=1)


def mot_truth(gt: np.ndarray) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """frame -> (ids, boxes, ignore boxes) from gt.txt rows.

    Rows with ``conf`` 0 are not evaluated; classes ``MOT_IGNORE_CLASSES`` become ignore boxes;
    without a class column every row is a pedestrian.
    """
    keep = gt[:, 6] != 0 if gt.shape[1] > 6 else np.ones(len(gt), dtype=bool)
    classes = gt[:, 7] if gt.shape[1] > 7 else np.ones(len(gt))
    ignore = np.isin(classes, MOT_IGNORE_CLASSES)
    person = keep & (classes == 1)
    boxes = _xywh_to_xyxy(gt)
    frames = {}
    for f in np.unique(gt[:, 0]).astype(int):
        at = gt[:, 0] == f
        frames[f] = (gt[at & person, 1].astype(int), boxes[at & person], boxes[at & ignore])
    return frames


def mot_detections(det: np.ndarray, frame: int) -> np.ndarray:
    """``DETECTION_DTYPE`` rows of one frame of a det.txt (score from column 7)."""
    rows = det[det[:, 0] == frame]
    detections = np.zeros(len(rows), dtype=DETECTION_DTYPE)
    for k, name in enumerate(("x_min", "y_min", "x_max", "y_max")):
        detections[name] = _xywh_to_xyxy(rows)[:, k]
    detections["score"] = rows[:, 6] if det.shape[1] > 6 else 1.0
    detections["visible_fraction"] = 1.0
    detections["index"] = np.arange(len(rows))
    return detections


def mot_image_size(
    gt_path: str | Path, det_path: str | Path, image_size: tuple[int, int] | None = None
) -> tuple[int, int, str]:
    """``(width, height, rule)`` of a MOTChallenge sequence's images, in pixels.

    The first that applies: ``image_size``; ``imWidth`` and ``imHeight`` of a ``seqinfo.ini``
    beside ``gt.txt`` or one folder above it (the MOT layout ``<seq>/gt/gt.txt``,
    ``<seq>/seqinfo.ini``); the extent of the ground-truth and detection boxes. ``rule`` says
    which, for the report.

    Raises:
        UserError: a ``seqinfo.ini`` without positive ``imWidth`` and ``imHeight``.
    """
    if image_size is not None:
        return int(image_size[0]), int(image_size[1]), "--image-size"
    gt_path = Path(gt_path)
    for info in (gt_path.parent / "seqinfo.ini", gt_path.parent.parent / "seqinfo.ini"):
        if info.is_file():
            parser = configparser.ConfigParser()
            try:
                parser.read(info)
                width = parser.getint("Sequence", "imWidth")
                height = parser.getint("Sequence", "imHeight")
            except (configparser.Error, ValueError) as exc:
                raise UserError(f"{info}: no imWidth and imHeight in [Sequence]: {exc}") from exc
            if width < 1 or height < 1:
                raise UserError(f"{info}: imWidth and imHeight must be >= 1")
            return width, height, str(info)
    corners = [_xywh_to_xyxy(read_mot(p))[:, 2:] for p in (gt_path, det_path)]
    width, height = np.ceil(np.concatenate(corners).max(axis=0, initial=1.0)).astype(int)
    return int(width), int(height), "no seqinfo.ini: the extent of the gt and det boxes"


def evaluate_mot(
    gt_path: str | Path,
    det_path: str | Path | None,
    tracks_path: str | Path | None,
    variants: list[str],
    config: TrackerConfig,
    image_size: tuple[int, int] | None = None,
) -> dict[str, dict[str, dict[str, float]]]:
    """Metrics of each tracker variant on a det.txt, or of an existing results file.

    The trackers take the image size ``(width, height)`` from ``image_size``, else as
    ``mot_image_size`` finds it.
    """
    if det_path is not None and tracks_path is not None:
        raise UserError("give --det (detections to track) or --tracks (results to score): one")
    gt = read_mot(gt_path)
    truth = mot_truth(gt)
    if not any(len(ids) for ids, _, _ in truth.values()):
        raise UserError(f"{gt_path}: no ground-truth person rows to score against")
    name = Path(gt_path).parent.parent.name or "sequence"
    if tracks_path is not None:
        res = read_mot(tracks_path)
        frames_out = []
        for f in range(1, int(max(truth, default=0)) + 1):
            ids, boxes, ignore = truth.get(
                f, (np.zeros(0, int), np.zeros((0, 4)), np.zeros((0, 4)))
            )
            rows = res[res[:, 0] == f]
            frames_out.append(
                FrameTruth(ids, boxes, rows[:, 1].astype(int), _xywh_to_xyxy(rows), ignore)
            )
        return {Path(tracks_path).stem: tracking_metrics({name: frames_out})}
    if det_path is None:
        raise UserError("give --det (detections to track) or --tracks (results to score)")
    det = read_mot(det_path)
    if det.shape[1] > 6 and len(det) and not (0.0 <= det[:, 6].min() and det[:, 6].max() <= 1.0):
        raise UserError(f"{det_path}: detection scores must be in [0, 1] (column 7)")
    last = int(max(gt[:, 0].max(initial=0), det[:, 0].max(initial=0)))
    width, height, _ = mot_image_size(gt_path, det_path, image_size)
    factories = tracker_variants(
        dataclasses.replace(config, image_width=width, image_height=height)
    )
    results = {}
    for variant in variants:
        tracker = factories[variant]()
        frames_out = []
        for f in range(1, last + 1):
            out = tracker.update(mot_detections(det, f))
            ids, boxes, ignore = truth.get(
                f, (np.zeros(0, int), np.zeros((0, 4)), np.zeros((0, 4)))
            )
            track_ids, track_boxes = reported(out.tracks)
            frames_out.append(FrameTruth(ids, boxes, track_ids, track_boxes, ignore))
        results[variant] = tracking_metrics({name: frames_out})
    return results


# -- command line ---------------------------------------------------------------------------

TABLE_COLUMNS = (
    "mota",
    "idf1",
    "hota",
    "deta",
    "assa",
    "id_switches",
    "id_switches_per_100_frames",
)


def format_table(results: dict[str, dict[str, dict[str, float]]], title: str) -> str:
    """The ``overall`` row of every variant as an aligned text table."""
    lines = [title, f"{'tracker':24s}" + "".join(f"{c[:12]:>13s}" for c in TABLE_COLUMNS)]
    for variant, rows in results.items():
        row = rows["overall"]
        lines.append(f"{variant:24s}" + "".join(f"{row[c]:13.3f}" for c in TABLE_COLUMNS))
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="source", required=True, metavar="SOURCE")
    sim = sub.add_parser("sim", help="simulator sequences (moving robot, occlusions)")
    sim.add_argument("--families", type=int, nargs="+", default=[5, 6], help="scenario families")
    sim.add_argument(
        "--seeds", type=non_negative_int, nargs="+", default=[0, 1], help="episode seeds"
    )
    sim.add_argument("--frames", type=int, default=200, help="frames per sequence (10 Hz)")
    sim.add_argument(
        "--detectors", nargs="+", default=["gt", "noisy"], choices=DETECTORS,
        help="gt: the true boxes and masks (the tracker alone); noisy: those with misses, "
        "jitter and false positives (--noise-config); segmenter: the perception network",
    )  # fmt: skip
    sim.add_argument("--checkpoint", default="", help="segmenter checkpoint; '' = the default")
    sim.add_argument(
        "--min-visible", type=unit_interval, default=0.1,
        help="visible fraction from which a person counts; below (but seen) = ignored",
    )  # fmt: skip
    sim.add_argument("--noise-config", help="YAML of DetectionNoiseConfig fields")
    mot = sub.add_parser("mot", help="MOTChallenge gt.txt with det.txt or a results file")
    mot.add_argument("--gt", required=True, help="gt.txt (frame,id,x,y,w,h,conf,class,vis)")
    mot.add_argument("--det", help="det.txt to run the trackers on (frame,-1,x,y,w,h,score)")
    mot.add_argument("--tracks", help="a results file (frame,id,x,y,w,h,...) to score instead")
    mot.add_argument(
        "--image-size", type=positive_int, nargs=2, metavar=("W", "H"),
        help="image size in pixels for the trackers; default: seqinfo.ini beside gt.txt or "
        "one folder above, else the extent of the gt and det boxes",
    )  # fmt: skip
    for p in (sim, mot):
        p.add_argument(
            "--variants", nargs="+", default=["seeknet", "sort"],
            choices=list(tracker_variants(TrackerConfig())), help="trackers to compare",
        )  # fmt: skip
        p.add_argument(
            "--config", help="YAML of TrackerConfig fields (e.g. config/tracking.yaml's tracker)"
        )
        p.add_argument("--out", help="write the metrics as JSON here")


def _tracker_config(path: str | None) -> TrackerConfig:
    if path is None:
        return TrackerConfig()
    data = load_yaml(path)
    # Accept a ROS parameter file (node, e.g. /**/seeknet_tracking -> ros__parameters ->
    # tracker, as config/tracking.yaml) or a bare mapping of TrackerConfig fields.
    nodes = [key for key in data if str(key).rsplit("/", 1)[-1] == "seeknet_tracking"]
    if nodes and isinstance(data[nodes[0]], dict):
        data = data[nodes[0]]
    for key in ("ros__parameters", "tracker"):
        if isinstance(data.get(key), dict):
            data = data[key]
    with errors_naming(path, plain_mapping=False):
        return from_dict(TrackerConfig, data)


def _finite(value: Any) -> Any:
    """``value`` with NaN and infinities (e.g. IDF1 of a sequence nobody is in) as ``None``."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def run(args: argparse.Namespace) -> int:
    config = _tracker_config(args.config)
    if args.out:
        check_output_file(args.out)  # before the sequences, not after them
    if args.source == "sim":
        if args.frames < 1 or not args.seeds or not args.families:
            raise UserError("--frames must be >= 1 with at least one family and seed")
        noise = (
            from_dict(DetectionNoiseConfig, load_yaml(args.noise_config))
            if args.noise_config
            else DetectionNoiseConfig()
        )
        results = evaluate_simulator(
            args.families, args.seeds, args.frames, args.detectors, args.variants, config,
            noise, args.min_visible, args.checkpoint, progress=lambda m: print(m, file=sys.stderr),
        )  # fmt: skip
        for detector, table in results.items():
            print(format_table(table, f"detector: {detector}"))
        payload = {
            "source": "sim",
            "families": args.families,
            "seeds": args.seeds,
            "frames": args.frames,
            "noise": to_dict(noise),
            "min_visible": args.min_visible,
        }
    else:
        title = f"MOT: {args.gt}"
        payload = {"source": "mot", "gt": args.gt, "det": args.det, "tracks": args.tracks}
        size = None
        if args.det is not None and args.tracks is None:  # only the trackers need the size
            width, height, rule = mot_image_size(args.gt, args.det, args.image_size)
            size = (width, height)
            title += f"\nimage size: {width} x {height} px ({rule})"
            payload.update(image_size=size, image_size_from=rule)
        results = evaluate_mot(args.gt, args.det, args.tracks, args.variants, config, size)
        print(format_table(results, title))
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        payload.update(arguments=vars(args), tracker=to_dict(config), results=results)
        out.write_text(json.dumps(_finite(payload), indent=1))
    return 0
