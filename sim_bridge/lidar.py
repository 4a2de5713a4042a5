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

import numba
import numpy as np

from sim_bridge.config import LidarConfig
from sim_bridge.geometry import as_complex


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
    inside that interval are intersected with it, and the nearest hit per beam is kept. The
    work is proportional to primitives + beams x depth complexity rather than beams x
    primitives. Geometry is handled in each sensor's frame as complex numbers ``x + iy``
    (multiplying by ``exp(-i heading)``), so a rotation, a difference or a bearing is one numpy
    call. A beam inside a segment's interval crosses it (the segment subtends that bearing), so
    its range is ``cross(start, edge) / cross(beam, edge)``; a beam inside a circle's interval
    enters it at ``along - sqrt(r^2 - perp^2)``. Segments farther than ``range_max`` are culled
    first when there are many (occupancy-map worlds).

    Args:
        config: the sensor.
        seg_start: (S, 2) the static segment starts, metres.
        seg_end: (S, 2) the static segment ends, metres.
    """

    def __init__(self, config: LidarConfig, seg_start: np.ndarray, seg_end: np.ndarray) -> None:
        self.config = config
        self._seg_start = np.asarray(seg_start, dtype=float).reshape(-1, 2)
        self._seg_end = np.asarray(seg_end, dtype=float).reshape(-1, 2)
        self._ends = as_complex(np.concatenate([self._seg_start, self._seg_end]))  # (2S,)
        self.angle_min, _, increment = scan_angles(config)
        self.offsets = beam_offsets(config)
        self._inv_step = 1.0 / increment if increment > 0.0 else 1.0
        # Beam directions (cos, sin) in the sensor frame.
        self._units = np.stack([np.cos(self.offsets), np.sin(self.offsets)], axis=1)
        self._layouts: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def cast(
        self,
        origins: np.ndarray,
        headings: np.ndarray,
        circle_centers: np.ndarray,
        circle_radii: np.ndarray,
        circle_exclude: np.ndarray | None = None,
    ) -> np.ndarray:
        """Noise-free ranges against the static segments and the given circles.

        Args:
            origins: (R, 2) sensor positions, metres.
            headings: (R,) sensor headings, radians.
            circle_centers: (C, 2) circle centres; circle_radii: (C,) radii.
            circle_exclude: optional (R, C) bool, circles a sensor ignores (its own robot).

        Returns:
            (R, B) float64 ranges in [0, range_max].
        """
        config = self.config
        beams = config.beams
        n_sensors = len(origins)
        ends = self._ends
        if len(ends) > 128:
            near = _segments_within(origins, self._seg_start, self._seg_end, config.range_max)
            ends = ends[np.concatenate([near, near])]
        n_seg, n_circ = len(ends) // 2, len(circle_radii)
        origin = as_complex(origins)[:, None]
        to_sensor = np.exp(-1j * np.asarray(headings, dtype=float))[:, None]
        points = np.concatenate([ends, as_complex(circle_centers)])
        rel = (points[None, :] - origin) * to_sensor  # (R, 2S + C) in each sensor's frame
        bearing = np.arctan2(rel.imag, rel.real)
        rel_a, rel_c = rel[:, :n_seg], rel[:, 2 * n_seg :]
        edge = rel[:, n_seg : 2 * n_seg] - rel_a
        # Segments: the shorter arc between the bearings of the two ends.
        sweep = _wrap(bearing[:, n_seg : 2 * n_seg] - bearing[:, :n_seg])
        seg_low = bearing[:, :n_seg] + np.minimum(sweep, 0.0)
        # Circles: centre bearing +- asin(radius / distance); a sensor inside one sees out.
        dist = np.abs(rel_c)
        with np.errstate(divide="ignore"):
            half = np.arcsin(np.minimum(circle_radii / dist, 1.0))
        circ_width = 2.0 * half
        blind = dist <= circle_radii
        if circle_exclude is not None:
            blind |= circle_exclude
        circ_width[blind] = -1.0
        circ_low = bearing[:, 2 * n_seg :] - half

        # One row per (sensor, primitive): interval start, width and a 3-number payload:
        # cross(start, edge), edge x, edge y for segments; centre x, centre y, r^2 for circles.
        n_rows = n_sensors * (n_seg + n_circ)
        rows = np.empty((n_rows, 5))
        seg_rows = rows[: n_sensors * n_seg]
        circ_rows = rows[n_sensors * n_seg :]
        seg_rows[:, 0] = seg_low.ravel()
        seg_rows[:, 1] = np.abs(sweep).ravel()
        seg_rows[:, 2] = (np.conj(rel_a) * edge).imag.ravel()
        seg_rows[:, 3] = edge.real.ravel()
        seg_rows[:, 4] = edge.imag.ravel()
        circ_rows[:, 0] = circ_low.ravel()
        circ_rows[:, 1] = circ_width.ravel()
        circ_rows[:, 2] = rel_c.real.ravel()
        circ_rows[:, 3] = rel_c.imag.ravel()
        circ_rows[:, 4].reshape(n_sensors, n_circ)[:] = circle_radii**2
        # Intervals: each row as is and shifted by -2 pi (one running past +pi continues at
        # -pi), laid out [segments, segments shifted, circles, circles shifted].
        layout, shift, sensor_base = self._layout(n_sensors, n_seg, n_circ)
        intervals = np.take(rows, layout, axis=0)  # np.take: much faster than rows[layout]
        low = _wrap(intervals[:, 0]) + shift
        width = intervals[:, 1]
        payload = intervals[:, 2:]

        ranges = np.full(n_sensors * beams, float(config.range_max))
        _hit_kernel(
            low,
            width,
            payload,
            sensor_base,
            2 * n_sensors * n_seg,
            self._units,
            self.angle_min,
            self._inv_step,
            ranges,
        )
        return ranges.reshape(n_sensors, beams)

    def _layout(
        self, n_sensors: int, n_seg: int, n_circ: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Interval layout of ``cast``: row index, angle shift and sensor's first flat beam."""
        key = (n_sensors, n_seg, n_circ)
        if key not in self._layouts:
            beams = self.config.beams
            seg = np.arange(n_sensors * n_seg)
            circ = n_sensors * n_seg + np.arange(n_sensors * n_circ)
            layout = np.concatenate([seg, seg, circ, circ])
            shift = np.concatenate(
                [
                    np.zeros(len(seg)),
                    np.full(len(seg), -2 * np.pi),
                    np.zeros(len(circ)),
                    np.full(len(circ), -2 * np.pi),
                ]
            )
            seg_base = np.repeat(np.arange(n_sensors) * beams, n_seg)
            circ_base = np.repeat(np.arange(n_sensors) * beams, n_circ)
            base = np.concatenate([seg_base, seg_base, circ_base, circ_base])
            self._layouts[key] = (layout, shift, base)
        return self._layouts[key]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _hit_kernel(low, width, payload, sensor_base, n_seg_rows, units, angle_min, inv_step, ranges):
    """Intersect every beam inside each interval with its primitive; keep the nearest hit.

    Row ``i`` of ``low`` / ``width`` (radians) / ``payload`` (3 numbers, see ``cast``) is one
    primitive seen from the sensor whose first beam is ``sensor_base[i]`` in the flat
    ``ranges`` (R * B, filled with range_max, updated in place); the first ``n_seg_rows`` rows
    are segments, the rest circles. ``units``: (B, 2) beam directions in the sensor frame.
    Beam ``b`` lies inside an interval when ``first <= b <= last`` (a 1e-9 beam tolerance on
    both ends); a minimum that meets NaN is NaN, as ``np.minimum``.
    """
    last_beam = units.shape[0] - 1.0
    for i in range(low.shape[0]):
        if width[i] < 0.0:  # hidden: the sensor is inside it, or it is excluded
            continue
        start = (low[i] - angle_min) * inv_step
        first = max(math.ceil(start - 1e-9), 0.0)
        last = min(math.floor(start + width[i] * inv_step + 1e-9), last_beam)
        q0, q1, q2 = payload[i, 0], payload[i, 1], payload[i, 2]
        base = sensor_base[i]
        for b in range(int(first), int(last) + 1):
            d0, d1 = units[b, 0], units[b, 1]
            if i < n_seg_rows:  # beam x edge crossing: cross(start, edge) / cross(beam, edge)
                hit = q0 / (d0 * q2 - d1 * q1)
                if not hit > 0.0:
                    hit = np.inf  # degenerate (edge-on) segment
            else:  # entry into the circle: along - sqrt(r^2 - perp^2)
                along = d0 * q0 + d1 * q1
                perp = d0 * q1 - d1 * q0
                inside = q2 - perp * perp
                if inside < 0.0:
                    inside = 0.0
                hit = along - math.sqrt(inside)
            current = ranges[base + b]
            if hit < current or hit != hit:
                ranges[base + b] = hit


def _wrap(angles: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return np.mod(angles + np.pi, 2.0 * np.pi) - np.pi


def _segments_within(
    origins: np.ndarray, seg_start: np.ndarray, seg_end: np.ndarray, range_max: float
) -> np.ndarray:
    """(S,) bool: segments whose nearest point is within ``range_max`` of any origin."""
    edge = seg_end - seg_start
    length_sq = np.maximum((edge**2).sum(axis=1), 1e-12)
    rel = origins[:, None, :] - seg_start[None, :, :]
    u = np.clip((rel * edge[None]).sum(axis=2) / length_sq, 0.0, 1.0)
    nearest = rel - u[..., None] * edge[None]
    return ((nearest**2).sum(axis=2) <= range_max**2).any(axis=0)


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
