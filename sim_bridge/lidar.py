"""Planar 2D LiDAR: all beams of all robots cast in one vectorised pass.

Beams follow ROS ``sensor_msgs/LaserScan`` conventions: beam ``i`` points at
``angle_min + i * angle_increment`` radians from the robot heading (counter-clockwise
positive), ``angle_min = -fov / 2``. For a full circle (fov = 2 pi) the beams are spaced
``2 pi / beams`` so that the first and last beam do not coincide; otherwise they span
``[-fov / 2, +fov / 2]`` inclusive.

Reported ranges: the distance to the first wall, obstacle, person or other robot;
``range_max`` when nothing is hit within range; ``inf`` for a dropped beam (no echo); hits
closer than ``range_min`` read ``range_min``. Noise is Gaussian on hits only.
"""

from __future__ import annotations

import math

import numpy as np

from sim_bridge.config import LidarConfig
from sim_bridge.geometry import ray_circle_hits, ray_segment_hits


def scan_angles(config: LidarConfig) -> tuple[float, float, float]:
    """``(angle_min, angle_max, angle_increment)`` in radians, as LaserScan wants them."""
    angle_min = -0.5 * config.fov
    if config.beams == 1:
        return 0.0, 0.0, 0.0
    if math.isclose(config.fov, 2.0 * math.pi):
        increment = config.fov / config.beams
    else:
        increment = config.fov / (config.beams - 1)
    return angle_min, angle_min + increment * (config.beams - 1), increment


def beam_offsets(config: LidarConfig) -> np.ndarray:
    """(beams,) beam angles relative to the robot heading, radians."""
    angle_min, _, increment = scan_angles(config)
    return angle_min + increment * np.arange(config.beams)


def cast(
    origins: np.ndarray,
    headings: np.ndarray,
    config: LidarConfig,
    seg_start: np.ndarray,
    seg_end: np.ndarray,
    circle_centers: np.ndarray,
    circle_radii: np.ndarray,
    circle_exclude: np.ndarray | None = None,
) -> np.ndarray:
    """Noise-free ranges of every beam of every sensor.

    Each segment or circle subtends an angular interval seen from a sensor; only the beams
    inside that interval are tested against it (exactly, with ``geometry.ray_*_hits``), and the
    nearest hit per beam is kept. The work is proportional to (primitives + beams x depth
    complexity) rather than beams x primitives, all in flat numpy arrays. Segments farther than
    ``range_max`` are culled first when there are many (occupancy-map worlds).

    Args:
        origins: (R, 2) sensor positions, metres.
        headings: (R,) sensor headings, radians.
        config: beams, field of view and range_max of the sensor.
        seg_start: (S, 2) segment starts; seg_end: (S, 2) segment ends.
        circle_centers: (C, 2) circle centres; circle_radii: (C,) radii.
        circle_exclude: optional (R, C) bool, circles a sensor ignores (its own robot).

    Returns:
        (R, B) float64 ranges in [0, range_max].
    """
    n_sensors, beams = len(origins), config.beams
    angle_min, _, increment = scan_angles(config)
    angles = headings[:, None] + beam_offsets(config)[None, :]
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=-1).reshape(-1, 2)
    if len(seg_start) > 64:
        seg_start, seg_end = _segments_within(origins, seg_start, seg_end, config.range_max)
    n_seg = len(seg_start)
    # Angular interval of each segment: the shorter arc between the bearings of its ends.
    ends = np.concatenate([seg_start, seg_end])[None, :, :] - origins[:, None, :]  # (R, 2S, 2)
    bearings = np.arctan2(ends[..., 1], ends[..., 0]) - headings[:, None]
    sweep = _wrap(bearings[:, n_seg:] - bearings[:, :n_seg])
    seg_low = bearings[:, :n_seg] + np.minimum(sweep, 0.0)
    # Angular interval of each circle: centre bearing +- asin(radius / distance).
    rel_c = circle_centers[None, :, :] - origins[:, None, :]  # (R, C, 2)
    dist = np.hypot(rel_c[..., 0], rel_c[..., 1])
    half = np.arcsin(np.minimum(circle_radii[None, :] / np.maximum(dist, 1e-12), 1.0))
    circ_width = 2.0 * half
    blind = dist <= circle_radii[None, :]  # inside it: the sensor sees out of it
    if circle_exclude is not None:
        blind |= circle_exclude
    circ_width[blind] = -1.0
    circ_low = np.arctan2(rel_c[..., 1], rel_c[..., 0]) - headings[:, None] - half

    first_s, count_s = _beam_spans(seg_low, np.abs(sweep), angle_min, increment, beams)
    first_c, count_c = _beam_spans(circ_low, circ_width, angle_min, increment, beams)
    counts = np.concatenate([count_s, count_c])
    owner = np.repeat(np.arange(len(counts)), counts)
    beam = np.concatenate([first_s, first_c])[owner] + (
        np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)
    )
    n_seg_pairs = int(count_s.sum())
    # Owners are laid out (sensor, shift, primitive) within each block; see _beam_spans.
    sensor_s, prim_s = np.divmod(owner[:n_seg_pairs], 2 * n_seg)
    prim_s %= max(n_seg, 1)
    sensor_c, prim_c = np.divmod(owner[n_seg_pairs:] - len(count_s), 2 * len(circle_radii))
    prim_c %= max(len(circle_radii), 1)
    flat = np.concatenate([sensor_s, sensor_c]) * beams + beam
    hits = np.empty(len(flat))
    hits[:n_seg_pairs] = ray_segment_hits(
        ends[sensor_s, prim_s], directions[flat[:n_seg_pairs]], (seg_end - seg_start)[prim_s]
    )
    hits[n_seg_pairs:] = ray_circle_hits(
        rel_c[sensor_c, prim_c], directions[flat[n_seg_pairs:]], circle_radii[prim_c]
    )
    ranges = np.full(n_sensors * beams, float(config.range_max))
    np.minimum.at(ranges, flat, hits)
    return ranges.reshape(n_sensors, beams)


def _wrap(angles: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return np.mod(angles + np.pi, 2.0 * np.pi) - np.pi


def _beam_spans(
    low: np.ndarray, width: np.ndarray, angle_min: float, increment: float, beams: int
) -> tuple[np.ndarray, np.ndarray]:
    """First beam index and beam count of every angular interval [low, low + width].

    An interval that runs past +pi continues at -pi, so each interval is tried as is and
    shifted by -2 pi; the two pieces never overlap.

    Args:
        low: (R, M) interval starts relative to each sensor heading, radians (any range).
        width: (R, M) interval widths in [0, pi]; negative means no interval.
        angle_min, increment: the beam layout (``scan_angles``).
        beams: number of beams.

    Returns:
        ``(first, count)``, flat (R * 2 * M,) int arrays laid out (sensor, shift, interval).
    """
    low = _wrap(low)[:, None, :] + np.array([0.0, -2.0 * np.pi])[None, :, None]  # (R, 2, M)
    high = low + width[:, None, :]
    step = increment if increment > 0.0 else 1.0
    eps = 1e-9
    first = np.maximum(np.ceil((low - angle_min - eps) / step), 0.0).astype(np.int64).ravel()
    last = np.minimum(np.floor((high - angle_min + eps) / step), beams - 1.0)
    count = np.maximum(last.astype(np.int64).ravel() - first + 1, 0)
    count[np.repeat(width[:, None, :] < 0.0, 2, axis=1).ravel()] = 0
    return first, count


def _segments_within(
    origins: np.ndarray, seg_start: np.ndarray, seg_end: np.ndarray, range_max: float
) -> tuple[np.ndarray, np.ndarray]:
    """Segments whose nearest point is within ``range_max`` of any origin."""
    edge = seg_end - seg_start
    length_sq = np.maximum((edge**2).sum(axis=1), 1e-12)
    rel = origins[:, None, :] - seg_start[None, :, :]
    u = np.clip((rel * edge[None]).sum(axis=2) / length_sq, 0.0, 1.0)
    nearest = rel - u[..., None] * edge[None]
    near = ((nearest**2).sum(axis=2) <= range_max**2).any(axis=0)
    return seg_start[near], seg_end[near]


def corrupt(ranges: np.ndarray, config: LidarConfig, rng: np.random.Generator) -> np.ndarray:
    """Apply range limits, Gaussian noise on hits and dropout to noise-free ranges.

    Args:
        ranges: (..., B) noise-free ranges from ``cast``, metres.
        config: the sensor (range_min, range_max, noise_std, dropout).
        rng: the world's generator; not drawn from when noise and dropout are zero.

    Returns:
        float32 array of the same shape: hits in [range_min, range_max), misses exactly
        ``range_max``, dropped beams ``inf``.
    """
    out = ranges.astype(np.float32)
    if config.noise_std > 0.0:
        hit = out < config.range_max
        noisy = out + rng.normal(0.0, config.noise_std, size=out.shape).astype(np.float32)
        below_max = np.nextafter(np.float32(config.range_max), np.float32(0.0))
        out = np.where(hit, np.clip(noisy, np.float32(config.range_min), below_max), out)
    np.maximum(out, np.float32(config.range_min), out=out)
    if config.dropout > 0.0:
        out[rng.random(out.shape) < config.dropout] = np.inf
    return out
