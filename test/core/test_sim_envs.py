"""Gymnasium and PettingZoo environments: API checks, determinism, reward, termination."""

import math

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

from sim_bridge.config import LidarConfig, SimConfig
from sim_bridge.envs import EnvConfig, MultiNavigationEnv, NavigationEnv, navigation_reward
from sim_bridge.world import CommandError

SMALL = SimConfig(lidar=LidarConfig(beams=90, fov=math.pi, range_max=6.0))


def test_gymnasium_check_env_passes():
    env = NavigationEnv(EnvConfig(max_steps=40), SMALL)
    check_env(env, skip_render_check=True)


def test_pettingzoo_parallel_api_test_passes():
    env = MultiNavigationEnv(EnvConfig(n_robots=2, max_steps=40), SMALL)
    parallel_api_test(env, num_cycles=60)


def test_observation_layout_and_goal_frame():
    env = NavigationEnv(EnvConfig(scan_stack=3), SMALL)
    obs, info = env.reset(seed=3, options={"family": 1, "scenario_seed": 5})
    assert info == {"family": 1, "seed": 5}
    assert obs["scan"].shape == (3, 90) and obs["scan"].dtype == np.float32
    np.testing.assert_array_equal(obs["scan"][0], obs["scan"][2])  # the stack starts filled
    robot = env.world.robots[0]
    goal = np.array(robot.goal) - robot.pose[:2]
    assert np.linalg.norm(obs["goal"]) == pytest.approx(np.linalg.norm(goal), rel=1e-5)
    assert obs["goal"][0] > 0 and abs(obs["goal"][1]) < 1e-4  # robots start facing the goal
    obs, *_ = env.step(np.array([0.5, 0.0], np.float32))
    np.testing.assert_allclose(obs["velocity"], [0.5, 0.0])


def _rollout(env, seed, steps=30):
    obs, _ = env.reset(seed=seed)
    trace = [obs["scan"].copy()]
    rng = np.random.default_rng(0)
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(rng.uniform([0, -1], [1, 1]))
        trace.append(np.concatenate([obs["scan"].ravel(), obs["goal"], [reward]]))
        if terminated or truncated:
            break
    return trace


def test_seeded_rollouts_are_identical_and_seeds_differ():
    a = _rollout(NavigationEnv(sim_config=SMALL), 21)
    b = _rollout(NavigationEnv(sim_config=SMALL), 21)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    c = _rollout(NavigationEnv(sim_config=SMALL), 22)
    assert not np.array_equal(a[0], c[0])


def test_crowdmove_reward_terms():
    config = EnvConfig()
    assert navigation_reward(2.0, 1.8, 0.2, False, config) == {
        "goal": pytest.approx(0.5),
        "collision": 0.0,
        "rotation": 0.0,
    }
    assert navigation_reward(0.4, 0.2, 0.0, False, config)["goal"] == 15.0
    assert navigation_reward(1.0, 1.0, 0.0, True, config)["collision"] == -15.0
    assert navigation_reward(1.0, 1.0, -0.9, False, config)["rotation"] == pytest.approx(-0.09)
    assert navigation_reward(1.0, 1.0, 0.7, False, config)["rotation"] == 0.0


def test_arrival_terminates_with_the_arrival_reward():
    env = NavigationEnv(EnvConfig(max_steps=2000), SMALL)
    env.reset(seed=0, options={"family": 1, "scenario_seed": 0})
    robot = env.world.robots[0]
    # Put the goal just ahead on a free line: drive straight at it.
    robot.goal = (robot.pose[0] + 0.6 * math.cos(robot.pose[2]),
                  robot.pose[1] + 0.6 * math.sin(robot.pose[2]))  # fmt: skip
    env._distances[0] = env._distance(0)
    for _ in range(20):
        _, reward, terminated, truncated, info = env.step(np.array([0.5, 0.0], np.float32))
        if terminated:
            break
    assert terminated and not truncated and info["arrived"]
    assert reward == pytest.approx(15.0)


def test_collision_terminates_and_time_limit_truncates():
    env = NavigationEnv(EnvConfig(max_steps=400), SMALL)
    env.reset(seed=0, options={"family": 1, "scenario_seed": 0})
    for _ in range(400):  # spin toward a wall, then drive into it
        _, _, terminated, truncated, info = env.step(np.array([1.0, 0.0], np.float32))
        if terminated or truncated:
            break
        env.world.robots[0].goal = (50.0, 50.0)  # never arrive
        env._distances[0] = env._distance(0)
    assert terminated and not truncated and info["collided"]
    assert info["reward_terms"]["collision"] == -15.0
    assert info["events"] and info["events"][0].kind in ("wall", "obstacle", "person")

    env = NavigationEnv(EnvConfig(max_steps=5), SMALL)
    env.reset(seed=0)
    flags = [env.step(np.array([0.0, 0.3], np.float32))[2:4] for _ in range(5)]
    assert flags[:4] == [(False, False)] * 4 and flags[4] == (False, True)


def test_bad_actions_are_clear_errors():
    env = NavigationEnv(sim_config=SMALL)
    env.reset(seed=0)
    with pytest.raises(CommandError, match="finite"):
        env.step(np.array([np.nan, 0.0]))
    multi = MultiNavigationEnv(EnvConfig(n_robots=2), SMALL)
    multi.reset(seed=0)
    with pytest.raises(CommandError, match="unknown or finished agents"):
        multi.step({"robot_0": [0, 0], "robot_1": [0, 0], "robot_7": [0, 0]})
    with pytest.raises(CommandError, match="no action for live agents"):
        multi.step({"robot_0": [0, 0]})
    with pytest.warns(UserWarning, match="ignoring unknown reset options"):
        env.reset(seed=0, options={"famly": 2})


def test_subclass_hooks_extend_observation_and_reward():
    from gymnasium import spaces

    class WithBonus(NavigationEnv):
        def observation_spaces(self):
            return {**super().observation_spaces(), "extra": spaces.Box(0, 1, (1,), np.float32)}

        def observe(self, index):
            return {**super().observe(index), "extra": np.ones(1, np.float32)}

        def reward_terms(self, index, previous_distance, distance, events):
            terms = super().reward_terms(index, previous_distance, distance, events)
            return {**terms, "bonus": 1.0}

    env = WithBonus(sim_config=SMALL)
    obs, _ = env.reset(seed=1)
    assert "extra" in obs and env.observation_space.contains(obs)
    _, reward, *_, info = env.step(np.array([0.0, 0.0], np.float32))
    assert info["reward_terms"]["bonus"] == 1.0
    assert reward == pytest.approx(sum(info["reward_terms"].values()))


def test_multi_env_finished_agents_leave():
    env = MultiNavigationEnv(EnvConfig(n_robots=2, max_steps=3), SMALL)
    env.reset(seed=4)
    for _ in range(3):
        _, _, terms, truncs, _ = env.step({a: np.array([0.0, 0.0]) for a in env.agents})
    assert env.agents == [] and all(truncs.values()) and not any(terms.values())
