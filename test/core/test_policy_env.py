"""The embodied-recognition environment: observations, rewards, targets, determinism."""

import numpy as np
import pytest

from seeknet_core.policy.env import EmbodiedRecognitionEnv, EnvConfig, GroundTruthView
from seeknet_core.policy.network import PolicyConfig
from seeknet_core.policy.observation import downsample_scan, resize_mask, robot_state
from seeknet_core.policy.surrogate import provisional_surrogate

POLICY = PolicyConfig(mask_size=32, human_channels=(4, 4, 4, 4))


def make_env(n_robots=1, **changes):
    config = EnvConfig(policy=POLICY, n_robots=n_robots, families=(4,), **changes)
    return EmbodiedRecognitionEnv(config, GroundTruthView(provisional_surrogate()), seed=0)


def test_observation_matches_the_policy_space():
    env = make_env()
    obs = env.reset(seed=3)
    space = POLICY.observation_space()
    for key, value in obs.items():
        assert value.shape == (1, *space[key].shape) and value.dtype == space[key].dtype
        assert space[key].contains(value[0])


def test_targeted_person_masks_are_in_the_observation():
    env = make_env()
    for seed in range(10):
        obs = env.reset(seed=seed)
        if env.targets[0, 0] >= 0:
            break
    assert env.targets[0, 0] >= 0, "no weak detection in ten crowd worlds"
    assert obs["masks"][0, 1].any()  # amodal mask of the target in the current frame
    assert not obs["masks"][0, 2:].any()  # no previous frame yet
    obs, *_ = env.step(np.zeros((1, 2)))
    if env.targets[0, 0] >= 0:
        assert obs["masks"][0, 3].any()  # now the previous frame holds it too


def test_two_robots_never_share_a_target_and_rollouts_are_deterministic():
    def rollout():
        env = make_env(n_robots=2)
        env.reset(seed=5)
        rng = np.random.default_rng(1)
        trace = []
        for _ in range(40):
            action = np.stack([rng.uniform(0, 1, 2), rng.uniform(-1, 1, 2)], 1)
            obs, reward, *_ = env.step(action)
            taken = env.targets[env.targets >= 0]
            assert len(set(taken.tolist())) == len(taken)
            trace.append((reward.copy(), obs["scans"].copy()))
            if env.done:
                break
        return trace

    first, second = rollout(), rollout()
    assert len(first) == len(second)
    for (r1, s1), (r2, s2) in zip(first, second, strict=True):
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(s1, s2)


def test_episode_truncates_at_max_steps():
    env = make_env(max_steps=3)
    env.reset(seed=0)
    for _ in range(3):
        _, _, terminated, truncated, _ = env.step(np.zeros((1, 2)))
    assert env.done and (truncated[0] or terminated[0])


def test_observation_helpers():
    mask = np.zeros((48, 64), bool)
    mask[10:30, 20:22] = True  # a thin figure survives downscaling
    assert resize_mask(mask, 16).sum() > 0
    scan = np.array([1.0, 5.0, np.inf, np.inf, 6.0, np.nan])  # no echo = range_max
    np.testing.assert_allclose(downsample_scan(scan, 3, 6.0), [1 / 6, 1.0, 0.0])
    # REP-117's -inf (closer than range_min) and a negative range: an obstacle at the sensor
    too_close = np.array([-np.inf, 5.0, np.inf, -2.0])
    np.testing.assert_allclose(downsample_scan(too_close, 4, 6.0), [0.0, 5 / 6, 1.0, 0.0])
    state = robot_state(np.array([0.5, 0.1]), np.array([0.0, 0.0, np.pi / 2]),
                        np.array([0.0, 4.0]), 10.0)  # fmt: skip
    np.testing.assert_allclose(state[:4], [0.5, 0.1, 0.4, 0.0], atol=1e-6)  # goal straight ahead


def test_pursuit_survives_looking_away_and_times_out():
    from seeknet_core.policy.targets import TargetConfig

    env = make_env(targets=TargetConfig(pursuit_timeout=0.5))
    for seed in range(10):
        env.reset(seed=seed)
        if env.targets[0, 0] >= 0:
            break
    target = int(env.targets[0, 0])
    assert target >= 0
    env.step(np.array([[0.0, 1.0]]))  # turn away: the pursuit goes on
    env.step(np.array([[0.0, 1.0]]))
    assert env.targets[0, 0] == target or env.views[0].confidence[target] >= 0.5
    for _ in range(5):
        env.step(np.zeros((1, 2)))
    assert env.targets[0, 0] != target  # given up after 0.5 s
    assert target in env.given_up[0] or env.views[0].confidence[target] >= 0.5


def test_shield_stops_forward_motion_into_a_wall():
    from sim_bridge.entities import Robot, Wall, WorldSpec

    def spec(seed):
        corners = [(0, 0), (4, 0), (4, 4), (0, 4)]
        walls = [Wall(corners[i], corners[(i + 1) % 4]) for i in range(4)]
        robot = Robot(0, np.array([3.7, 2.0, 0.0]), start=(3.7, 2.0), goal=(1.0, 2.0))
        return WorldSpec("wall", walls, [], [], [robot], (0, 0, 4, 4))

    for shield, expect_moved in ((True, False), (False, True)):
        config = EnvConfig(policy=POLICY, shield=shield, families=(1,))
        env = EmbodiedRecognitionEnv(config, GroundTruthView(provisional_surrogate()),
                                     make_spec=spec)  # fmt: skip
        env.reset(seed=0)
        start = env.world.robots[0].pose.copy()
        env.step(np.array([[0.5, 0.0]]))  # 0.3 m from the wall, driving at it
        moved = env.world.robots[0].pose[0] - start[0] > 0.01
        assert moved == expect_moved


def test_goal_input_is_the_subgoal_and_progress_is_geodesic():
    from seeknet_core.policy.planning import subgoal_state
    from sim_bridge.entities import Robot, Wall, WorldSpec

    # A wall between the start and the goal with a gap at the bottom: the straight distance
    # shrinks when the robot drives at the wall, the path length does not.
    corners = [(0, 0), (8, 0), (8, 5), (0, 5)]
    walls = [Wall(corners[i], corners[(i + 1) % 4]) for i in range(4)]
    walls.append(Wall((4.0, 1.5), (4.0, 5.0)))
    robot = Robot(0, np.array([2.0, 4.0, 0.0]), start=(2.0, 4.0), goal=(6.0, 4.0))
    spec = WorldSpec("gap", walls, [], [], [robot], (0, 0, 8, 5))
    config = EnvConfig(policy=POLICY, families=(4,), camera_width=64, camera_height=48)
    env = EmbodiedRecognitionEnv(config, GroundTruthView(provisional_surrogate()),
                                 make_spec=lambda seed: spec)  # fmt: skip
    obs = env.reset(seed=0)
    field = env.fields[0]
    pose = env.world.robots[0].pose
    subgoal, length = field.descend(pose[:2], 2.5), float(field.distance(pose[:2]))
    expected = subgoal_state(np.zeros(2), pose, subgoal, length, np.array([6.0, 4.0]), 10.0)
    np.testing.assert_allclose(obs["state"][0], expected, atol=1e-6)
    assert obs["state"][0, 3] < -0.05  # the subgoal is to the right (down to the gap)
    _, reward, *_ = env.step(np.array([[1.0, 0.0]]))  # straight at the wall
    straight = 4.0 - env.goal_distance()[0]
    assert straight > 0.05  # closer in a straight line...
    assert reward[0] < 2.5 * straight - 0.05  # ...but r_g pays the smaller geodesic progress
    euclid = EmbodiedRecognitionEnv(
        EnvConfig(policy=POLICY, families=(4,), camera_width=64, camera_height=48,
                  progress="euclidean"),
        GroundTruthView(provisional_surrogate()), make_spec=lambda seed: spec,
    )  # fmt: skip
    euclid.reset(seed=0)
    _, straight_reward, *_ = euclid.step(np.array([[1.0, 0.0]]))
    assert straight_reward[0] == pytest.approx(2.5 * straight, abs=1e-3)
