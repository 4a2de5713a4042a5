"""Constant-velocity Kalman filter on image boxes, vectorised over many tracks.

The state of one track is ``(cx, cy, w, h, vcx, vcy, vw, vh)``: box centre, width and height in
pixels and their rates in pixels per frame. The measurement is ``(cx, cy, w, h)``. The process
and measurement noise scale with the box size, as in DeepSORT (Wojke et al. 2017), so that
near (large) and far (small) people get the same relative uncertainty.

The motion model moves each coordinate by its own rate only, the measurement observes each
coordinate alone, and the noise is diagonal. Starting from DeepSORT's diagonal covariance, the
8x8 covariance therefore stays block-diagonal for ever: four independent 2x2 blocks, one per
coordinate, ``[[var(x), cov(x, v)], [cov(x, v), var(v)]]``. The filter keeps only those
three numbers per coordinate, as a ``(N, 3, 4)`` array (rows: position variance, position-rate
covariance, rate variance; columns: cx, cy, w, h), and runs the textbook Kalman equations on
them elementwise: the same posterior as the 8x8 matrix form (``full_covariance`` expands it),
without batched matrix products and solves. Every function takes a batch: means ``(N, 8)`` and
covariances ``(N, 3, 4)``, so one call predicts or corrects all tracks of a frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

STATE_DIM, MEASUREMENT_DIM = 8, 4


def xyxy_to_cxcywh(boxes: np.ndarray) -> np.ndarray:
    """``(N, 4)`` boxes ``(x_min, y_min, x_max, y_max)`` to ``(cx, cy, w, h)``, pixels."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    out = np.empty_like(boxes)
    out[:, 2:] = boxes[:, 2:] - boxes[:, :2]
    out[:, :2] = boxes[:, :2] + 0.5 * out[:, 2:]
    return out


def cxcywh_to_xyxy(boxes: np.ndarray) -> np.ndarray:
    """``(N, 4)`` boxes ``(cx, cy, w, h)`` to ``(x_min, y_min, x_max, y_max)``, pixels."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    half = 0.5 * boxes[:, 2:]
    return np.concatenate([boxes[:, :2] - half, boxes[:, :2] + half], axis=1)


def full_covariance(cov: np.ndarray) -> np.ndarray:
    """The ``(N, 8, 8)`` state covariances of ``(N, 3, 4)`` per-coordinate blocks."""
    cov = np.asarray(cov, dtype=np.float64).reshape(-1, 3, MEASUREMENT_DIM)
    out = np.zeros((len(cov), STATE_DIM, STATE_DIM))
    position, rate = np.arange(MEASUREMENT_DIM), np.arange(MEASUREMENT_DIM, STATE_DIM)
    out[:, position, position] = cov[:, 0]
    out[:, position, rate] = out[:, rate, position] = cov[:, 1]
    out[:, rate, rate] = cov[:, 2]
    return out


@dataclass(frozen=True)
class ConstantVelocityKalman:
    """Kalman filter with a constant-velocity motion model on ``(cx, cy, w, h)``.

    Args:
        std_weight_position: standard deviation of position noise as a fraction of the box
            size per frame (DeepSORT's reference implementation uses 1/20).
        std_weight_velocity: standard deviation of velocity noise as a fraction of the box size
            per frame (DeepSORT uses 1/160).
        min_size: smallest box side in pixels used to scale the noise, so that degenerate
            boxes keep a positive-definite covariance.
    """

    std_weight_position: float = 1.0 / 20.0
    std_weight_velocity: float = 1.0 / 160.0
    min_size: float = 2.0

    def _sizes(self, wh: np.ndarray) -> np.ndarray:
        """``(N, 2)`` widths and heights -> ``(N, 4)`` scale per measured coordinate."""
        wh = np.maximum(wh, self.min_size)
        return np.concatenate([wh, wh], axis=1)

    def initiate(self, measurements: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Start tracks at boxes ``(N, 4)`` ``(cx, cy, w, h)`` with zero velocity.

        Returns:
            ``(mean (N, 8), covariance (N, 3, 4))``.
        """
        z = np.asarray(measurements, dtype=np.float64).reshape(-1, 4)
        mean = np.concatenate([z, np.zeros_like(z)], axis=1)
        size = self._sizes(z[:, 2:])
        # Velocity starts unknown: ten times its per-frame noise, as in DeepSORT.
        cov = np.zeros((len(z), 3, MEASUREMENT_DIM))
        cov[:, 0] = (2.0 * self.std_weight_position * size) ** 2
        cov[:, 2] = (10.0 * self.std_weight_velocity * size) ** 2
        return mean, cov

    def predict(
        self, mean: np.ndarray, cov: np.ndarray, dt: float = 1.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Propagate ``(N, 8)`` means and ``(N, 3, 4)`` covariances by ``dt`` frames.

        Per coordinate, ``F = [[1, dt], [0, 1]]`` and ``Q = dt * diag(q_x, q_v)``:
        ``P' = F P F^T + Q``.
        """
        if len(mean) == 0:
            return mean.copy(), cov.copy()
        mean, cov = _contiguous(mean), _contiguous(cov)
        return _predict_kernel(
            mean, cov, dt, self.std_weight_position, self.std_weight_velocity, self.min_size
        )

    def update(
        self, mean: np.ndarray, cov: np.ndarray, measurements: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Correct ``(N, 8)`` means and ``(N, 3, 4)`` covariances with ``(N, 4)`` boxes.

        Per coordinate, ``H = [1, 0]``: innovation variance ``s = var(x) + r``, gain
        ``K = (var(x), cov(x, v)) / s``, ``P' = P - K s K^T``.

        Returns:
            The posterior ``(mean (N, 8), covariance (N, 3, 4))``.
        """
        if len(mean) == 0:
            return mean.copy(), cov.copy()
        z = _contiguous(measurements).reshape(-1, 4)
        mean, cov = _contiguous(mean), _contiguous(cov)
        return _update_kernel(mean, cov, z, self.std_weight_position, self.min_size)


def _contiguous(array: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(array, dtype=np.float64)


# Compiled: the equations are a dozen operations per coordinate, and the tracker runs them
# every frame on a few dozen tracks, where numpy's per-call cost would dominate.
@numba.njit(cache=True, nogil=True)
def _predict_kernel(mean, cov, dt, std_position, std_velocity, min_size):
    new_mean = mean.copy()
    new_cov = cov.copy()
    for n in range(len(mean)):
        predict_row(new_mean[n], new_cov[n], dt, std_position, std_velocity, min_size)
    return new_mean, new_cov


@numba.njit(cache=True, nogil=True)
def predict_row(mean, cov, dt, std_position, std_velocity, min_size):
    """``ConstantVelocityKalman.predict`` of one track in place: ``mean`` (8,), ``cov``
    (3, 4); compiled code (the tracker's) calls it directly."""
    for k in range(MEASUREMENT_DIM):
        # The noise scales with the prior width or height (w, h, w, h): k = 2, 3 overwrite
        # them only after reading them.
        size = max(mean[2 + k % 2], min_size)
        var_x, cov_xv, var_v = cov[0, k], cov[1, k], cov[2, k]
        mean[k] += dt * mean[4 + k]
        cov[0, k] = var_x + dt * (2.0 * cov_xv + dt * var_v) + dt * ((std_position * size) ** 2)
        cov[1, k] = cov_xv + dt * var_v
        cov[2, k] = var_v + dt * ((std_velocity * size) ** 2)


@numba.njit(cache=True, nogil=True)
def _update_kernel(mean, cov, z, std_position, min_size):
    new_mean = mean.copy()
    new_cov = cov.copy()
    for n in range(len(mean)):
        update_row(new_mean[n], new_cov[n], z[n], std_position, min_size)
    return new_mean, new_cov


@numba.njit(cache=True, nogil=True)
def update_row(mean, cov, z, std_position, min_size):
    """``ConstantVelocityKalman.update`` of one track in place: ``mean`` (8,), ``cov`` (3, 4),
    measurement ``z`` (4,); compiled code (the tracker's) calls it directly."""
    for k in range(MEASUREMENT_DIM):
        # The noise scales with the prior width or height (w, h, w, h): k = 2, 3 overwrite
        # them only after reading them.
        size = max(mean[2 + k % 2], min_size)
        var_x, cov_xv, var_v = cov[0, k], cov[1, k], cov[2, k]
        innovation = var_x + (std_position * size) ** 2
        gain_x, gain_v = var_x / innovation, cov_xv / innovation
        residual = z[k] - mean[k]
        mean[k] += gain_x * residual
        mean[4 + k] += gain_v * residual
        cov[0, k] = var_x - gain_x * var_x
        cov[1, k] = cov_xv - gain_x * cov_xv
        cov[2, k] = var_v - gain_v * cov_xv
