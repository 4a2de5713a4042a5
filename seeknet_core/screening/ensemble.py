"""The screener ensemble and the per-person screening state it accumulates over frames.

:class:`ScreeningState` is shared by every robot that screens the same crowd: each robot's
frames add evidence to the same per-person accumulators, so a person screened by one robot is
screened for all (multi-robot screening, :mod:`seeknet_core.screening.multi_robot`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from seeknet_core.config import help_field
from seeknet_core.screening.fusion import (
    fuse,
    observed_markers,
    screening_confidence,
    screening_outcome_correct,
    sigmoid,
    temporal_mean,
)
from seeknet_core.screening.observation import (
    MARKERS,
    MarkerName,
    ScreenerConfig,
    facing_angle,
    observe,
    region_pixels,
    view_quality,
)

_DEG = math.pi / 180.0

# Six screeners, two per marker, with opposite biases and different needs. The numbers are our
# design for a 320x240 camera with a 70 degree field of view (about 230 px focal length: a
# 1.7 m person is ~130 px tall at 3 m, their head ~20 px); the paper does not give its models.
DEFAULT_SCREENERS: tuple[ScreenerConfig, ...] = (
    # Hand-to-mouth gestures: upper body, tolerant of side views.
    ScreenerConfig(
        name="cough_gesture",
        marker="cough",
        region_top=0.55,
        min_pixels=80,
        full_pixels=700,
        full_distance=2.5,
        max_distance=7.0,
        full_facing=45 * _DEG,
        max_facing=110 * _DEG,
        gain=2.0,
        bias=0.4,
        noise_std=1.0,
    ),
    # Posture (hunched, shaking): whole figure, far and oblique views work, weak signal.
    ScreenerConfig(
        name="cough_posture",
        marker="cough",
        region_top=1.0,
        min_pixels=200,
        full_pixels=1800,
        full_distance=3.0,
        max_distance=8.0,
        full_facing=60 * _DEG,
        max_facing=150 * _DEG,
        gain=1.2,
        bias=-0.3,
        noise_std=1.2,
    ),
    # Facial redness from colour: the face only, close and frontal.
    ScreenerConfig(
        name="flush_colour",
        marker="flush",
        region_top=0.15,
        min_pixels=20,
        full_pixels=160,
        full_distance=1.5,
        max_distance=4.5,
        full_facing=25 * _DEG,
        max_facing=70 * _DEG,
        gain=2.5,
        bias=0.5,
        noise_std=0.8,
    ),
    # Skin-tone contrast of face and neck: a little more tolerant, negatively biased.
    ScreenerConfig(
        name="flush_contrast",
        marker="flush",
        region_top=0.25,
        min_pixels=30,
        full_pixels=260,
        full_distance=2.0,
        max_distance=5.0,
        full_facing=35 * _DEG,
        max_facing=80 * _DEG,
        gain=1.8,
        bias=-0.5,
        noise_std=1.0,
    ),
    # Mask detectors: face region, frontal to three-quarter views.
    ScreenerConfig(
        name="mask_detector_a",
        marker="mask_worn",
        region_top=0.15,
        min_pixels=20,
        full_pixels=150,
        full_distance=2.0,
        max_distance=6.0,
        full_facing=40 * _DEG,
        max_facing=85 * _DEG,
        gain=3.0,
        bias=0.3,
        noise_std=0.7,
    ),
    ScreenerConfig(
        name="mask_detector_b",
        marker="mask_worn",
        region_top=0.2,
        min_pixels=25,
        full_pixels=200,
        full_distance=2.5,
        max_distance=6.0,
        full_facing=45 * _DEG,
        max_facing=95 * _DEG,
        gain=2.2,
        bias=-0.4,
        noise_std=0.9,
    ),
)


@dataclass(frozen=True)
class ScreeningConfig:
    """The ensemble, its late-fusion prior and the screened threshold lambda."""

    screeners: tuple[ScreenerConfig, ...] = help_field(
        DEFAULT_SCREENERS, "the screeners of the ensemble (each scores one marker)"
    )
    prior: float = help_field(
        0.5, "prior probability of each marker before any view (0.5 = undecided), in (0, 1)"
    )
    threshold: float = help_field(
        0.8, "lambda: a person is screened once their screening confidence exceeds it, (0.5, 1)"
    )
    symptom_markers: tuple[MarkerName, ...] = help_field(
        ("cough", "flush"), "markers whose presence makes the screening outcome positive"
    )

    def __post_init__(self) -> None:
        if not self.screeners:
            raise ValueError("screeners: need at least one screener")
        names = [s.name for s in self.screeners]
        if len(set(names)) != len(names):
            raise ValueError(f"screeners: names must be unique, got {names}")
        if not 0.0 < self.prior < 1.0:
            raise ValueError(f"prior must be in (0, 1), got {self.prior}")
        if not 0.5 < self.threshold < 1.0:
            raise ValueError(f"threshold must be in (0.5, 1), got {self.threshold}")
        unknown = [m for m in self.symptom_markers if m not in MARKERS]
        if unknown or not self.symptom_markers:
            raise ValueError(f"symptom_markers must be a non-empty subset of {list(MARKERS)}")
        missing = [m for m in self.symptom_markers if m not in self.screener_markers]
        if missing:
            raise ValueError(f"no screener scores the symptom marker(s) {missing}")

    @property
    def screener_markers(self) -> tuple[MarkerName, ...]:
        """(K,) the marker of each screener, in ensemble order."""
        return tuple(s.marker for s in self.screeners)


@dataclass(frozen=True)
class PersonViews:
    """What the camera shows of N people in one frame, as the screeners need it.

    Attributes:
        person_ids: (N,) uint32 person ids.
        region_pixels: (N, K) visible pixels of each person in each screener's region.
        distance: (N,) metres from the camera.
        facing: (N,) facing angle, radians in [0, pi] (0 = facing the camera).
    """

    person_ids: np.ndarray
    region_pixels: np.ndarray
    distance: np.ndarray
    facing: np.ndarray


def person_views(
    config: ScreeningConfig,
    gt_people: np.ndarray,
    visible_masks: dict[int, np.ndarray],
    headings: np.ndarray,
    camera_xy: np.ndarray,
) -> PersonViews:
    """Build the screeners' inputs from one camera frame's ground truth.

    Args:
        config: the ensemble (for each screener's region).
        gt_people: (N,) ``seeknet_core.records.GT_PERSON_DTYPE`` rows of the frame.
        visible_masks: person id -> (H, W) bool visible mask; people absent are invisible.
        headings: (N,) heading of each row's person in the map frame, radians.
        camera_xy: (2,) camera position in the map frame, metres.

    Returns:
        The :class:`PersonViews` of the N rows, in row order.
    """
    headings = np.asarray(headings, float)
    if headings.shape != (len(gt_people),):
        raise ValueError(f"headings must be ({len(gt_people)},), got {headings.shape}")
    pixels = np.zeros((len(gt_people), len(config.screeners)))
    for i, row in enumerate(gt_people):
        mask = visible_masks.get(int(row["person_id"]))
        if mask is None or row["visible_fraction"] <= 0.0:
            continue
        box = np.array([row["x_min"], row["y_min"], row["x_max"], row["y_max"]], float)
        for k, screener in enumerate(config.screeners):
            pixels[i, k] = region_pixels(mask, box, screener.region_top)
    person_xy = np.stack([gt_people["map_x"], gt_people["map_y"]], axis=1).astype(float)
    return PersonViews(
        person_ids=np.asarray(gt_people["person_id"], np.uint32),
        region_pixels=pixels,
        distance=np.asarray(gt_people["distance"], float),
        facing=facing_angle(person_xy, headings, camera_xy),
    )


def frame_views(config: ScreeningConfig, frame: Any, people: Sequence[Any]) -> PersonViews:
    """:func:`person_views` of a simulator camera frame.

    Args:
        config: the ensemble.
        frame: a ``sim_bridge.camera.CameraFrame`` (``people`` rows in world order, masks,
            ``pose`` x, y, ... of the camera in the map).
        people: the world's ``Person`` records, in the same order as ``frame.people``.
    """
    headings = np.array([p.heading for p in people], float)
    return person_views(config, frame.people, frame.visible_masks, headings, frame.pose[:2])


def marker_truth(people: Sequence[Any]) -> np.ndarray:
    """(N, M) bool hidden markers of ``Person`` records, columns in ``MARKERS`` order."""
    return np.array(
        [[bool(getattr(p.markers, m)) for m in MARKERS] for p in people], bool
    ).reshape(len(people), len(MARKERS))


def ensemble_quality(config: ScreeningConfig, views: PersonViews) -> np.ndarray:
    """(N, K) view quality of every person for every screener."""
    return np.stack(
        [
            view_quality(s, views.region_pixels[:, k], views.distance, views.facing)
            for k, s in enumerate(config.screeners)
        ],
        axis=1,
    ).reshape(len(views.person_ids), len(config.screeners))


class ScreeningState:
    """Per-person accumulators of every screener's quality-weighted scores.

    Args:
        config: the ensemble.
        person_ids: every person of the crowd to screen (fixes the row order of the outputs).
        truth: (N, M) bool ground-truth markers of those people, columns in ``MARKERS`` order.
    """

    def __init__(self, config: ScreeningConfig, person_ids: np.ndarray, truth: np.ndarray) -> None:
        self.config = config
        self.person_ids = np.asarray(person_ids, np.uint32)
        self.truth = np.asarray(truth, bool)
        if self.truth.shape != (len(self.person_ids), len(MARKERS)):
            raise ValueError(
                f"truth must be ({len(self.person_ids)}, {len(MARKERS)}), got {self.truth.shape}"
            )
        self._row = {int(pid): i for i, pid in enumerate(self.person_ids)}
        if len(self._row) != len(self.person_ids):
            raise ValueError("person_ids must be unique")
        shape = (len(self.person_ids), len(config.screeners))
        self.sum_quality = np.zeros(shape)
        self.sum_weighted_scores = np.zeros(shape)
        self.frames_observed = np.zeros(shape, np.int64)
        self._screened = np.zeros(len(self.person_ids), bool)
        self._marker_column = np.array([MARKERS.index(m) for m in config.screener_markers])

    def observe_frame(
        self,
        views: PersonViews,
        rng: np.random.Generator,
        detected: np.ndarray | None = None,
    ) -> np.ndarray:
        """Score one frame with every screener and add the evidence; then mark as screened
        whoever's confidence now exceeds lambda.

        A screened person's evidence is frozen from then on (no more frames are added): each
        person is screened once, their outcome is the one reached at that moment, and the
        screened fraction never falls.

        Args:
            views: what the frame shows (people not in this state are ignored).
            rng: score noise.
            detected: optional (N,) bool; people the detector did not find are not screened
                (the paper screens the people its amodal detection pipeline finds).

        Returns:
            (N, K) the quality used per person and screener (0 where not scored).
        """
        quality = ensemble_quality(self.config, views)
        if detected is not None:
            quality = quality * np.asarray(detected, bool)[:, None]
        rows = np.array([self._row.get(int(pid), -1) for pid in views.person_ids], np.int64)
        open_rows = (rows >= 0) & ~self._screened[np.maximum(rows, 0)]
        quality = np.where(open_rows[:, None], quality, 0.0)
        truth = self.truth[np.maximum(rows, 0)][:, self._marker_column]
        for k, screener in enumerate(self.config.screeners):
            scores = observe(screener, truth[:, k], quality[:, k], rng)
            seen = quality[:, k] > 0.0
            self.sum_quality[rows[seen], k] += quality[seen, k]
            self.sum_weighted_scores[rows[seen], k] += quality[seen, k] * scores[seen]
            self.frames_observed[rows[seen], k] += 1
        self._screened |= self.confidence() > self.config.threshold
        return quality

    def mean_scores(self) -> np.ndarray:
        """(N, K) per-screener temporal mean scores, NaN where never observed."""
        return temporal_mean(self.sum_weighted_scores, self.sum_quality)

    def probability(self) -> np.ndarray:
        """(N, M) fused probability that each marker is present."""
        return sigmoid(fuse(self.mean_scores(), self.config.screener_markers, self.config.prior))

    def confidence(self) -> np.ndarray:
        """(N,) screening confidence of every person, in [0.5, 1]."""
        return screening_confidence(self.probability())

    def screened(self) -> np.ndarray:
        """(N,) bool: people whose confidence has exceeded lambda (their evidence is frozen)."""
        return self._screened.copy()

    def correct(self) -> np.ndarray:
        """(N,) bool: the screening outcome is right (unobserved symptoms count as wrong)."""
        columns = tuple(MARKERS.index(m) for m in self.config.symptom_markers)
        observed = observed_markers(self.mean_scores(), self.config.screener_markers)
        return screening_outcome_correct(self.probability(), observed, self.truth, columns)

    def acc_c19(self) -> float:
        """Acc_C19 of the crowd so far, in [0, 1] (see :mod:`seeknet_core.screening.fusion`)."""
        return float(np.mean(self.correct())) if len(self.person_ids) else float("nan")
