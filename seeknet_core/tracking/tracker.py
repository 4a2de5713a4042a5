"""Multi-person tracking on amodal boxes, through occlusion, with stable identities.

``Tracker`` follows ByteTrack's two-stage association (Zhang et al., ECCV 2022): confident
detections are matched first to the confirmed tracks, seen and lost together (lost tracks pay a
small penalty, so a track seen a frame ago wins a tie, and may re-identify by appearance), then
the weak (often occluded) detections to the seen tracks still unmatched, then the rest of the
confident ones to new (tentative) tracks. Each stage
solves a gated Hungarian problem (scipy) over a cost that fuses box motion (IoU or the paper's
``d_change``), visible-mask overlap and a colour-histogram appearance cue; the appearance cue
also lets a track lost behind an obstacle for up to ``max_lost_time`` seconds take back its
detection when the person reappears farther away than box overlap would allow. A
constant-velocity Kalman filter (``kalman.py``) predicts each box, after an optional ego-motion
correction from odometry (see ``ego_motion_transform``).

``SortTracker`` is the plain IoU-only SORT baseline (Bewley et al., ICIP 2016) for comparison.

Both return ``TrackerOutput``: a ``TRACK_DTYPE`` table of the live tracks and, given a label
image, the visible pixels re-labelled with track ids.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numba
import numpy as np

from seeknet_core.config import help_field
from seeknet_core.errors import UserError
from seeknet_core.perception.priors import d_change
from seeknet_core.records import (
    DETECTION_DTYPE,
    TRACK_CONFIRMED,
    TRACK_DTYPE,
    TRACK_LOST,
    TRACK_TENTATIVE,
)
from seeknet_core.tracking.association import (
    INFEASIBLE,
    ColourHistograms,
    FrameMasks,
    assign,
    bhattacharyya_matrix,
    box_iou,
    iou_matrix,
    label_words,
    shifted_mask_iou,
)
from seeknet_core.tracking.kalman import (
    ConstantVelocityKalman,
    cxcywh_to_xyxy,
    predict_row,
    update_row,
    xyxy_to_cxcywh,
)

# A track that is no longer kept (never published; records.py has only the live states).
TRACK_REMOVED = 3

# Columns of a lost track's anchor: the person's ground position and velocity in the odometry
# frame (m, m per frame), their size (m) and the box centre's height below the optical axis (m).
PERSON_ANCHOR = ("x", "y", "vx", "vy", "width", "height", "below_axis")

# Walking speeds above this are a depth error, not a person (sim walkers: median 0.67 m/s).
MAX_PERSON_SPEED = 2.0  # m/s


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of the occlusion-aware ByteTrack-style tracker."""

    motion_cost: Literal["iou", "d_change"] = help_field(
        "iou", "box distance for association: 1 - IoU, or the paper's relative change d_change"
    )
    iou_gate: float = help_field(0.2, "smallest box IoU for a match (motion_cost: iou)")
    d_change_gate: float = help_field(
        6.0, "largest d_change for a match, square-root pixels (motion_cost: d_change)"
    )
    # ByteTrack's 0.5 was set for its detector; the segmenter's Soft-NMS lowers the confidence
    # of a person overlapped by a neighbour by (1 - IoU). On families 1-4 with segmenter
    # detections 0.45 raised MOTA 0.683 -> 0.701 (seeds 0-4) and 0.674 -> 0.676 (seeds 5-9),
    # IDF1 0.750 -> 0.762 and 0.750 -> 0.753, with 6 fewer id switches (0.4: more switches,
    # 0.35: more false positives; docs/tracking.md).
    high_score: float = help_field(
        0.45, "detections at or above this confidence are matched first (ByteTrack: 0.5)"
    )
    low_score: float = help_field(
        0.1, "detections below this confidence are ignored (ByteTrack: 0.1)"
    )
    new_track_score: float = help_field(
        0.6, "an unmatched detection starts a track at or above this confidence (ByteTrack: 0.6)"
    )
    low_iou_gate: float = help_field(
        0.5, "smallest box IoU to match a low-confidence detection (ByteTrack: 0.5)"
    )
    min_hits: int = help_field(2, "matched frames in a row before a track is confirmed")
    max_lost_time: float = help_field(
        8.0, "seconds a confirmed track is kept unseen (hidden) before it is removed"
    )
    frame_period: float = help_field(
        0.1, "seconds between frames, to turn times into frames (simulator dt: 0.1 s)"
    )
    motion_weight: float = help_field(1.0, "weight of the box cost in the fused cost")
    mask_weight: float = help_field(0.0, "weight of the mask-overlap cost (0 disables it)")
    appearance_weight: float = help_field(1.0, "weight of the appearance cost (0 disables it)")
    mask_source: Literal["visible", "amodal"] = help_field(
        "visible", "masks compared frame to frame: visible (label image) or amodal (mask stack)"
    )
    mask_max_age: int = help_field(
        2, "frames a track's last mask stays usable for the mask-overlap cost"
    )
    appearance_bins: tuple[int, int] = help_field(
        (16, 8), "hue and saturation bins of the colour histogram"
    )
    appearance_momentum: float = help_field(
        0.9, "weight of the old appearance when a confident detection updates it"
    )
    appearance_min_pixels: int = help_field(
        40, "fewest visible pixels for a detection's histogram to count"
    )
    appearance_min_visible: float = help_field(
        0.4,
        "smallest visible fraction for a detection's histogram to count (occluded people "
        "show a different part of themselves each frame)",
    )
    appearance_veto: float = help_field(
        0.6, "a pair whose Bhattacharyya distance exceeds this never matches"
    )
    reid_appearance_gate: float = help_field(
        0.35, "a lost track may take a detection outside the box gate below this distance"
    )
    reid_distance_gate: float = help_field(
        2.5, "and only within this centre distance, in predicted box heights"
    )
    # Measured on families 1-4 (seeds 0-9, segmenter detections) against DeepSORT's cascade
    # (seen tracks strictly first): IDF1 0.750 -> 0.763 at 0.1-0.3 alike, 0.759 with 0 but
    # 19 more id switches (docs/tracking.md).
    lost_track_penalty: float = help_field(
        0.15, "cost added to a lost track's pairs in the first association (seen tracks win ties)"
    )
    duplicate_iou: float = help_field(
        0.85, "a lost track this close (IoU) to a matched one, alike in colour, is merged into it"
    )
    pursuit_lambda: float = help_field(
        0.6, "the paper's lambda: people below this confidence are worth pursuing"
    )
    pursuit_memory: float = help_field(
        2.0, "seconds over which the pursuit score of an unseen person decays by 1/e"
    )
    confidence_history: int = help_field(
        10, "frames of detection confidence kept per track (mean used for pursuit)"
    )
    ego_motion: bool = help_field(True, "correct predictions for the robot's own motion (odom)")
    # A mobile base moves at most about 1 m/s and 1 rad/s: a step this large between two
    # frames is a reset odometry frame (a restarted base driver), not motion.
    odometry_jump: tuple[float, float] = help_field(
        (1.5, 1.0),
        "odometry step between two frames (metres, radians) taken for a jump of the odometry "
        "frame: that frame is not corrected and lost tracks lose their odometry anchors",
    )
    focal_px: float = help_field(
        228.5, "camera focal length, pixels (simulator: 320 px wide, 70 deg field of view)"
    )
    principal_x: float | None = help_field(None, "principal point x, pixels; None = image centre")
    principal_y: float | None = help_field(None, "principal point y, pixels; None = image centre")
    image_width: int = help_field(320, "image width, pixels, when no image comes with a frame")
    image_height: int = help_field(240, "image height, pixels, when no image comes with a frame")
    person_height: float = help_field(
        1.72, "assumed person height, metres, to estimate depth from box height"
    )
    std_weight_position: float = help_field(
        1.0 / 20.0, "Kalman position noise per frame, fraction of box size (DeepSORT: 1/20)"
    )
    std_weight_velocity: float = help_field(
        1.0 / 160.0, "Kalman velocity noise per frame, fraction of box size (DeepSORT: 1/160)"
    )

    def __post_init__(self) -> None:
        for name in (
            "appearance_min_visible",
            "iou_gate",
            "low_iou_gate",
            "appearance_veto",
            "reid_appearance_gate",
            "duplicate_iou",
            "lost_track_penalty",
        ):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if not 0.0 <= self.low_score <= self.high_score <= 1.0:
            raise ValueError("need 0 <= low_score <= high_score <= 1")
        if not 0.0 <= self.appearance_momentum < 1.0:
            raise ValueError("appearance_momentum must be in [0, 1)")
        if self.min_hits < 1 or self.confidence_history < 1 or self.mask_max_age < 0:
            raise ValueError("min_hits and confidence_history must be >= 1, mask_max_age >= 0")
        if len(self.odometry_jump) != 2 or min(self.odometry_jump) <= 0.0:
            raise ValueError(
                f"odometry_jump must be (metres, radians) > 0, got {self.odometry_jump}"
            )
        if self.frame_period <= 0.0 or self.max_lost_time < 0.0 or self.pursuit_memory <= 0.0:
            raise ValueError("frame_period and pursuit_memory must be > 0, max_lost_time >= 0")
        if min(self.motion_weight, self.mask_weight, self.appearance_weight) < 0.0:
            raise ValueError("cue weights must be >= 0")
        if self.motion_weight <= 0.0:
            raise ValueError("motion_weight must be > 0")
        if min(self.appearance_bins) < 1 or self.focal_px <= 0.0 or self.person_height <= 0.0:
            raise ValueError("appearance_bins, focal_px and person_height must be positive")
        if not 0.0 < self.pursuit_lambda <= 1.0:
            raise ValueError("pursuit_lambda must be in (0, 1]")

    @property
    def max_lost_frames(self) -> int:
        """``max_lost_time`` in frames."""
        return round(self.max_lost_time / self.frame_period)


@dataclass(frozen=True)
class SortConfig:
    """Settings of the IoU-only SORT baseline (defaults of Bewley et al.'s reference code)."""

    iou_threshold: float = help_field(0.3, "smallest box IoU for a match")
    min_hits: int = help_field(3, "matched frames before a track is reported")
    max_age: int = help_field(1, "frames a track is kept without a match")
    min_score: float = help_field(0.5, "detections below this confidence are ignored")
    std_weight_position: float = help_field(1.0 / 20.0, "Kalman position noise, fraction of size")
    std_weight_velocity: float = help_field(1.0 / 160.0, "Kalman velocity noise, fraction of size")


class TrackerOutput(NamedTuple):
    """What one update returns.

    Attributes:
        tracks: ``TRACK_DTYPE`` rows of every live track (tentative, confirmed, lost).
        labels: ``(H, W)`` uint16, the track id on each visible pixel of a detection matched
            this frame by a confirmed track, 0 elsewhere; ``None`` without a label image.
    """

    tracks: np.ndarray
    labels: np.ndarray | None


class _Tracks:
    """Every kept track as arrays (struct of arrays), row k = the k-th oldest track.

    One frame's predict, correct and bookkeeping then run as a few array operations over all
    tracks instead of a Python loop over track objects.

    Args:
        appearance_size: length of a colour histogram.
        history: detection confidences kept per track.
    """

    # The per-track array fields; ``masks`` (the ``FrameMasks`` of a track's last mask, or
    # None) is a list beside them.
    ARRAYS = ("track_id", "mean", "cov", "state", "hits", "age", "frames_since_seen", "score",
              "visible_fraction", "detection_index", "scores", "score_count", "appearance",
              "has_appearance", "mask_row", "mask_centre", "anchor", "has_anchor")  # fmt: skip

    def __init__(self, appearance_size: int, history: int) -> None:
        self.track_id = np.zeros(0, dtype=np.int64)
        self.mean = np.zeros((0, 8))  # Kalman means
        self.cov = np.zeros((0, 3, 4))  # Kalman covariances (kalman.py's per-coordinate form)
        self.state = np.zeros(0, dtype=np.int64)  # TRACK_* or TRACK_REMOVED
        self.hits = np.zeros(0, dtype=np.int64)  # frames matched
        self.age = np.zeros(0, dtype=np.int64)  # frames since the track started
        self.frames_since_seen = np.zeros(0, dtype=np.int64)
        self.score = np.zeros(0)  # confidence of the last matched detection
        self.visible_fraction = np.zeros(0)
        self.detection_index = np.zeros(0, dtype=np.int64)  # row matched this frame, or -1
        # The last ``history`` confidences, newest in the last column; the first
        # ``history - score_count`` columns are 0.
        self.scores = np.zeros((0, history))
        self.score_count = np.zeros(0, dtype=np.int64)
        self.appearance = np.zeros((0, appearance_size))  # zeros where has_appearance is False
        self.has_appearance = np.zeros(0, dtype=bool)
        self.mask_row = np.zeros(0, dtype=np.int64)  # the track's row in its masks' frame
        self.mask_centre = np.zeros((0, 2))  # the track's centre when that mask was taken
        # A lost track's person in the odometry frame (``PERSON_ANCHOR``): where it is
        # predicted while unseen, when odometry comes with the frames.
        self.anchor = np.zeros((0, len(PERSON_ANCHOR)))
        self.has_anchor = np.zeros(0, dtype=bool)
        self.masks: list[FrameMasks | None] = []

    def __len__(self) -> int:
        return len(self.track_id)

    def keep(self, rows: np.ndarray) -> None:
        """Keep only ``rows`` (a boolean mask or indices), in their order."""
        for name in self.ARRAYS:
            setattr(self, name, getattr(self, name)[rows])
        self.masks = [self.masks[k] for k in np.arange(len(self.masks))[rows].tolist()]

    def extend(self, masks: list[FrameMasks | None], **columns: np.ndarray) -> None:
        """Append tracks: one array per field of ``ARRAYS``, of the same length."""
        for name in self.ARRAYS:
            setattr(self, name, np.concatenate([getattr(self, name), columns[name]]))
        self.masks.extend(masks)

    def push_scores(self, rows: np.ndarray, scores: np.ndarray) -> None:
        """Add one confidence to the history of each of ``rows`` (distinct track rows)."""
        self.scores[rows, :-1] = self.scores[rows, 1:]
        self.scores[rows, -1] = scores
        self.score_count[rows] = np.minimum(self.score_count[rows] + 1, self.scores.shape[1])

    def score_history(self, row: int) -> np.ndarray:
        """Track ``row``'s kept confidences, oldest first."""
        return self.scores[row, self.scores.shape[1] - self.score_count[row] :]


class _View(NamedTuple):
    """The predicted tracks of one frame as arrays, row k = track row k of ``_Tracks``."""

    unclipped: np.ndarray  # (T, 4) predicted boxes, pixels
    boxes: np.ndarray  # (T, 4) the same clipped to the image
    states: np.ndarray  # (T,) TRACK_* state
    unseen: np.ndarray  # (T,) bool: missed at least the previous frame
    appearance: np.ndarray  # (T, K) colour histograms, zeros where has_appearance is False
    has_appearance: np.ndarray  # (T,) bool


class _Cues(NamedTuple):
    """What one frame's detections offer the association, row d = detection d."""

    boxes: np.ndarray  # (D, 4) amodal boxes, pixels
    masks: FrameMasks | None  # their masks, None when the mask cue is off or has no input
    histograms: np.ndarray  # (D, K) colour histograms
    valid_hist: np.ndarray  # (D,) bool: the histogram may be used


def _pairs(track_rows: np.ndarray, rows: np.ndarray, matches: np.ndarray) -> np.ndarray:
    """``(M, 2)`` ``[track row, detection row]`` of the ``assign`` matches of a sub-problem."""
    return np.stack([track_rows[matches[:, 0]], rows[matches[:, 1]]], axis=1)


@numba.njit(cache=True, nogil=True)
def censor_at_border(
    measured: np.ndarray, predicted: np.ndarray, shape: tuple[int, int], margin: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """Measured boxes with each edge that the image border cut replaced by the prediction's.

    A person partly out of view is detected with a box clipped at the border: that edge says
    only "at least this far". Keeping the predicted edge there (when it lies farther out) stops
    a clipped box from shrinking the track's amodal extent.

    Args:
        measured: ``(N, 4)`` float64 detection boxes, pixels.
        predicted: ``(N, 4)`` float64 unclipped predicted boxes of the matched tracks, pixels.
        shape: ``(H, W)`` of the image.
        margin: pixels from the border within which an edge counts as cut.

    Returns:
        ``(boxes (N, 4), cut (N, 4) bool)``: the measurement to use and which edges
        (left, top, right, bottom) the border cut.
    """
    out = np.empty(measured.shape)
    cut = np.empty(measured.shape, np.bool_)
    for n in range(len(measured)):
        _censor_row(measured[n], predicted[n], shape[0], shape[1], margin, out[n], cut[n])
    return out, cut


@numba.njit(cache=True, nogil=True)
def _censor_row(measured, predicted, height, width, margin, out, cut):
    """``censor_at_border`` of one ``(4,)`` box, into ``out`` and ``cut``."""
    # Left and top edges are cut at 0, right and bottom ones at the far border.
    cut[0] = measured[0] <= margin
    cut[1] = measured[1] <= margin
    cut[2] = measured[2] >= width - margin
    cut[3] = measured[3] >= height - margin
    for k in range(4):
        out[k] = measured[k]
    for k in range(2):
        if cut[k]:
            out[k] = min(measured[k], predicted[k])
        if cut[k + 2]:
            out[k + 2] = max(measured[k + 2], predicted[k + 2])


def _check_detections(detections: np.ndarray) -> np.ndarray:
    if (
        not isinstance(detections, np.ndarray)
        or detections.dtype != DETECTION_DTYPE
        or detections.ndim != 1
    ):
        raise UserError(
            "detections must be a 1-D numpy array of seeknet_core.records.DETECTION_DTYPE"
        )
    boxes, finite = _detection_boxes(detections)
    if not finite:
        raise UserError("detections contain a non-finite box coordinate")
    # index + 1 is the detection's value in the uint16 label image
    if len(detections) and int(detections["index"].max()) > MAX_DETECTION_INDEX:
        raise UserError(
            f"detection index {int(detections['index'].max())} cannot label a uint16 image "
            f"(at most {MAX_DETECTION_INDEX})"
        )
    return boxes


@numba.njit(cache=True, nogil=True)
def _detection_boxes(detections: np.ndarray) -> tuple[np.ndarray, bool]:
    """``(D, 4)`` float64 boxes of ``DETECTION_DTYPE`` rows, and whether all are finite."""
    boxes = np.empty((len(detections), 4))
    finite = True
    for n in range(len(detections)):
        row = detections[n]
        boxes[n, 0], boxes[n, 1] = row.x_min, row.y_min
        boxes[n, 2], boxes[n, 3] = row.x_max, row.y_max
        for k in range(4):
            finite = finite and math.isfinite(boxes[n, k])
    return boxes, finite


def _depth_and_lateral(
    boxes: np.ndarray, focal_px: float, px: float, person_height: float
) -> tuple[np.ndarray, np.ndarray]:
    """A person's depth (from the box height) and offset to the left of the optical axis, m."""
    depth = np.clip(focal_px * person_height / np.maximum(boxes[:, 3], 1.0), 0.3, 100.0)
    return depth, -(boxes[:, 0] - px) * depth / focal_px


def ego_motion_transform(
    boxes_cxcywh: np.ndarray,
    delta: tuple[float, float, float],
    focal_px: float,
    principal: tuple[float, float],
    person_height: float,
) -> np.ndarray:
    """Move boxes seen from the previous camera pose into the current one (static people).

    Model: a pinhole camera on the robot's rotation axis, looking along the robot's heading.
    Each person's depth is estimated from the box height, ``Z = f * person_height / h``, and
    their lateral offset from the box centre, ``X = (cx - px) * Z / f``. The robot moved by
    ``delta = (forward, left, yaw)`` in its previous frame (metres, metres, radians); the point
    is rotated and translated into the new frame and projected again; width, height and the
    vertical offset scale with the depth ratio. A pure rotation ``dyaw`` shifts ``cx`` by about
    ``f * dyaw`` pixels near the image centre (turning left moves the image right).

    Args:
        boxes_cxcywh: ``(N, 4)`` boxes ``(cx, cy, w, h)``, pixels.
        delta: ``(forward, left, yaw)`` motion of the robot since the previous frame.
        focal_px: focal length, pixels.
        principal: ``(px, py)`` principal point, pixels.
        person_height: metres.

    Returns:
        ``(N, 4)`` corrected boxes.
    """
    forward, left, dyaw = delta
    boxes = np.asarray(boxes_cxcywh, dtype=np.float64).reshape(-1, 4)
    px, py = principal
    depth, lateral_left = _depth_and_lateral(boxes, focal_px, px, person_height)
    rel_f, rel_l = depth - forward, lateral_left - left
    c, s = math.cos(dyaw), math.sin(dyaw)
    new_f = np.maximum(c * rel_f + s * rel_l, 0.3)
    new_l = -s * rel_f + c * rel_l
    scale = depth / new_f
    out = boxes.copy()
    out[:, 0] = px - focal_px * new_l / new_f
    out[:, 1] = py + (boxes[:, 1] - py) * scale
    out[:, 2:] = boxes[:, 2:] * scale[:, None]
    return out


def person_anchors(
    boxes_cxcywh: np.ndarray,
    velocity_cx: np.ndarray,
    pose: tuple[float, float, float],
    focal_px: float,
    principal: tuple[float, float],
    person_height: float,
    max_step: float,
) -> np.ndarray:
    """``(N, 7)`` ``PERSON_ANCHOR`` rows of boxes seen from the robot at ``pose`` (odometry).

    The pinhole model of ``ego_motion_transform``: depth from the box height, lateral offset
    from the box centre; the sideways image velocity ``velocity_cx`` (pixels per frame)
    becomes a ground velocity across the line of sight, at most ``max_step`` m per frame.
    """
    boxes = np.asarray(boxes_cxcywh, dtype=np.float64).reshape(-1, 4)
    depth, lateral = _depth_and_lateral(boxes, focal_px, principal[0], person_height)
    metres_per_px = depth / focal_px
    speed = np.clip(
        -np.asarray(velocity_cx, dtype=np.float64) * metres_per_px, -max_step, max_step
    )
    c, s = math.cos(pose[2]), math.sin(pose[2])
    anchors = np.empty((len(boxes), len(PERSON_ANCHOR)))
    anchors[:, 0] = pose[0] + c * depth - s * lateral
    anchors[:, 1] = pose[1] + s * depth + c * lateral
    anchors[:, 2] = -s * speed
    anchors[:, 3] = c * speed
    anchors[:, 4] = boxes[:, 2] * metres_per_px
    anchors[:, 5] = boxes[:, 3] * metres_per_px
    anchors[:, 6] = (boxes[:, 1] - principal[1]) * metres_per_px
    return anchors


def project_anchors(
    anchors: np.ndarray,
    pose: tuple[float, float, float],
    focal_px: float,
    principal: tuple[float, float],
    width: int,
) -> np.ndarray:
    """``(N, 4)`` boxes ``(cx, cy, w, h)`` of ``PERSON_ANCHOR`` rows seen from ``pose``.

    A person less than 0.3 m in front of the camera (beside or behind it) gets a box two image
    widths outside the view, where nothing matches it, of the size it would have at 0.3 m.
    """
    px, py = principal
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = anchors[:, 0] - pose[0], anchors[:, 1] - pose[1]
    ahead = c * dx + s * dy
    lateral = -s * dx + c * dy
    in_front = ahead >= 0.3
    depth = np.maximum(ahead, 0.3)
    px_per_metre = focal_px / depth
    boxes = np.empty((len(anchors), 4))
    boxes[:, 0] = np.where(in_front, px - lateral * px_per_metre, -2.0 * width)
    boxes[:, 1] = py + anchors[:, 6] * px_per_metre
    boxes[:, 2] = anchors[:, 4] * px_per_metre
    boxes[:, 3] = anchors[:, 5] * px_per_metre
    return boxes


def odometry_delta(
    previous: tuple[float, float, float], current: tuple[float, float, float]
) -> tuple[float, float, float]:
    """Robot motion ``(forward, left, yaw)`` from odometry pose ``previous`` to ``current``.

    Poses are ``(x, y, yaw)`` in the odometry frame (metres, radians, REP-103); the result is
    expressed in the previous robot frame, the yaw change wrapped to ``(-pi, pi]``.
    """
    dx, dy = current[0] - previous[0], current[1] - previous[1]
    c, s = math.cos(previous[2]), math.sin(previous[2])
    dyaw = math.remainder(current[2] - previous[2], 2.0 * math.pi)
    return c * dx + s * dy, -s * dx + c * dy, dyaw


MAX_DETECTION_INDEX = np.iinfo(np.uint16).max - 1  # label value index + 1 fits 16 bits


class Tracker:
    """Occlusion-aware multi-person tracker (ByteTrack-style association with fused cues).

    Args:
        config: the settings; ``TrackerConfig()`` by default.
    """

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self._kalman = ConstantVelocityKalman(
            self.config.std_weight_position, self.config.std_weight_velocity
        )
        self._histograms = ColourHistograms(self.config.appearance_bins)
        self.reset()

    def reset(self, keep_ids: bool = False) -> None:
        """Forget every track; ids start again at 1, or with ``keep_ids`` continue after the
        last one given (so that no id seen downstream is reused for another person)."""
        self._tracks = _Tracks(self._histograms.size, self.config.confidence_history)
        self._next_id = self._next_id if keep_ids else 1
        self._previous_odometry: tuple[float, float, float] | None = None
        self._shape = (self.config.image_height, self.config.image_width)
        self.frame_count = 0
        self.odometry_jumps = 0  # odometry steps taken for a reset frame (odometry_jump)

    def confidence_history(self, track_id: int) -> np.ndarray:
        """Detection confidences of a live track, oldest first, at most ``confidence_history``.

        Raises:
            KeyError: if no live track has that id.
        """
        (rows,) = np.nonzero(self._tracks.track_id == track_id)
        if not len(rows):
            raise KeyError(track_id)
        return self._tracks.score_history(int(rows[0])).astype(np.float32)

    def update(
        self,
        detections: np.ndarray,
        labels: np.ndarray | None = None,
        amodal_masks: np.ndarray | None = None,
        image: np.ndarray | None = None,
        odometry: tuple[float, float, float] | None = None,
    ) -> TrackerOutput:
        """Advance one frame.

        Args:
            detections: ``(D,)`` ``DETECTION_DTYPE`` rows (amodal boxes in pixels, confidence,
                visible fraction, index = label value - 1 = slot in the mask stack).
            labels: ``(H, W)`` uint16 visible instance labels, detection index + 1, 0 = none.
                Needed for the visible-mask and appearance cues and for the output labels.
            amodal_masks: ``(N, H, W)`` bool amodal masks indexed by detection ``index``;
                used when ``mask_source`` is ``"amodal"``.
            image: ``(H, W, 3)`` uint8 RGB frame, for the appearance cue.
            odometry: robot pose ``(x, y, yaw)`` in the odometry frame, metres and radians,
                for ego-motion correction.

        Returns:
            The live tracks and the track label image.

        Raises:
            UserError: when an input has the wrong type or shape.
        """
        config = self.config
        boxes = _check_detections(detections)
        scores = detections["score"].astype(np.float64)
        indices = detections["index"].astype(np.int64)
        shape = self._check_images(labels, amodal_masks, image, indices)
        self._shape = shape
        self.frame_count += 1

        self._predict(odometry, shape)

        masks: FrameMasks | None = None
        if config.mask_weight > 0.0:
            if config.mask_source == "amodal" and amodal_masks is not None:
                masks = FrameMasks.from_stack(amodal_masks, boxes, indices)
            elif config.mask_source == "visible" and labels is not None:
                masks = FrameMasks.from_labels(labels, boxes, indices + 1)
        histograms = np.zeros((len(detections), self._histograms.size))
        valid_hist = np.zeros(len(detections), dtype=bool)
        if image is not None and labels is not None and config.appearance_weight > 0.0:
            histograms, pixels = self._histograms(image, labels, indices + 1)
            valid_hist = (pixels >= config.appearance_min_pixels) & (
                detections["visible_fraction"] >= config.appearance_min_visible
            )

        high = np.flatnonzero(scores >= config.high_score)
        low = np.flatnonzero((scores >= config.low_score) & (scores < config.high_score))
        view = self._view()
        cues = _Cues(boxes, masks, histograms, valid_hist)

        # Stage 1: confident detections to the confirmed tracks, seen and lost together
        # (ByteTrack's first association), all cues; lost tracks may also re-identify by
        # appearance, and pay lost_track_penalty so that a track seen a frame ago wins a tie.
        tracked = np.flatnonzero(view.states == TRACK_CONFIRMED)
        lost = np.flatnonzero(view.states == TRACK_LOST)
        lost_cost = self._fused_cost(view, lost, high, cues, allow_reid=True)
        lost_cost[lost_cost < INFEASIBLE] += config.lost_track_penalty
        candidates = np.concatenate([tracked, lost])
        matches, left_candidates, left_high = assign(
            np.concatenate([self._fused_cost(view, tracked, high, cues), lost_cost])
        )
        matched = [_pairs(candidates, high, matches)]
        high = high[left_high]
        left_tracked = left_candidates[left_candidates < len(tracked)]

        # Stage 2: weak detections to seen tracks still unmatched, box IoU only (ByteTrack).
        remaining = tracked[left_tracked]
        if len(remaining) and len(low):
            iou = iou_matrix(view.boxes[remaining], boxes[low])
            matches, _, _ = assign(np.where(iou >= config.low_iou_gate, 1.0 - iou, INFEASIBLE))
            matched.append(_pairs(remaining, low, matches))

        # Stage 3: the rest of the confident detections to tentative tracks.
        tentative = np.flatnonzero(view.states == TRACK_TENTATIVE)
        matches, _, new_rows = assign(self._fused_cost(view, tentative, high, cues))
        matched.append(_pairs(tentative, high, matches))

        track_rows, detection_rows = np.concatenate(matched, axis=0).T
        missed = np.ones(len(self._tracks), dtype=bool)
        missed[track_rows] = False
        self._correct(track_rows, detection_rows, detections, cues, view)
        self._miss(np.flatnonzero(missed))
        self._merge_duplicates()
        new_rows = high[new_rows]
        self._start(new_rows[scores[new_rows] >= config.new_track_score], detections, cues)
        removed = self._tracks.state == TRACK_REMOVED
        if removed.any():
            self._tracks.keep(~removed)
        return TrackerOutput(self._table(), self._relabel(labels, indices))

    # -- steps ------------------------------------------------------------------------------

    def _check_images(
        self,
        labels: np.ndarray | None,
        amodal_masks: np.ndarray | None,
        image: np.ndarray | None,
        indices: np.ndarray,
    ) -> tuple[int, int]:
        shape = (self.config.image_height, self.config.image_width)
        if labels is not None:
            if labels.ndim != 2 or labels.dtype != np.uint16:
                raise UserError(f"labels must be (H, W) uint16, got {labels.shape} {labels.dtype}")
            shape = labels.shape
        if image is not None:
            if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
                raise UserError(f"image must be (H, W, 3) uint8, got {image.shape} {image.dtype}")
            if labels is not None and image.shape[:2] != shape:
                raise UserError(f"image is {image.shape[:2]} but labels are {shape}")
            shape = image.shape[:2]
        if amodal_masks is not None:
            if amodal_masks.ndim != 3 or amodal_masks.dtype != np.bool_:
                raise UserError(f"amodal_masks must be (N, H, W) bool, got {amodal_masks.shape}")
            if labels is not None and amodal_masks.shape[1:] != shape:
                raise UserError(f"amodal masks are {amodal_masks.shape[1:]} but labels {shape}")
            if len(indices) and indices.max() >= len(amodal_masks):
                raise UserError(
                    f"a detection index {indices.max()} has no slot in {len(amodal_masks)} masks"
                )
        return int(shape[0]), int(shape[1])

    def _predict(self, odometry: tuple[float, float, float] | None, shape: tuple[int, int]):
        """Move every track to this frame (its Kalman prediction)."""
        config = self.config
        tracks = self._tracks
        if not len(tracks):
            self._previous_odometry = odometry
            return
        mean = tracks.mean  # predicted in place below
        principal = (
            config.principal_x if config.principal_x is not None else 0.5 * shape[1],
            config.principal_y if config.principal_y is not None else 0.5 * shape[0],
        )
        if config.ego_motion:
            # A track missed in the previous frame is pinned where its person stood then, in
            # the odometry frame: turning away and back brings its box back unchanged, where
            # frame-to-frame corrections lose a person who passes beside or behind the camera.
            newly_lost = np.flatnonzero(
                (tracks.state == TRACK_LOST) & (tracks.frames_since_seen == 1)
            )
            tracks.has_anchor[newly_lost] = self._previous_odometry is not None
            if len(newly_lost) and self._previous_odometry is not None:
                tracks.anchor[newly_lost] = person_anchors(
                    mean[newly_lost, :4], mean[newly_lost, 4], self._previous_odometry,
                    config.focal_px, principal, config.person_height,
                    MAX_PERSON_SPEED * config.frame_period,
                )  # fmt: skip
        delta = None
        if odometry is not None and self._previous_odometry is not None:
            delta = odometry_delta(self._previous_odometry, odometry)
        if delta is not None and (
            math.hypot(delta[0], delta[1]) > config.odometry_jump[0]
            or abs(delta[2]) > config.odometry_jump[1]
        ):
            # Poses before and after a jump are in different frames: this frame gets no
            # correction, and the anchors of lost tracks (old frame) are dropped.
            self.odometry_jumps += 1
            tracks.has_anchor[:] = False
        elif config.ego_motion and delta is not None:
            moved = ego_motion_transform(
                mean[:, :4], delta, config.focal_px, principal, config.person_height
            )
            scale = moved[:, 3] / np.maximum(mean[:, 3], 1.0)
            mean[:, :4] = moved
            mean[:, 4:] *= scale[:, None]
        self._previous_odometry = odometry
        kalman = self._kalman
        runaway = _predict_tracks(
            mean, tracks.cov, tracks.state, tracks.age, kalman.std_weight_position,
            kalman.std_weight_velocity, kalman.min_size, shape,
        )  # fmt: skip
        anchored = np.flatnonzero(tracks.has_anchor & (tracks.state == TRACK_LOST))
        if config.ego_motion and odometry is not None and len(anchored):
            tracks.anchor[anchored, :2] += tracks.anchor[anchored, 2:4]
            mean[anchored, :4] = project_anchors(
                tracks.anchor[anchored], odometry, config.focal_px, principal, shape[1]
            )
            mean[anchored, 4:] = 0.0
            runaway[anchored] = False
        if runaway.any():
            tracks.keep(~runaway)

    def _view(self) -> _View:
        """The predicted tracks' arrays that every stage reads."""
        tracks = self._tracks
        unclipped, boxes = _box_arrays(tracks.mean, self._shape)
        return _View(
            unclipped=unclipped,
            boxes=boxes,
            states=tracks.state.copy(),
            unseen=tracks.frames_since_seen > 0,
            appearance=tracks.appearance,
            has_appearance=tracks.has_appearance,
        )

    def _fused_cost(
        self,
        view: _View,
        track_rows: np.ndarray,
        rows: np.ndarray,
        cues: _Cues,
        allow_reid: bool = False,
    ) -> np.ndarray:
        """``(len(track_rows), len(rows))`` fused costs in [0, 1], ``INFEASIBLE`` outside gates.

        ``track_rows`` index the tracks (and ``view``), ``rows`` the detections.
        """
        config = self.config
        if not len(track_rows) or not len(rows):
            return np.zeros((len(track_rows), len(rows)))
        predicted = view.boxes[track_rows]
        det_boxes = cues.boxes[rows]
        if config.motion_cost == "iou":
            motion, gate = iou_matrix(predicted, det_boxes), config.iou_gate
        else:
            motion, gate = d_change(predicted, det_boxes), config.d_change_gate
        track_hist_valid = view.has_appearance[track_rows]
        det_hist_valid = cues.valid_hist[rows]
        colour = np.zeros((0, 0))  # no appearance term
        if config.appearance_weight > 0.0 and track_hist_valid.any() and det_hist_valid.any():
            colour = bhattacharyya_matrix(view.appearance[track_rows], cues.histograms[rows])
        total, weights, feasible = _fuse(
            motion, config.motion_cost == "iou", gate, config.motion_weight, colour,
            track_hist_valid, det_hist_valid,
            view.unseen[track_rows] if allow_reid else np.zeros(len(track_rows), bool),
            predicted, det_boxes, config.appearance_weight, config.appearance_veto,
            config.reid_appearance_gate, config.reid_distance_gate,
        )  # fmt: skip

        if cues.masks is not None:
            # A pair that is the only option of both its track and its detection is assigned
            # whatever its cost: the mask overlap, the dearest cue, is computed for the others.
            tracks = self._tracks
            contested = (feasible.sum(axis=1) > 1)[:, None] | (feasible.sum(axis=0) > 1)[None, :]
            for a, b in zip(*np.nonzero(feasible & contested), strict=True):
                k = int(track_rows[a])
                track_masks = tracks.masks[k]
                if track_masks is None or tracks.frames_since_seen[k] > config.mask_max_age:
                    continue
                before = track_masks.crop(int(tracks.mask_row[k]))
                now = cues.masks.crop(int(rows[b]))
                if before is None or now is None:
                    continue
                shift = (
                    round(tracks.mean[k, 0] - tracks.mask_centre[k, 0]),
                    round(tracks.mean[k, 1] - tracks.mask_centre[k, 1]),
                )
                overlap = shifted_mask_iou(before, shift, now)
                total[a, b] += config.mask_weight * (1.0 - overlap)
                weights[a, b] += config.mask_weight
        return np.where(feasible, total / weights, INFEASIBLE)

    def _correct(
        self,
        track_rows: np.ndarray,
        detection_rows: np.ndarray,
        detections: np.ndarray,
        cues: _Cues,
        view: _View,
    ) -> None:
        """Kalman-correct each matched track with its detection and update its record."""
        if not len(track_rows):
            return
        config = self.config
        tracks, rows = self._tracks, detection_rows
        height, width = self._shape
        _correct_kernel(
            track_rows, rows, cues.boxes, view.unclipped, height, width,
            tracks.mean, tracks.cov, self._kalman.std_weight_position, self._kalman.min_size,
            tracks.hits, tracks.frames_since_seen, tracks.score, tracks.scores,
            tracks.score_count, tracks.visible_fraction, tracks.detection_index, tracks.state,
            detections["score"], detections["visible_fraction"], config.min_hits,
            cues.valid_hist, cues.histograms, tracks.appearance, tracks.has_appearance,
            # numpy compares the float32 scores with a Python float in float32 (NEP 50)
            np.float32(config.high_score), config.appearance_momentum,
        )  # fmt: skip
        if cues.masks is not None:
            for k in track_rows.tolist():
                tracks.masks[k] = cues.masks
            tracks.mask_row[track_rows] = rows
            tracks.mask_centre[track_rows] = tracks.mean[track_rows, :2]

    def _merge_duplicates(self) -> None:
        """Merge each lost track into a matched one that covers the same person.

        ByteTrack removes such duplicates (IoU above 0.85) keeping the longer-lived track; here
        the pair must also look alike (appearance distance within ``reid_appearance_gate``), so
        a person who walks behind a look-alike is not merged. The older id survives and takes
        the current match.
        """
        config = self.config
        tracks = self._tracks
        pairs = _duplicate_candidates(
            tracks.mean, tracks.state, tracks.frames_since_seen, self._shape, config.duplicate_iou
        )
        for current, old in pairs.tolist():
            if TRACK_REMOVED in (tracks.state[current], tracks.state[old]):
                continue
            if not (tracks.has_appearance[current] and tracks.has_appearance[old]):
                continue
            distance = bhattacharyya_matrix(
                tracks.appearance[current][None], tracks.appearance[old][None]
            )
            if distance[0, 0] > config.reid_appearance_gate:
                continue
            if tracks.age[old] > tracks.age[current]:  # the older id survives
                history = np.concatenate(
                    [tracks.score_history(old), tracks.score_history(current)]
                )[-tracks.scores.shape[1] :]
                for name in ("mean", "cov", "score", "visible_fraction", "detection_index",
                             "mask_row", "mask_centre", "appearance"):  # fmt: skip
                    getattr(tracks, name)[old] = getattr(tracks, name)[current]
                tracks.masks[old] = tracks.masks[current]
                tracks.scores[old] = 0.0
                tracks.scores[old, tracks.scores.shape[1] - len(history) :] = history
                tracks.score_count[old] = len(history)
                tracks.frames_since_seen[old] = 0
                tracks.state[old] = TRACK_CONFIRMED
                tracks.state[current] = TRACK_REMOVED
            else:
                tracks.state[old] = TRACK_REMOVED

    def _miss(self, rows: np.ndarray) -> None:
        """The bookkeeping of the tracks ``rows`` that no detection matched this frame."""
        tracks = self._tracks
        stale_masks = _miss_kernel(
            rows, tracks.frames_since_seen, tracks.detection_index, tracks.state,
            self.config.mask_max_age, self.config.max_lost_frames,
        )  # fmt: skip
        for k in stale_masks.tolist():
            tracks.masks[k] = None  # too old to compare; let go of that frame's label image

    def _start(self, rows: np.ndarray, detections: np.ndarray, cues: _Cues) -> None:
        """New tracks on the detections ``rows``, ids in that order."""
        if not len(rows):
            return
        config = self.config
        count = len(rows)
        mean, cov = self._kalman.initiate(xyxy_to_cxcywh(cues.boxes[rows]))
        score = detections["score"][rows].astype(np.float64)
        scores = np.zeros((count, config.confidence_history))
        scores[:, -1] = score
        valid = cues.valid_hist[rows]
        ones = np.ones(count, dtype=np.int64)
        self._tracks.extend(
            [cues.masks] * count,
            track_id=np.arange(self._next_id, self._next_id + count),
            mean=mean,
            cov=cov,
            state=np.full(
                count, TRACK_CONFIRMED if config.min_hits <= 1 else TRACK_TENTATIVE, np.int64
            ),
            hits=ones,
            age=ones,
            frames_since_seen=np.zeros(count, dtype=np.int64),
            score=score,
            visible_fraction=detections["visible_fraction"][rows].astype(np.float64),
            detection_index=rows,
            scores=scores,
            score_count=ones,
            appearance=np.where(valid[:, None], cues.histograms[rows], 0.0),
            has_appearance=valid,
            mask_row=rows,
            mask_centre=mean[:, :2],
            anchor=np.zeros((count, len(PERSON_ANCHOR))),
            has_anchor=np.zeros(count, dtype=bool),
        )
        self._next_id += count

    def _table(self) -> np.ndarray:
        """``TRACK_DTYPE`` rows of the live tracks, with their pursuit scores.

        Pursuit is high for a confirmed (or lost) person whose mean recent confidence ``c`` is
        below lambda and who was seen lately: ``clip((lambda - c) / lambda, 0, 1) *
        exp(-frames_since_seen * frame_period / pursuit_memory)``; 0 for tentative tracks.
        """
        tracks = self._tracks
        table = np.zeros(len(tracks), dtype=TRACK_DTYPE)
        if not len(tracks):
            return table
        config = self.config
        confidence = tracks.scores.sum(axis=1) / tracks.score_count
        lam = config.pursuit_lambda
        deficit = np.minimum(np.maximum((lam - confidence) / lam, 0.0), 1.0)
        recency = np.exp(-tracks.frames_since_seen * (config.frame_period / config.pursuit_memory))
        _fill_table(
            table, _box_arrays(tracks.mean, self._shape)[0], tracks.track_id, tracks.score,
            tracks.visible_fraction, tracks.state, tracks.age, tracks.frames_since_seen,
            tracks.detection_index,
            np.where(tracks.state == TRACK_TENTATIVE, 0.0, deficit * recency),
        )  # fmt: skip
        return table

    def _relabel(self, labels: np.ndarray | None, indices: np.ndarray) -> np.ndarray | None:
        if labels is None:
            return None
        tracks = self._tracks
        drawn = (tracks.state == TRACK_CONFIRMED) & (tracks.detection_index >= 0)
        pairs = np.stack([tracks.track_id[drawn], tracks.detection_index[drawn]], axis=1)
        return relabel(labels, indices, pairs.tolist())


@numba.njit(cache=True, nogil=True)
def _fuse(
    motion, motion_is_iou, gate, motion_weight, colour, track_valid, detection_valid,
    reid_tracks, predicted, boxes, appearance_weight, veto, reid_gate, reid_distance,
):  # fmt: skip
    """The box and appearance terms of ``Tracker._fused_cost``.

    ``motion`` is the ``(A, B)`` IoU (``motion_is_iou``, cost ``1 - IoU``, admitted from
    ``gate`` up) or the d_change distance (cost ``min(distance / gate, 1)``, admitted up to
    ``gate``). ``colour`` holds the Bhattacharyya distances, or is empty when the appearance
    cue is off: for a pair where both sides have a histogram its weighted distance is added,
    a distance above ``veto`` forbids the pair, and a track of ``reid_tracks`` whose colour
    matches within ``reid_gate`` and whose predicted centre lies within ``reid_distance``
    predicted heights of the detection's is admitted whatever its motion (re-identification).

    Returns:
        ``(A, B)`` weighted cost sums, their weights, and which pairs are feasible.
    """
    rows, columns = motion.shape
    total = np.empty((rows, columns))
    weights = np.empty((rows, columns))
    feasible = np.empty((rows, columns), np.bool_)
    for a in range(rows):
        for b in range(columns):
            weights[a, b] = motion_weight
            value = motion[a, b]
            if motion_is_iou:
                total[a, b] = motion_weight * (1.0 - value)
                feasible[a, b] = value >= gate
            else:
                scaled = value / gate
                total[a, b] = motion_weight * (1.0 if scaled > 1.0 else scaled)  # NaN stays
                feasible[a, b] = value <= gate
    for a in range(colour.shape[0]):
        if not track_valid[a]:
            continue
        height = max(predicted[a, 3] - predicted[a, 1], 1.0)
        for b in range(colour.shape[1]):
            if not detection_valid[b]:
                continue
            distance = colour[a, b]
            total[a, b] += appearance_weight * distance
            weights[a, b] += appearance_weight
            if reid_tracks[a] and distance <= reid_gate:
                gap = math.hypot(
                    0.5 * (predicted[a, 0] + predicted[a, 2]) - 0.5 * (boxes[b, 0] + boxes[b, 2]),
                    0.5 * (predicted[a, 1] + predicted[a, 3]) - 0.5 * (boxes[b, 1] + boxes[b, 3]),
                )
                feasible[a, b] = feasible[a, b] or gap <= reid_distance * height
            feasible[a, b] = feasible[a, b] and distance <= veto
    return total, weights, feasible


@numba.njit(cache=True, nogil=True)
def _miss_kernel(rows, frames_since_seen, detection_index, state, mask_max_age, max_lost):
    """``Tracker._miss`` on the track arrays, in place: a tentative track, or one unseen for
    more than ``max_lost`` frames, is removed, the others become lost.

    Returns:
        The rows whose last mask is now older than ``mask_max_age`` frames.
    """
    stale = np.empty(len(rows), np.int64)
    count = 0
    for k in rows:
        frames_since_seen[k] += 1
        detection_index[k] = -1
        unseen = frames_since_seen[k]
        if unseen > mask_max_age:
            stale[count] = k
            count += 1
        state[k] = (
            TRACK_REMOVED if state[k] == TRACK_TENTATIVE or unseen > max_lost else TRACK_LOST
        )
    return stale[:count]


@numba.njit(cache=True, nogil=True)
def _box_arrays(mean, shape):
    """``(T, 4)`` boxes ``(x_min, y_min, x_max, y_max)`` of ``(T, 8)`` Kalman means
    (``cxcywh_to_xyxy``), and the same clipped to an image of ``shape = (H, W)``."""
    height, width = shape
    unclipped = np.empty((len(mean), 4))
    clipped = np.empty((len(mean), 4))
    for n in range(len(mean)):
        for k in range(4):
            half = 0.5 * mean[n, 2 + k % 2]
            value = mean[n, k % 2] - half if k < 2 else mean[n, k % 2] + half
            unclipped[n, k] = value
            limit = width if k % 2 == 0 else height
            if value < 0.0:  # NaN stays NaN, as with np.maximum / np.minimum
                value = 0.0
            if value > limit:
                value = limit
            clipped[n, k] = value
    return unclipped, clipped


@numba.njit(cache=True, nogil=True)
def _duplicate_candidates(mean, state, frames_since_seen, shape, threshold):
    """``(M, 2)`` track rows ``[seen this frame, lost]`` whose boxes (clipped to the image)
    overlap by IoU >= ``threshold``, in the order of the seen rows, then the lost ones."""
    boxes = _box_arrays(mean, shape)[1]
    pairs = np.empty((len(mean) * len(mean), 2), np.int64)
    count = 0
    for a in range(len(mean)):
        if frames_since_seen[a] != 0:
            continue
        for b in range(len(mean)):
            if state[b] == TRACK_LOST and box_iou(boxes[a], boxes[b]) >= threshold:
                pairs[count, 0], pairs[count, 1] = a, b
                count += 1
    return pairs[:count]


@numba.njit(cache=True, nogil=True)
def _fill_table(
    table, boxes, track_id, score, visible_fraction, state, age, frames_since_seen,
    detection_index, pursuit,
):  # fmt: skip
    """The ``TRACK_DTYPE`` rows of ``Tracker._table``, one per track row, in place."""
    for n in range(len(table)):
        row = table[n]
        row.x_min, row.y_min, row.x_max, row.y_max = (
            boxes[n, 0],
            boxes[n, 1],
            boxes[n, 2],
            boxes[n, 3],
        )
        row.track_id = track_id[n]
        row.score = score[n]
        row.visible_fraction = visible_fraction[n]
        row.state = state[n]
        row.age = age[n]
        row.frames_since_seen = frames_since_seen[n]
        row.detection_index = detection_index[n]
        row.pursuit = pursuit[n]


@numba.njit(cache=True, nogil=True)
def _predict_tracks(mean, cov, state, age, std_position, std_velocity, min_size, shape):
    """``Tracker._predict`` after the ego-motion correction, in place on the track arrays.

    Returns:
        ``(T,)`` bool: the lost tracks whose prediction ran away (far outside any view, or
        absurdly large, as when the ego-motion model puts a person behind the camera), to drop.
    """
    height, width = shape
    runaway = np.zeros(len(mean), np.bool_)
    for n in range(len(mean)):
        lost = state[n] == TRACK_LOST
        if lost:  # an unseen box keeps its size (ByteTrack zeroes its h rate too)
            mean[n, 6] = mean[n, 7] = 0.0
        predict_row(mean[n], cov[n], 1.0, std_position, std_velocity, min_size)
        for k in (2, 3):
            if mean[n, k] < 1.0:  # a box never turns inside out (NaN stays NaN)
                mean[n, k] = 1.0
        age[n] += 1
        finite = True
        for k in range(8):
            finite = finite and math.isfinite(mean[n, k])
        runaway[n] = lost and (
            not finite
            or abs(mean[n, 0] - 0.5 * width) > 20.0 * width
            or abs(mean[n, 1] - 0.5 * height) > 20.0 * height
            or mean[n, 3] > 20.0 * height
        )
    return runaway


@numba.njit(cache=True, nogil=True)
def _correct_kernel(
    track_rows, rows, boxes, predicted, height, width, mean, cov, std_position, min_size,
    hits, frames_since_seen, score, scores, score_count, visible_fraction, detection_index,
    state, detection_score, detection_visible, min_hits, valid_hist, histograms, appearance,
    has_appearance, high_score, momentum,
):  # fmt: skip
    """``Tracker._correct`` in place on the track arrays: track ``track_rows[m]`` takes
    detection ``rows[m]``, measured through ``censor_at_border``; a size cut on both sides
    stops changing; the appearance model moves toward confident detections'
    histograms (an exponential moving average)."""
    history = scores.shape[1]
    measured = np.empty(4)
    cut = np.empty(4, np.bool_)
    z = np.empty(4)
    for m in range(len(track_rows)):
        k, d = track_rows[m], rows[m]
        _censor_row(boxes[d], predicted[k], height, width, 0.5, measured, cut)
        z[2], z[3] = measured[2] - measured[0], measured[3] - measured[1]
        z[0], z[1] = measured[0] + 0.5 * z[2], measured[1] + 0.5 * z[3]
        update_row(mean[k], cov[k], z, std_position, min_size)
        if cut[0] and cut[2]:
            mean[k, 6] = 0.0
        if cut[1] and cut[3]:
            mean[k, 7] = 0.0
        hits[k] += 1
        frames_since_seen[k] = 0
        confidence = np.float64(detection_score[d])
        score[k] = confidence
        for j in range(history - 1):
            scores[k, j] = scores[k, j + 1]
        scores[k, history - 1] = confidence
        score_count[k] = min(score_count[k] + 1, history)
        visible_fraction[k] = detection_visible[d]
        detection_index[k] = d
        if state[k] == TRACK_LOST or (state[k] == TRACK_TENTATIVE and hits[k] >= min_hits):
            state[k] = TRACK_CONFIRMED
        if valid_hist[d] and detection_score[d] >= high_score:
            for b in range(appearance.shape[1]):
                appearance[k, b] = (
                    momentum * appearance[k, b] + (1.0 - momentum) * histograms[d, b]
                    if has_appearance[k]
                    else histograms[d, b]
                )
            has_appearance[k] = True


def relabel(labels: np.ndarray, indices: np.ndarray, pairs: list[tuple[int, int]]) -> np.ndarray:
    """``(H, W)`` uint16 label image with each listed detection's pixels set to its track id.

    Args:
        labels: ``(H, W)`` uint16 detection labels (detection index + 1, 0 = none).
        indices: ``(D,)`` the ``index`` field of each detection row.
        pairs: ``(track_id, detection_row)`` of the tracks to draw; other pixels become 0.
    """
    # One entry per detection label and a last 0 that every larger (unknown) label clips to.
    lookup = np.zeros(int(np.max(indices, initial=0)) + 3, dtype=np.uint16)
    for track_id, row in pairs:
        lookup[int(indices[row]) + 1] = track_id
    flat, words = label_words(labels)
    out = np.empty_like(flat)
    _look_up(flat, words, lookup, out)
    return out[: labels.size].reshape(labels.shape)


@numba.njit(cache=True, nogil=True)
def _look_up(labels: np.ndarray, words: np.ndarray, lookup: np.ndarray, out: np.ndarray) -> None:
    """``out = lookup[labels]``, labels beyond the table taking its last entry (``np.take``
    with ``mode="clip"``); ``words`` are the labels four at a time. A word of four equal
    labels (background, or inside a person: most of them) is looked up and written at once."""
    last = len(lookup) - 1
    out_words = out.view(np.uint64)
    lanes = np.uint64(0x0001000100010001)  # a 16-bit value times this repeats it 4 times
    for w in range(len(words)):
        word = words[w]
        first = np.int64(word & np.uint64(0xFFFF))
        if word == np.uint64(first) * lanes:
            out_words[w] = np.uint64(lookup[min(first, last)]) * lanes
            continue
        for k in range(4 * w, 4 * w + 4):
            out[k] = lookup[min(labels[k], last)]


@dataclass
class _SortTrack:
    track_id: int
    mean: np.ndarray
    cov: np.ndarray
    hits: int = 0
    hit_streak: int = 0
    age: int = 1
    frames_since_seen: int = 0
    score: float = 0.0
    visible_fraction: float = 0.0
    detection_index: int = -1


class SortTracker:
    """IoU-only SORT baseline: Kalman prediction, one Hungarian stage, no appearance.

    Follows Bewley et al. 2016: a track is reported once it has ``min_hits`` consecutive
    matches (or within the first ``min_hits`` frames), and removed after ``max_age`` frames
    without one. Its ``TRACK_DTYPE`` rows use ``TRACK_CONFIRMED`` for reported tracks,
    ``TRACK_TENTATIVE`` for the others and ``TRACK_LOST`` for unmatched ones; pursuit is 0.
    """

    def __init__(self, config: SortConfig | None = None) -> None:
        self.config = config or SortConfig()
        self._kalman = ConstantVelocityKalman(
            self.config.std_weight_position, self.config.std_weight_velocity
        )
        self.reset()

    def reset(self) -> None:
        """Forget every track; ids start again at 1."""
        self._tracks: list[_SortTrack] = []
        self._next_id = 1
        self.frame_count = 0

    def update(
        self,
        detections: np.ndarray,
        labels: np.ndarray | None = None,
        amodal_masks: np.ndarray | None = None,
        image: np.ndarray | None = None,
        odometry: tuple[float, float, float] | None = None,
    ) -> TrackerOutput:
        """Advance one frame; same arguments as ``Tracker.update`` (only boxes are used)."""
        del amodal_masks, image, odometry  # the baseline uses boxes only, by design
        config = self.config
        boxes = _check_detections(detections)
        self.frame_count += 1
        keep = np.flatnonzero(detections["score"] >= config.min_score)
        if self._tracks:
            mean, cov = self._kalman.predict(
                np.array([t.mean for t in self._tracks]), np.array([t.cov for t in self._tracks])
            )
            for track, m, c in zip(self._tracks, mean, cov, strict=True):
                track.mean, track.cov = m, c
                track.age += 1
        predicted = cxcywh_to_xyxy(np.array([t.mean[:4] for t in self._tracks]))
        iou = iou_matrix(predicted, boxes[keep])
        matches, _, new_rows = assign(np.where(iou >= config.iou_threshold, 1.0 - iou, INFEASIBLE))
        matched = {a: keep[b] for a, b in matches}
        if matched:
            order = sorted(matched)
            mean, cov = self._kalman.update(
                np.array([self._tracks[a].mean for a in order]),
                np.array([self._tracks[a].cov for a in order]),
                xyxy_to_cxcywh(boxes[[matched[a] for a in order]]),
            )
            for a, m, c in zip(order, mean, cov, strict=True):
                track, row = self._tracks[a], matched[a]
                track.mean, track.cov = m, c
                track.hits += 1
                track.hit_streak += 1
                track.frames_since_seen = 0
                track.score = float(detections["score"][row])
                track.visible_fraction = float(detections["visible_fraction"][row])
                track.detection_index = int(row)
        for a, track in enumerate(self._tracks):
            if a not in matched:
                track.frames_since_seen += 1
                track.hit_streak = 0
                track.detection_index = -1
        for row in keep[new_rows]:
            mean, cov = self._kalman.initiate(xyxy_to_cxcywh(boxes[row]))
            self._tracks.append(
                _SortTrack(
                    self._next_id,
                    mean[0],
                    cov[0],
                    score=float(detections["score"][row]),
                    visible_fraction=float(detections["visible_fraction"][row]),
                    detection_index=int(row),
                )
            )
            self._next_id += 1
        self._tracks = [t for t in self._tracks if t.frames_since_seen <= config.max_age]
        table = np.zeros(len(self._tracks), dtype=TRACK_DTYPE)
        if self._tracks:
            box_out = cxcywh_to_xyxy(np.array([t.mean[:4] for t in self._tracks]))
            for k, name in enumerate(("x_min", "y_min", "x_max", "y_max")):
                table[name] = box_out[:, k]
            table["track_id"] = [t.track_id for t in self._tracks]
            table["score"] = [t.score for t in self._tracks]
            table["visible_fraction"] = [t.visible_fraction for t in self._tracks]
            reported = [
                t.frames_since_seen == 0
                and (t.hit_streak >= config.min_hits or self.frame_count <= config.min_hits)
                for t in self._tracks
            ]
            table["state"] = [
                TRACK_LOST if t.frames_since_seen else TRACK_CONFIRMED if r else TRACK_TENTATIVE
                for t, r in zip(self._tracks, reported, strict=True)
            ]
            table["age"] = [t.age for t in self._tracks]
            table["frames_since_seen"] = [t.frames_since_seen for t in self._tracks]
            table["detection_index"] = [t.detection_index for t in self._tracks]
        labels_out = None
        if labels is not None:
            pairs = [
                (int(row["track_id"]), int(row["detection_index"]))
                for row in table
                if row["state"] == TRACK_CONFIRMED
            ]
            labels_out = relabel(labels, detections["index"], pairs)
        return TrackerOutput(table, labels_out)
