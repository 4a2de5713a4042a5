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
from sim_bridge.geometry import as_complex, ray_circle_hits, ray_segment_hits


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


class LidarCaster:
    """Casts every beam of every sensor against segments and circles in one numpy pass.

    Each segment or circle subtends an angular interval seen from a sensor; only the beams
    inside that interval are tested against it (exactly, with ``geometry.ray_*_hits``), and the
    nearest hit per beam is kept. The work is proportional to primitives + beams x depth
    complexity rather than beams x primitives. Geometry is handled as complex numbers
    ``x + iy`` in each sensor's frame (multiplying by ``exp(-i heading)``), so a rotation, a
    difference or a bearing is one numpy call. Segments farther than ``range_max`` are culled
    first when there are many (occupancy-map worlds).
    """

    def __init__(self, config: LidarConfig) -> None:
        self.config = config
        self.angle_min, _, increment = scan_angles(config)
        self.offsets = beam_offsets(config)
        self._units = np.exp(1j * self.offsets)  # (B,) beam directions in the sensor frame
        self._inv_step = 1.0 / increment if increment > 0.0 else 1.0

    def cast(
        self,
        origins: np.ndarray,
        headings: np.ndarray,
        seg_start: np.ndarray,
        seg_end: np.ndarray,
        circle_centers: np.ndarray,
        circle_radii: np.ndarray,
        circle_exclude: np.ndarray | None = None,
    ) -> np.ndarray:
        """Noise-free ranges.

        Args:
            origins: (R, 2) sensor positions, metres.
            headings: (R,) sensor headings, radians.
            seg_start: (S, 2) segment starts; seg_end: (S, 2) segment ends.
            circle_centers: (C, 2) circle centres; circle_radii: (C,) radii.
            circle_exclude: optional (R, C) bool, circles a sensor ignores (its own robot).

        Returns:
            (R, B) float64 ranges in [0, range_max].
        """
        config = self.config
        beams = config.beams
        n_sensors = len(origins)
        if len(seg_start) > 64:
            seg_start, seg_end = _segments_within(origins, seg_start, seg_end, config.range_max)
        n_seg, n_circ = len(seg_start), len(circle_radii)
        origin = as_complex(origins)[:, None]
        to_sensor = np.exp(-1j * np.asarray(headings, dtype=float))[:, None]
        # Segments in each sensor's frame: the shorter arc between the bearings of the ends.
        rel_a = (as_complex(seg_start)[None, :] - origin) * to_sensor  # (R, S)
        edge = (as_complex(seg_end)[None, :] - origin) * to_sensor - rel_a
        bearing_a = np.angle(rel_a)
        sweep = _wrap(np.angle(rel_a + edge) - bearing_a)
        seg_low = bearing_a + np.minimum(sweep, 0.0)
        # Circles: centre bearing +- asin(radius / distance); a sensor inside one sees out.
        rel_c = (as_complex(circle_centers)[None, :] - origin) * to_sensor  # (R, C)
        dist = np.abs(rel_c)
        with np.errstate(divide="ignore"):
            half = np.arcsin(np.minimum(circle_radii / dist, 1.0))
        circ_width = 2.0 * half
        blind = dist <= circle_radii
        if circle_exclude is not None:
            blind |= circle_exclude
        circ_width[blind] = -1.0
        circ_low = np.angle(rel_c) - half

        # Beam spans of all intervals, laid out [segments, segments - 2 pi, circles,
        # circles - 2 pi]: an interval running past +pi continues at -pi.
        low = _wrap(np.concatenate([seg_low.ravel(), circ_low.ravel()]))
        n_seg_int = n_sensors * n_seg
        seg_part, circ_part = low[:n_seg_int], low[n_seg_int:]
        low = np.concatenate(
            [seg_part, seg_part - 2.0 * np.pi, circ_part, circ_part - 2.0 * np.pi]
        )
        seg_w, circ_w = np.abs(sweep).ravel(), circ_width.ravel()
        width = np.concatenate([seg_w, seg_w, circ_w, circ_w])
        start = (low - self.angle_min) * self._inv_step
        first = np.maximum(np.ceil(start - 1e-9), 0.0).astype(np.int64)
        last = np.minimum(np.floor(start + width * self._inv_step + 1e-9), beams - 1.0)
        count = np.maximum(last.astype(np.int64) - first + 1, 0)
        count[width < 0.0] = 0
        owner = np.repeat(np.arange(len(count)), count)
        beam = first[owner] + np.arange(len(owner)) - (np.cumsum(count) - count)[owner]
        n_seg_pairs = int(count[: 2 * n_seg_int].sum())

        ranges = np.full(n_sensors * beams, float(config.range_max))
        if n_seg_pairs:
            k = owner[:n_seg_pairs] % n_seg_int  # index into the (R, S) arrays
            b = beam[:n_seg_pairs]
            hits = ray_segment_hits(rel_a.ravel()[k], self._units[b], edge.ravel()[k])
            np.minimum.at(ranges, (k // n_seg) * beams + b, hits)
        if len(owner) > n_seg_pairs:
            k = (owner[n_seg_pairs:] - 2 * n_seg_int) % (n_sensors * n_circ)
            b = beam[n_seg_pairs:]
            hits = ray_circle_hits(rel_c.ravel()[k], self._units[b], circle_radii[k % n_circ])
            np.minimum.at(ranges, (k // n_circ) * beams + b, hits)
        return ranges.reshape(n_sensors, beams)


def _wrap(angles: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return np.mod(angles + np.pi, 2.0 * np.pi) - np.pi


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
