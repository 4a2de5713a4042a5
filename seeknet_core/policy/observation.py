"""Policy observations from sensor data, shared by the training environment and the ROS node.

The simulator (camera ground truth or perception on rendered frames) and the node (tracks and
their masks from DDS) both push per-frame masks keyed by a person or track id, LiDAR scans and
the robot state into an :class:`ObservationHistory`; it returns the ``masks`` / ``scans`` /
``state`` dict of :meth:`seeknet_core.policy.network.PolicyConfig.observation_space`.
"""

from __future__ import annotations

import functools
import math
from collections import deque

import cv2
import numpy as np

from seeknet_core.errors import UserError
from seeknet_core.policy.network import PolicyConfig

# Fraction of a policy pixel a mask must cover to count (INTER_AREA averages the source pixels).
MASK_COVER = 0.25


def resize_mask(mask: np.ndarray, size: int) -> np.ndarray:
    """``(H, W)`` bool mask of the whole image -> ``(size, size)`` uint8 in {0, 1}.

    Area interpolation, then a pixel is set where at least ``MASK_COVER`` of it was covered, so
    thin limbs of a far person survive downscaling.
    """
    if mask.ndim != 2:
        raise UserError(f"mask must be (H, W), got shape {mask.shape}")
    area = cv2.resize(mask.astype(np.float32), (size, size), interpolation=cv2.INTER_AREA)
    return (area >= MASK_COVER).astype(np.uint8)


def downsample_scan(ranges: np.ndarray, beams: int, range_max: float) -> np.ndarray:
    """``(B,)`` ranges in metres -> ``(beams,)`` float32 in [0, 1] (range / range_max).

    Groups of consecutive beams are min-pooled (the nearest return of a group is kept, so
    thin obstacles are not lost). ``+inf`` (no echo, REP-117) reads as ``range_max``; ``-inf``
    (an object closer than the sensor's minimum range), negative ranges and NaN read as 0,
    an obstacle at the sensor (the node's safety layer stops on NaN first).
    """
    ranges = np.asarray(ranges, dtype=np.float32)
    if ranges.ndim != 1 or ranges.size < beams:
        raise UserError(f"scan must have at least {beams} beams, got shape {ranges.shape}")
    clean = np.where(np.isnan(ranges), 0.0, np.clip(ranges, 0.0, range_max))
    pooled = np.minimum.reduceat(clean, _pool_starts(ranges.size, beams))
    return (pooled / range_max).astype(np.float32)


def crop_to_field_of_view(
    ranges: np.ndarray, angle_min: float, angle_increment: float, fov: float
) -> np.ndarray:
    """The beams of a scan within ``fov / 2`` of the heading.

    The policy's scan input is the simulator LiDAR's field (180 degrees) min-pooled into
    ``scan_beams`` bins; a wider scan (a 270-degree LiDAR) pooled whole would put every
    obstacle in the wrong bin, so it is cut to that field first. A scan no wider is returned
    unchanged.
    """
    ranges = np.asarray(ranges)
    if angle_increment <= 0.0 or ranges.size < 2:
        return ranges
    angles = angle_min + angle_increment * np.arange(ranges.size)
    inside = np.abs(angles) <= 0.5 * fov + 0.5 * angle_increment
    return ranges if inside.all() else ranges[inside]


@functools.lru_cache(maxsize=16)
def _pool_starts(size: int, beams: int) -> np.ndarray:
    """``(beams,)`` first beam of each min-pooled group of ``size`` beams (read-only)."""
    starts = np.linspace(0, size, beams + 1).astype(np.int64)[:-1]
    starts.flags.writeable = False
    return starts


class _MaskFrame:
    """One frame's camera-resolution masks by id, resized to the policy size on first use.

    Only the masks of targeted people are ever read, so most are never resized. The
    camera-resolution arrays are kept by reference: callers hand over masks they do not
    change afterwards (a rendered frame's masks, perception outputs, message buffers).
    """

    __slots__ = ("_raw", "_resized", "_size")

    def __init__(self, raw: dict[int, tuple[np.ndarray | None, np.ndarray]], size: int) -> None:
        self._raw = raw
        self._resized: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._size = size

    def get(self, person: int) -> tuple[np.ndarray, np.ndarray] | None:
        """``(visible, amodal)`` ``(S, S)`` uint8 masks of ``person``, None if not stored."""
        pair = self._resized.get(person)
        if pair is None and person in self._raw:
            vis, amo = self._raw[person]
            amodal = resize_mask(amo, self._size)
            visible = resize_mask(vis, self._size) if vis is not None else np.zeros_like(amodal)
            pair = self._resized[person] = (visible, amodal)
        return pair


def robot_state(
    velocity: np.ndarray, pose: np.ndarray, goal: np.ndarray, goal_scale: float
) -> np.ndarray:
    """The ``(8,)`` float32 state input ``[v_{t-1}, s_g, s_t]``.

    Args:
        velocity: (v m/s, w rad/s) commanded at t-1.
        pose: (x, y, theta) robot pose in the map, metres and radians.
        goal: (x, y) goal in the map, metres.
        goal_scale: metres that map to 1.0.

    Returns:
        v, w; goal (x, y) in the robot frame / goal_scale; robot (x, y) relative to the goal in
        the map frame / goal_scale; cos and sin of the heading.
    """
    x, y, theta = (float(value) for value in pose)
    dx, dy = float(goal[0]) - x, float(goal[1]) - y
    c, s = math.cos(theta), math.sin(theta)
    goal_robot = (c * dx + s * dy, -s * dx + c * dy)
    state = np.array(
        [
            velocity[0],
            velocity[1],
            goal_robot[0] / goal_scale,
            goal_robot[1] / goal_scale,
            -dx / goal_scale,
            -dy / goal_scale,
            c,
            s,
        ],
        dtype=np.float32,
    )
    return state


class ObservationHistory:
    """The last frames of masks and scans of each robot, turned into policy observations.

    Args:
        config: the policy network config (mask size, history lengths, beams).
        n_robots: number of robots whose histories are kept.
        range_max: LiDAR maximum range, metres (scan normalisation).
    """

    def __init__(self, config: PolicyConfig, n_robots: int, range_max: float) -> None:
        self.config = config
        self.range_max = float(range_max)
        self.n_robots = n_robots
        self.reset()

    def reset(self, robot: int | None = None) -> None:
        """Forget the history of one robot (or of all)."""
        robots = range(self.n_robots) if robot is None else [robot]
        if robot is None:
            self._masks: list[deque] = [deque() for _ in range(self.n_robots)]
            self._scans: list[deque] = [deque() for _ in range(self.n_robots)]
        for index in robots:
            self._masks[index] = deque(maxlen=self.config.mask_history)
            self._scans[index] = deque(maxlen=self.config.scan_frames)

    def push_masks(
        self,
        robot: int,
        visible: dict[int, np.ndarray],
        amodal: dict[int, np.ndarray],
        ids: list[int] | None = None,
    ) -> None:
        """Store one frame's masks: id -> ``(H, W)`` bool at camera resolution.

        Only ``ids`` (the people that may be targeted; all if None) are kept; a mask is resized
        to ``mask_size`` (:func:`resize_mask`) when an observation first targets its person.

        Raises:
            UserError: a kept mask is not ``(H, W)``.
        """
        keep = amodal.keys() if ids is None else [i for i in ids if i in amodal]
        frame = {}
        for person in keep:
            pair = (visible.get(person), amodal[person])
            for mask in pair:
                if mask is not None and mask.ndim != 2:
                    raise UserError(f"person {person}: mask must be (H, W), got {mask.shape}")
            frame[person] = pair
        self._masks[robot].appendleft(_MaskFrame(frame, self.config.mask_size))

    def push_scan(self, robot: int, ranges: np.ndarray) -> None:
        """Store one scan (``(B,)`` metres)."""
        scan = downsample_scan(ranges, self.config.scan_beams, self.range_max)
        history = self._scans[robot]
        history.appendleft(scan)
        while len(history) < self.config.scan_frames:  # a fresh history repeats the first scan
            history.append(scan)

    def masks(self, robot: int, targets: np.ndarray) -> np.ndarray:
        """``(mask_channels, S, S)`` uint8: per frame (newest first), per target slot, the
        visible then the amodal mask; zeros for an empty slot or a frame not yet seen."""
        cfg = self.config
        out = np.zeros((cfg.mask_channels, cfg.mask_size, cfg.mask_size), dtype=np.uint8)
        frames = list(self._masks[robot])
        slots = np.asarray(targets).reshape(-1)[: cfg.targets_per_robot]
        for frame_index, frame in enumerate(frames[: cfg.mask_history]):
            for slot, target in enumerate(slots):
                pair = frame.get(int(target))
                if pair is not None:
                    channel = 2 * (frame_index * cfg.targets_per_robot + slot)
                    out[channel], out[channel + 1] = pair
        return out

    def scans(self, robot: int) -> np.ndarray:
        """``(scan_frames, scan_beams)`` float32, newest first."""
        history = self._scans[robot]
        if not history:
            return np.ones((self.config.scan_frames, self.config.scan_beams), np.float32)
        return np.stack(list(history))

    def observation(
        self, robot: int, targets: np.ndarray, state: np.ndarray
    ) -> dict[str, np.ndarray]:
        """One robot's observation dict (no leading batch axis); ``state`` is the ``(8,)``
        state input (``planning.policy_state``)."""
        return {"masks": self.masks(robot, targets), "scans": self.scans(robot), "state": state}
