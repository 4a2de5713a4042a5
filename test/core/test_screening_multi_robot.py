"""Multi-robot screening through the policy environment: shared state, each person once."""

import math

import numpy as np
import pytest

from seeknet_core.screening.ensemble import ScreeningConfig
from seeknet_core.screening.multi_robot import ScreeningView, ScreeningViewConfig

env_module = pytest.importorskip("seeknet_core.policy.env")
targets_module = pytest.importorskip("seeknet_core.policy.targets")
surrogate_module = pytest.importorskip("seeknet_core.policy.surrogate")
entities = pytest.importorskip("sim_bridge.entities")


def two_rooms(_seed: int):
    """Robot 0 looks at person 0, robot 1 at person 1 (5 m ahead, facing the robot)."""
    people = [
        entities.Person(id=0, position=np.array([5.0, 0.0]), heading=math.pi,
                        markers=entities.Markers(cough=True)),
        entities.Person(id=1, position=np.array([5.0, 4.0]), heading=math.pi,
                        markers=entities.Markers(flush=True, mask_worn=True)),
    ]  # fmt: skip
    robots = [
        entities.Robot(id=i, pose=np.array([0.0, 4.0 * i, 0.0]), start=(0.0, 4.0 * i),
                       goal=(-8.0, 4.0 * i))
        for i in range(2)
    ]  # fmt: skip
    return entities.WorldSpec("two", [], [], people, robots, (-9.0, -2.0, 5.0, 6.0))


def make_env(config: ScreeningConfig, view_config=None):
    env_config = env_module.EnvConfig(
        n_robots=2,
        camera_width=320,
        camera_height=240,
        targets=targets_module.TargetConfig(confidence_threshold=config.threshold),
    )
    detection = env_module.GroundTruthView(surrogate_module.provisional_surrogate())
    env = env_module.EmbodiedRecognitionEnv(env_config, detection, seed=0, make_spec=two_rooms)
    env.view = ScreeningView(env.view, env.world, config, np.random.default_rng(0), view_config)
    return env


def test_people_are_targeted_until_screened_then_released():
    config = ScreeningConfig()
    env = make_env(config)
    env.reset(seed=0)
    # Unscreened people in view are candidates; each robot is assigned the one it sees.
    np.testing.assert_array_equal(env.targets[:, 0], [0, 1])
    assert env.view.state.screened().sum() == 0
    # Driving towards them (0.5 m/s) improves the views until both are screened.
    for _ in range(60):
        env.step(np.tile([[0.5, 0.0]], (2, 1)))
        assigned = env.targets[:, 0][env.targets[:, 0] >= 0]
        assert len(set(assigned.tolist())) == len(assigned)  # nobody pursued twice
        if env.view.state.screened().all():
            break
    state = env.view.state
    np.testing.assert_array_equal(state.screened(), [True, True])
    np.testing.assert_array_equal(state.correct(), [True, True])
    # Screened people are no longer candidates for anyone.
    assert not env.candidates().any()
    np.testing.assert_array_equal(env.targets[:, 0], [-1, -1])


def test_all_robots_feed_one_state_and_a_new_episode_starts_a_new_one():
    env = make_env(ScreeningConfig())
    env.reset(seed=0)
    env.step(np.zeros((2, 2)))
    first = env.view.state
    # Each person was seen by one robot per call (reset + one step = 2 frames each).
    assert first.frames_observed[:, 0].tolist() == [2, 2]
    env.reset(seed=1)
    assert env.view.state is not first
    # Only the new episode's first frame is in the new state.
    assert env.view.state.frames_observed.max() == 1


def test_undetected_people_are_not_screened_or_targeted():
    env = make_env(ScreeningConfig(), ScreeningViewConfig(detection_threshold=1.0))
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros((2, 2)))
    assert env.view.state.frames_observed.sum() == 0
    np.testing.assert_array_equal(env.targets[:, 0], [-1, -1])
    assert env.view.state.acc_c19() == 0.0
