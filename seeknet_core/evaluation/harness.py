"""The Table I / Table II episode harness: one robot, one testing path, one perception model.

An episode is one world of a held-out family (5 or 6) with a fixed seed. The robot runs the
testing path's controller in the policy package's environment
(``seeknet_core.policy.env.EmbodiedRecognitionEnv``) at the evaluation time step ``dt``, with
the policy package's ``NetworkView``: every frame goes through the perception network trained
on the training path's views (``Segmenter.camera_frame``, which also matches the detections to
the ground truth, ``seeknet_core.perception.evaluate.match_people``); the harness reads the
view's last frame after every step and feeds it to the tracker. From the frames the episode
records (definitions in ``docs/results.md``):

- on the first frame (t = 0): Acc_cls and the amodal and visible mIoU of the evaluated people;
  those people are the episode's recognition targets;
- on every frame: the fraction of the targets detected (the accuracy curve), read at the
  horizons (80, 160, 320 ms, 1, 3, 5 s) for the table;
- over the episode: the tracking metrics of ``seeknet_core.tracking.metrics``;
- for Table II runs (the view wrapped in a ``ScreeningView``): Acc_C19 at the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from seeknet_core.config import help_field
from seeknet_core.evaluation.tables import horizon_column
from seeknet_core.perception.model import SegmenterConfig
from seeknet_core.screening.ensemble import ScreeningConfig
from seeknet_core.screening.multi_robot import ScreeningView
from seeknet_core.tracking.evaluate import frame_truth as tracking_frame_truth
from seeknet_core.tracking.evaluate import reported
from seeknet_core.tracking.metrics import FrameTruth, tracking_metrics

TESTING_PATHS = ("Passive", "RandomPath", "ShortestPath", "Greedy", "SeekNet")
# "Default": the packaged perception checkpoint, trained on ``seeknet make-perception-data``'s
# randomly moving, person-aiming views (neither of the paper's training paths).
TRAINING_PATHS = ("Passive", "ShortestPath", "SeekNet", "Default")
# Perception trained on Passive or ShortestPath views, crossed with every testing path, plus
# SeekNet/SeekNet (the paper's last row).
TABLE1_CELLS: tuple[tuple[str, str], ...] = (
    *(("Passive", testing) for testing in TESTING_PATHS),
    *(("ShortestPath", testing) for testing in TESTING_PATHS),
    ("SeekNet", "SeekNet"),
)
TABLE2_CELLS: tuple[tuple[str, str], ...] = (("Passive", "Passive"), ("SeekNet", "SeekNet"))
# Acc_tr: the tracking package's metric of that name (docs/tracking.md).
ACC_TR_METRIC = "mota"
# Paper, "Metrics": 80, 160 and 320 ms; 1, 3 and 5 s are ours.
HORIZONS = (0.08, 0.16, 0.32, 1.0, 3.0, 5.0)


@dataclass(frozen=True)
class EvalConfig:
    """Everything ``seeknet eval`` runs; written to ``config.yaml`` beside the results."""

    families: tuple[int, ...] = help_field((5, 6), "scenario families (held out: 5 and 6)")
    episodes_per_family: int = help_field(100, "episodes per family and table cell")
    seed: int = help_field(0, "episode e of a family uses scenario seed seed + e")
    dt: float = help_field(
        0.04, "simulation and camera step, seconds (0.04 puts frames at 80/160/320 ms)"
    )
    horizons: tuple[float, ...] = help_field(HORIZONS, "accuracy horizons, seconds of movement")
    table1_cells: tuple[tuple[str, str], ...] = help_field(
        TABLE1_CELLS, "(training, testing) pairs of Table I"
    )
    table2_cells: tuple[tuple[str, str], ...] = help_field(
        TABLE2_CELLS, "(training, testing) pairs of Table II (screening)"
    )
    perception_passive: str = help_field(
        "results/perception/perception_passive.pt", "perception trained on Passive views"
    )
    perception_shortestpath: str = help_field(
        "results/perception/perception_shortestpath.pt", "perception trained on ShortestPath views"
    )
    perception_seeknet: str = help_field(
        "results/perception/perception_seeknet.pt", "perception trained on SeekNet views"
    )
    perception_default: str = help_field(
        "", "the Default training path's checkpoint ('' = the packaged default)"
    )
    policy_checkpoint: str = help_field("", "SeekNet policy checkpoint ('' = packaged default)")
    camera_width: int = help_field(320, "camera width, pixels")
    camera_height: int = help_field(240, "camera height, pixels")
    screening: ScreeningConfig = help_field(ScreeningConfig(), "Table II screeners and lambda")
    score_threshold: float = help_field(
        SegmenterConfig().score_threshold,
        "operating threshold: a person is recognised by a detection this confident (the "
        "segmenter's default operating point)",
    )
    score_floor: float = help_field(
        0.1, "the segmenter keeps detections down to this score, for the tracker and the targets"
    )
    shield: bool = help_field(
        True, "every method's commands pass the policy node's safety layer, as deployed"
    )
    tracking_min_visible: float = help_field(
        0.1, "visible fraction from which a person counts for Acc_tr (as seeknet eval-tracking)"
    )
    trajectory_family: int = help_field(
        5, "family of the episode drawn in trajectories.png (the first family if not run)"
    )

    def __post_init__(self) -> None:
        if not self.families or any(f not in range(1, 7) for f in self.families):
            raise ValueError(f"families must be scenario families 1..6, got {self.families}")
        if self.episodes_per_family < 1:
            raise ValueError("episodes_per_family must be >= 1")
        if not 0.0 < self.dt <= 0.1:
            raise ValueError(f"dt must be in (0, 0.1] seconds, got {self.dt}")
        if not self.horizons or min(self.horizons) <= 0.0:
            raise ValueError("horizons must be positive seconds")
        for horizon in self.horizons:
            if abs(horizon / self.dt - round(horizon / self.dt)) > 1e-6:
                raise ValueError(f"horizon {horizon} s is not a whole number of dt = {self.dt} s")
        for name in ("score_threshold", "score_floor", "tracking_min_visible"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.score_floor > self.score_threshold:
            raise ValueError("score_floor must not exceed score_threshold")
        if self.camera_width < 32 or self.camera_height < 32:
            raise ValueError(f"camera must be at least 32 x 32 pixels, got "
                             f"{self.camera_width} x {self.camera_height}")  # fmt: skip
        if self.trajectory_family not in range(1, 7):
            raise ValueError(f"trajectory_family must be 1..6, got {self.trajectory_family}")
        for training, testing in (*self.table1_cells, *self.table2_cells):
            if training not in TRAINING_PATHS or testing not in TESTING_PATHS:
                raise ValueError(
                    f"cell {training}/{testing}: training must be one of {TRAINING_PATHS}, "
                    f"testing one of {TESTING_PATHS}"
                )

    def perception_checkpoint(self, training: str) -> str:
        """The perception checkpoint of a training path."""
        return getattr(self, "perception_" + training.lower())

    @property
    def steps(self) -> int:
        """Steps per episode: up to the longest horizon."""
        return round(max(self.horizons) / self.dt)

    def episode_seeds(self) -> list[tuple[int, int]]:
        """``(family, seed)`` of every episode of a cell, the same for every cell."""
        return [
            (family, self.seed + e) for family in self.families
            for e in range(self.episodes_per_family)
        ]  # fmt: skip


@dataclass
class FrameRecord:
    """One robot frame as the policy package's ``NetworkView`` saw it (its ``last``)."""

    frame: Any  # sim_bridge.camera.CameraFrame
    result: Any  # perception SegmentationResult
    matches: np.ndarray  # PERSON_MATCH_DTYPE rows of the people in the image


@dataclass
class EpisodeResult:
    """One episode of one (training, testing) cell; fractions in [0, 1], NaN when undefined."""

    training: str
    testing: str
    family: int
    seed: int
    acc_cls: float
    miou: float
    visible_miou: float
    targets: int
    times: np.ndarray  # (T,) seconds since the first frame
    accuracy: np.ndarray  # (T,) fraction of the targets detected on each frame
    target_confidence: np.ndarray  # (T,) mean detection confidence of the targets (0 if missed)
    trajectory: np.ndarray  # (T, 2) robot positions, metres
    tracking: dict[str, float] = field(default_factory=dict)
    acc_c19: float = math.nan
    collisions: int = 0

    def horizon_accuracy(self, seconds: float) -> float:
        """Accuracy on the frame ``seconds`` after the first (NaN past the episode's end)."""
        index = int(np.argmin(np.abs(self.times - seconds)))
        return float(self.accuracy[index]) if abs(self.times[index] - seconds) < 1e-6 else math.nan

    def row(self, horizons: tuple[float, ...]) -> dict[str, Any]:
        """The flat per-episode record written to ``episodes.csv``."""
        row: dict[str, Any] = {
            "training": self.training,
            "testing": self.testing,
            "family": self.family,
            "seed": self.seed,
            "targets": self.targets,
            "acc_cls": self.acc_cls,
            "miou": self.miou,
            "visible_miou": self.visible_miou,
            "acc_tr": self.tracking.get(ACC_TR_METRIC, math.nan),
            "acc_c19": self.acc_c19,
            "collisions": self.collisions,
        }
        for horizon in horizons:
            value = self.horizon_accuracy(horizon)
            row[horizon_column(horizon)] = value
            row["delta_" + horizon_column(horizon).removeprefix("acc_")] = value - self.acc_cls
        for key in ("mota", "idf1", "hota", "id_switches"):
            row[key] = self.tracking.get(key, math.nan)
        return row


def frame_truth(record: FrameRecord, tracks: np.ndarray, min_visible: float) -> FrameTruth:
    """Tracking ground truth and reported tracks of one frame, as ``seeknet eval-tracking``.

    Ground truth: people with visible fraction >= ``min_visible`` (amodal boxes); people seen
    less are "ignore" boxes; reported tracks: confirmed tracks matched this frame, their boxes
    clipped to the image as the ground truth's are (``seeknet_core.tracking.evaluate.frame_truth``
    and ``reported``).
    """
    gt_ids, gt_boxes, ignore = tracking_frame_truth(record.frame, min_visible)
    track_ids, track_boxes = reported(tracks, record.frame.rgb.shape[:2])
    return FrameTruth(gt_ids, gt_boxes, track_ids, track_boxes.reshape(-1, 4), ignore)


def recognised(matches: np.ndarray, score_threshold: float) -> np.ndarray:
    """(N,) bool: people matched by a detection at or above the operating score threshold.

    The segmenter runs at the lower ``score_floor``; matching is greedy in descending score and
    NMS never lets a weaker box suppress a stronger one, so the people matched by detections at
    or above the threshold are exactly those the perception package's Acc_cls counts when the
    segmenter runs at the threshold itself.
    """
    return matches["detected"] & (matches["score"] >= score_threshold)


def reseed_screening(env: Any, family: int, seed: int) -> None:
    """Give the environment's ``ScreeningView`` (if any) the generator of episode
    ``(family, seed)``: the same screener noise for the same world in every cell."""
    if isinstance(env.view, ScreeningView):
        env.view.rng = np.random.default_rng((family, seed))


def run_episode(
    runner: Any, view: Any, training: str, testing: str, family: int, seed: int,
    config: EvalConfig, tracker: Any,
) -> EpisodeResult:  # fmt: skip
    """Run one episode and measure it.

    Args:
        runner: the testing path, a ``seeknet_core.policy.baselines.Runner``: ``env`` (an
            ``EmbodiedRecognitionEnv`` whose view model is ``view``, possibly inside a
            ``ScreeningView``), ``reset(seed, family) -> obs`` and ``act(obs)``.
        view: the ``seeknet_core.policy.env.NetworkView`` inside the runner's view model; its
            ``last`` (frame, result, matches) is read after every environment call.
        training, testing: the cell's names, for the record.
        family, seed: the world.
        config: horizons, dt.
        tracker: a ``seeknet_core.tracking.tracker.Tracker`` (reset here).

    The screeners' noise (a ``ScreeningView``'s generator) is reseeded from ``(family, seed)``
    before the episode, so that its result depends only on the episode, not on the episodes the
    runner ran before (what makes ``--workers`` deterministic).
    """
    tracker.reset()
    reseed_screening(runner.env, family, seed)
    obs = runner.reset(seed, family)
    env = runner.env
    first = FrameRecord(*view.last)  # the reset frame
    collisions = 0
    evaluated = first.matches[first.matches["evaluated"]]
    hit = recognised(evaluated, config.score_threshold)
    targets = evaluated["person_id"].astype(np.int64)
    acc_cls = float(hit.mean()) if len(evaluated) else math.nan
    miou = float(np.mean(evaluated["amodal_iou"] * hit)) if len(evaluated) else math.nan
    visible_miou = float(np.mean(evaluated["visible_iou"] * hit)) if len(evaluated) else math.nan
    accuracy, confidence, trajectory, truth = [], [], [], []

    def measure(record: FrameRecord) -> None:
        matches = record.matches
        hits = recognised(matches, config.score_threshold)
        detected = dict(
            zip(matches["person_id"][hits].tolist(), matches["score"][hits].tolist(), strict=True)
        )
        if len(targets):
            accuracy.append(float(np.mean([int(t) in detected for t in targets])))
            confidence.append(float(np.mean([detected.get(int(t), 0.0) for t in targets])))
        else:
            accuracy.append(math.nan)
            confidence.append(math.nan)
        pose = env.world.robots[0].pose
        trajectory.append(pose[:2].copy())
        output = tracker.update(
            record.result.detections, record.result.instance_labels, record.result.amodal_masks,
            record.frame.rgb, odometry=(float(pose[0]), float(pose[1]), float(pose[2])),
        )  # fmt: skip
        truth.append(frame_truth(record, output.tracks, config.tracking_min_visible))

    measure(first)
    for _ in range(config.steps):
        obs, _, _, _, infos = env.step(runner.act(obs))
        collisions += int(infos[0]["collided"])
        measure(FrameRecord(*view.last))
    name = f"{training}/{testing}/{family}/{seed}"
    tracking = tracking_metrics({name: truth})[name]
    state = getattr(env.view, "state", None)
    return EpisodeResult(
        training=training, testing=testing, family=family, seed=seed, acc_cls=acc_cls,
        miou=miou, visible_miou=visible_miou, targets=len(targets),
        times=np.arange(config.steps + 1) * env.world.config.dt, accuracy=np.array(accuracy),
        target_confidence=np.array(confidence), trajectory=np.array(trajectory),
        tracking=tracking, acc_c19=state.acc_c19() if state is not None else math.nan,
        collisions=collisions,
    )  # fmt: skip
