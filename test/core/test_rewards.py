"""Each reward term of the embodied-recognition policy, with the paper's constants."""

import numpy as np
import pytest

from seeknet_core.rewards import (
    RewardConfig,
    collision_reward,
    goal_reward,
    recognition_reward,
    rotation_reward,
    total_reward,
)

CONFIG = RewardConfig()


def test_defaults_are_the_papers_constants():
    assert (CONFIG.r_arrival, CONFIG.w_g, CONFIG.r_collision) == (15.0, 2.5, -15.0)
    assert (CONFIG.w_w, CONFIG.r_p, CONFIG.r_n, CONFIG.w_threshold) == (-0.1, 2.5, -0.5, 0.7)


def test_goal_reward_is_arrival_inside_radius_else_scaled_progress():
    assert goal_reward(0.6, 0.4, CONFIG) == pytest.approx(15.0)
    assert goal_reward(3.0, 2.8, CONFIG) == pytest.approx(2.5 * 0.2)
    assert goal_reward(2.8, 3.0, CONFIG) == pytest.approx(-2.5 * 0.2)
    np.testing.assert_allclose(goal_reward([1.0, 5.0], [0.1, 5.0], CONFIG), [15.0, 0.0])


def test_collision_reward():
    np.testing.assert_allclose(collision_reward([True, False], CONFIG), [-15.0, 0.0])


def test_rotation_penalty_only_above_threshold():
    np.testing.assert_allclose(
        rotation_reward([0.0, 0.7, -0.7, 0.8, -1.0], CONFIG), [0.0, 0.0, 0.0, -0.08, -0.1]
    )


def test_recognition_reward_only_while_pursuing():
    assert recognition_reward(0.3, 0.4, True, CONFIG) == pytest.approx(2.5)
    assert recognition_reward(0.4, 0.4, True, CONFIG) == pytest.approx(-0.5)
    assert recognition_reward(0.4, 0.3, True, CONFIG) == pytest.approx(-0.5)
    assert recognition_reward(0.3, 0.9, False, CONFIG) == 0.0


def test_total_is_the_sum_of_the_terms():
    total = total_reward(2.0, 1.9, True, 0.9, 0.2, 0.3, True, CONFIG)
    assert total == pytest.approx(2.5 * 0.1 - 15.0 - 0.09 + 2.5)


def test_bad_config_is_rejected():
    with pytest.raises(ValueError, match="arrival_radius"):
        RewardConfig(arrival_radius=0.0)
