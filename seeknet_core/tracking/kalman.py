"""Constant-velocity Kalman filter on image boxes, vectorised over many tracks.

The state of one track is ``(cx, cy, w, h, vcx, vcy, vw, vh)``: box centre, width and height in
pixels and their rates in pixels per frame. The measurement is ``(cx, cy, w, h)``. The process
and measurement noise scale with the box size, as in DeepSORT (Wojke et al. 2017), so that
near (large) and far (small) people get the same relative uncertainty.
Every function takes a batch: means ``(N, 8)`` and covariances ``(N, 8, 8)``, so one call
predicts or corrects all tracks of a frame.
"""

from __future__ import annotations

from dataclasses import dataclass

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


def _motion_matrix(dt: float) -> np.ndarray:
    """The ``(8, 8)`` constant-velocity transition over ``dt`` frames."""
    motion = np.eye(STATE_DIM)
    motion[np.arange(4), np.arange(4, 8)] = dt
    return motion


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
            ``(mean (N, 8), covariance (N, 8, 8))``.
        """
        z = np.asarray(measurements, dtype=np.float64).reshape(-1, 4)
        mean = np.concatenate([z, np.zeros_like(z)], axis=1)
        size = self._sizes(z[:, 2:])
        # Velocity starts unknown: ten times its per-frame noise, as in DeepSORT.
        std = np.concatenate(
            [2.0 * self.std_weight_position * size, 10.0 * self.std_weight_velocity * size],
            axis=1,
        )
        cov = np.zeros((len(z), STATE_DIM, STATE_DIM))
        idx = np.arange(STATE_DIM)
        cov[:, idx, idx] = std**2
        return mean, cov

    def predict(
        self, mean: np.ndarray, cov: np.ndarray, dt: float = 1.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Propagate ``(N, 8)`` means and ``(N, 8, 8)`` covariances by ``dt`` frames."""
        if len(mean) == 0:
            return mean.copy(), cov.copy()
        motion = _motion_matrix(dt)
        size = self._sizes(mean[:, 2:4])
        std = np.concatenate(
            [self.std_weight_position * size, self.std_weight_velocity * size], axis=1
        )
        new_mean = mean @ motion.T
        new_cov = motion @ cov @ motion.T
        idx = np.arange(STATE_DIM)
        new_cov[:, idx, idx] += dt * std**2
        return new_mean, new_cov

    def update(
        self, mean: np.ndarray, cov: np.ndarray, measurements: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Correct ``(N, 8)`` means and ``(N, 8, 8)`` covariances with ``(N, 4)`` boxes.

        Returns:
            The posterior ``(mean (N, 8), covariance (N, 8, 8))``.
        """
        if len(mean) == 0:
            return mean.copy(), cov.copy()
        z = np.asarray(measurements, dtype=np.float64).reshape(-1, 4)
        size = self._sizes(mean[:, 2:4])
        measurement_var = (self.std_weight_position * size) ** 2
        # H = [I 0]: the projected mean is the first four states, S = P[:4, :4] + R.
        innovation_cov = cov[:, :4, :4].copy()
        idx = np.arange(MEASUREMENT_DIM)
        innovation_cov[:, idx, idx] += measurement_var
        cross = cov[:, :, :4]  # P H^T, (N, 8, 4)
        # K = P H^T S^-1, solved as S K^T = (P H^T)^T since S is symmetric.
        gain = np.linalg.solve(innovation_cov, cross.transpose(0, 2, 1)).transpose(0, 2, 1)
        residual = z - mean[:, :4]
        new_mean = mean + np.einsum("nij,nj->ni", gain, residual)
        new_cov = cov - gain @ innovation_cov @ gain.transpose(0, 2, 1)
        return new_mean, 0.5 * (new_cov + new_cov.transpose(0, 2, 1))
