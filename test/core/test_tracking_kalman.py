"""Constant-velocity Kalman filter on boxes: prediction, correction, batching."""

import numpy as np
import pytest

from seeknet_core.tracking.kalman import (
    ConstantVelocityKalman,
    cxcywh_to_xyxy,
    full_covariance,
    xyxy_to_cxcywh,
)


def test_box_conversions_round_trip():
    boxes = np.array([[10.0, 20.0, 30.0, 80.0], [0.0, 0.0, 1.0, 2.0]])
    centred = xyxy_to_cxcywh(boxes)
    np.testing.assert_allclose(centred[0], [20.0, 50.0, 20.0, 60.0])
    np.testing.assert_allclose(cxcywh_to_xyxy(centred), boxes)


def test_predict_moves_the_mean_by_its_velocity():
    kalman = ConstantVelocityKalman()
    mean, cov = kalman.initiate(np.array([[100.0, 50.0, 20.0, 60.0]]))
    mean[0, 4:] = [3.0, -1.0, 0.5, 0.0]
    predicted, predicted_cov = kalman.predict(mean, cov, dt=2.0)
    np.testing.assert_allclose(predicted[0], [106.0, 48.0, 21.0, 60.0, 3.0, -1.0, 0.5, 0.0])
    # Uncertainty grows without a measurement.
    assert np.trace(full_covariance(predicted_cov)[0]) > np.trace(full_covariance(cov)[0])


def test_tracks_a_known_constant_velocity_trajectory():
    kalman = ConstantVelocityKalman()
    velocity = np.array([3.0, 1.0, 0.0, 0.0])
    start = np.array([10.0, 50.0, 20.0, 60.0])
    mean, cov = kalman.initiate(start[None])
    for step in range(1, 30):
        mean, cov = kalman.predict(mean, cov)
        before = np.trace(full_covariance(cov)[0])
        mean, cov = kalman.update(mean, cov, (start + step * velocity)[None])
        # A measurement always reduces uncertainty.
        assert np.trace(full_covariance(cov)[0]) < before
    np.testing.assert_allclose(mean[0, 4:], velocity, atol=0.05)
    predicted, _ = kalman.predict(mean, cov)
    np.testing.assert_allclose(predicted[0, :4], start + 30 * velocity, atol=0.3)
    assert np.all(np.linalg.eigvalsh(full_covariance(cov)[0]) > 0.0)


def test_batch_equals_one_track_at_a_time():
    kalman = ConstantVelocityKalman()
    rng = np.random.default_rng(4)
    boxes = np.column_stack(
        [
            rng.uniform(0, 300, 5),
            rng.uniform(0, 200, 5),
            20 + rng.uniform(0, 40, 5),
            60 + rng.uniform(0, 60, 5),
        ]
    )
    mean, cov = kalman.initiate(boxes)
    mean, cov = kalman.predict(mean, cov)
    measured = boxes + rng.normal(0.0, 2.0, boxes.shape)
    batch_mean, batch_cov = kalman.update(mean, cov, measured)
    for k in range(5):
        one_mean, one_cov = kalman.update(mean[k : k + 1], cov[k : k + 1], measured[k : k + 1])
        np.testing.assert_allclose(one_mean[0], batch_mean[k])
        np.testing.assert_allclose(one_cov[0], batch_cov[k])


def test_update_pulls_towards_the_measurement_by_the_gain():
    kalman = ConstantVelocityKalman()
    mean, cov = kalman.initiate(np.array([[100.0, 100.0, 40.0, 100.0]]))
    updated, _ = kalman.update(mean, cov, np.array([[110.0, 100.0, 40.0, 100.0]]))
    # Prior position variance (2/20 * 40)^2 = 16, measurement variance (1/20 * 40)^2 = 4:
    # the gain on cx is 16 / (16 + 4) = 0.8.
    assert updated[0, 0] == pytest.approx(108.0)
    assert updated[0, 1] == pytest.approx(100.0)


def matrix_kalman_step(kalman, mean, cov, measurement):
    """One predict and update of a single track in the textbook 8x8 matrix form."""
    motion = np.eye(8)
    motion[range(4), range(4, 8)] = 1.0
    size = np.maximum(np.tile(mean[2:4], 2), kalman.min_size)
    noise = np.diag(
        np.concatenate([kalman.std_weight_position * size, kalman.std_weight_velocity * size]) ** 2
    )
    mean, cov = motion @ mean, motion @ cov @ motion.T + noise
    observe = np.eye(4, 8)
    size = np.maximum(np.tile(mean[2:4], 2), kalman.min_size)
    innovation = observe @ cov @ observe.T + np.diag((kalman.std_weight_position * size) ** 2)
    gain = cov @ observe.T @ np.linalg.inv(innovation)
    mean = mean + gain @ (measurement - observe @ mean)
    cov = (np.eye(8) - gain @ observe) @ cov
    return mean, cov


def test_per_coordinate_blocks_equal_the_full_matrix_filter():
    kalman = ConstantVelocityKalman()
    rng = np.random.default_rng(7)
    start = np.array([[120.0, 80.0, 30.0, 90.0], [40.0, 100.0, 12.0, 35.0]])
    mean, cov = kalman.initiate(start)
    reference = [(mean[k].copy(), full_covariance(cov)[k]) for k in range(2)]
    for step in range(1, 15):
        measured = start + step * np.array([2.0, -1.0, 0.3, 0.8]) + rng.normal(0, 1.5, (2, 4))
        mean, cov = kalman.predict(mean, cov)
        mean, cov = kalman.update(mean, cov, measured)
        reference = [matrix_kalman_step(kalman, *reference[k], measured[k]) for k in range(2)]
    for k in range(2):
        np.testing.assert_allclose(mean[k], reference[k][0], rtol=1e-10)
        np.testing.assert_allclose(full_covariance(cov)[k], reference[k][1], rtol=1e-9, atol=1e-12)
