"""ProgressRecovery: the progress checker and recovery around the learned policy."""

import math

import numpy as np
import pytest
from test_policy_baselines import POLICY, make_env, room, run

from seeknet_core.config import ConfigError
from seeknet_core.policy.baselines import (
    ControlContext,
    LearnedPolicy,
    Passive,
    ProgressRecovery,
    RecoveryConfig,
    ShortestPath,
)
from seeknet_core.policy.evaluate import make_controller
from seeknet_core.policy.network import build_policy, save_policy
from seeknet_core.policy.planning import GridMap, PathField, PlannerConfig
from seeknet_core.policy.runtime import PolicyNodeConfig, PolicyRuntime
from seeknet_core.policy.safety import SafetyConfig
from seeknet_core.policy.surrogate import provisional_surrogate
from seeknet_core.records import TRACK_DTYPE


class Forward:
    """Always asks to drive straight ahead (the policy's dead-lock against a wall)."""

    name = "Forward"

    def reset(self, n_robots, seed):
        pass

    def act(self, obs, context):
        return np.tile([0.5, 0.0], (len(context.poses), 1))


class Constant:
    """A stand-in fallback that always commands the same (v, w)."""

    def __init__(self, command):
        self.command = np.asarray(command, float)
        self.calls = 0

    def reset(self, n_robots, seed):
        self.calls = 0

    def act(self, obs, context):
        self.calls += 1
        return np.tile(self.command, (len(context.poses), 1))


def open_grid() -> GridMap:
    return GridMap(0.0, 0.0, 0.1, np.zeros((40, 70), np.float32))


GRID = open_grid()
FIELDS = {  # the known-map path fields a caller hands over, one per goal
    goal: PathField(GRID, np.array(goal), PlannerConfig()) for goal in ((5.0, 2.0), (5.0, 1.0))
}


def context(x=1.0, goal=(5.0, 2.0), known_map=True, people_xy=(), people_velocity=()):
    return ControlContext(
        poses=np.array([[x, 2.0, 0.0]]), goals=np.array([goal]), grid=GRID,
        targets_xy=np.full((1, 1, 2), np.nan), people_xy=np.array(people_xy).reshape(-1, 2),
        dt=0.1, scans=np.full((1, 32), 6.0), angle_min=-math.pi / 2,
        angle_increment=math.pi / 31, path_fields=[FIELDS[goal]] if known_map else None,
        people_velocity=np.array(people_velocity, float).reshape(-1, 2),
    )  # fmt: skip


def test_a_stuck_robot_is_recovered_for_the_duration_then_handed_back():
    fallback = Constant([0.3, 0.2])
    config = RecoveryConfig(window=1.0, min_progress=0.3, duration=0.5, exit_progress=0.0)
    controller = ProgressRecovery(Passive(), config, fallback)
    controller.reset(1, 0)
    commands = [controller.act({}, context())[0] for _ in range(30)]
    moved = [i for i, c in enumerate(commands) if c[0] > 0.0]
    # The window fills over 11 steps (10 steps of 0.1 s between its ends); the 11th shows no
    # progress, so steps 10-14 are recovered; a fresh window then fills over steps 15-25.
    assert moved == [10, 11, 12, 13, 14, 25, 26, 27, 28, 29]
    np.testing.assert_allclose(commands[10], [0.3, 0.2])
    assert controller.recoveries[0] == 2 and controller.recovery_steps[0] == 10


def test_the_recovery_hands_back_once_the_path_is_shorter_or_at_its_longest():
    # Stuck until step 10, then each recovery step moves the robot 0.12 m towards the goal:
    # past its 0.5 s minimum, it hands back at step 19, the first with 1 m of path gained.
    config = RecoveryConfig(window=1.0, duration=0.5, exit_progress=1.0, max_duration=3.0)
    controller = ProgressRecovery(Passive(), config, Constant([0.3, 0.2]))
    controller.reset(1, 0)
    x, moved = 1.0, []
    for step in range(25):  # (a fresh window would find it stuck again at step 29)
        command = controller.act({}, context(x=x))[0]
        if command[0] > 0.0:
            moved.append(step)
            x += 0.12
    assert moved == list(range(10, 19))
    # A robot the recovery cannot move is handed back after max_duration (3 s = 30 steps).
    controller.reset(1, 0)
    moved = [i for i in range(50) if controller.act({}, context())[0][0] > 0.0]
    assert moved == list(range(10, 40))
    assert controller.recoveries[0] == 1


def test_a_robot_making_progress_is_left_alone():
    fallback = Constant([0.3, 0.2])
    controller = ProgressRecovery(Passive(), RecoveryConfig(window=1.0), fallback)
    controller.reset(1, 0)
    for step in range(40):  # 0.05 m per step: 0.5 m per 1 s window, above 0.3 m
        assert controller.act({}, context(x=1.0 + 0.05 * step))[0][0] == 0.0
    assert controller.recoveries[0] == 0 and fallback.calls == 0


def test_without_a_known_map_the_commands_pass_through():
    fallback = Constant([0.3, 0.2])
    controller = ProgressRecovery(Passive(), RecoveryConfig(window=0.5), fallback)
    controller.reset(1, 0)
    for _ in range(20):
        assert not controller.act({}, context(known_map=False)).any()
    assert controller.recoveries[0] == 0


def test_a_new_goal_starts_a_fresh_window():
    fallback = Constant([0.3, 0.2])
    controller = ProgressRecovery(Passive(), RecoveryConfig(window=1.0), fallback)
    controller.reset(1, 0)
    for step in range(20):  # the goal moves before each window fills: never stuck
        goal = (5.0, 2.0) if (step // 8) % 2 == 0 else (5.0, 1.0)
        controller.act({}, context(goal=goal))
    assert controller.recoveries[0] == 0


def test_the_recovery_frees_a_controller_driving_into_a_wall():
    # The goal is behind the robot, a wall 0.3 m ahead: the safety layer stops every forward
    # command, so "always forward" never arrives on its own; with the recovery, ShortestPath
    # turns it round and it makes its way to the goal in the short drives between.
    spec = room(goal=(1.0, 2.0), start=(6.45, 2.0, 0.0))
    info, _ = run(make_env(spec, max_steps=300, shield=True), Forward())
    assert not info["arrived"]
    recovered = ProgressRecovery(Forward(), RecoveryConfig(window=1.0, duration=2.0))
    info, _ = run(make_env(spec, max_steps=300, shield=True), recovered)
    assert info["arrived"] and not info["collided"]
    assert recovered.recoveries[0] >= 1
    assert isinstance(recovered.fallback, ShortestPath)


def test_commands_the_safety_layer_stops_count_as_stuck_after_the_blocked_window():
    # A wall 0.3 m ahead (every beam within +-30 degrees) and a controller that keeps asking to
    # drive into it: stuck after 5 blocked steps (0.5 s), long before the 3 s progress window.
    wall = context()
    beams = wall.angle_min + wall.angle_increment * np.arange(wall.scans.shape[1])
    wall.scans[0, np.abs(beams) < math.radians(30)] = 0.3
    config = RecoveryConfig(window=3.0, blocked_window=0.5, duration=0.5, exit_progress=0.0)
    fallback = Constant([0.0, 1.0])
    controller = ProgressRecovery(Forward(), config, fallback)
    controller.reset(1, 0)
    commands = [controller.act({}, wall)[0] for _ in range(12)]
    turned = [i for i, c in enumerate(commands) if c[1] > 0.0]
    assert turned == [4, 5, 6, 7, 8]  # the 5th blocked step starts 0.5 s of recovery
    assert controller.recoveries[0] == 1
    # Open floor: the same commands are never blocked, only the progress window applies.
    controller.reset(1, 0)
    assert not any(controller.act({}, context())[0][1] for _ in range(12))
    # A controller that stands (v = 0) in front of the wall is not driving into it.
    standing = ProgressRecovery(Passive(), config, fallback)
    standing.reset(1, 0)
    assert not any(standing.act({}, wall)[0][1] for _ in range(12))


def test_a_walker_coming_at_the_robot_hands_the_step_to_the_planner():
    # A walker 1.2 m ahead walking at the standing robot at 1 m/s: within the local planner's
    # clearance inside its horizon. Another one as far, walking away, is no threat.
    coming = context(people_xy=[(2.2, 2.0)], people_velocity=[(-1.0, 0.0)])
    leaving = context(people_xy=[(2.2, 2.0)], people_velocity=[(1.0, 0.0)])
    for dodge, expected in ((True, [0.3, 0.2]), (False, [0.0, 0.0])):
        fallback = Constant([0.3, 0.2])
        controller = ProgressRecovery(Passive(), RecoveryConfig(dodge_walkers=dodge), fallback)
        controller.reset(1, 0)
        np.testing.assert_allclose(controller.act({}, coming)[0], expected)
        np.testing.assert_allclose(controller.act({}, leaving)[0], [0.0, 0.0])
        assert controller.dodge_steps[0] == int(dodge) and controller.recoveries[0] == 0


def test_recovery_config_is_validated():
    for bad in ({"window": -1.0}, {"min_progress": 0.0}, {"duration": 0.0},
                {"exit_progress": -0.5}, {"duration": 3.0, "max_duration": 2.0},
                {"blocked_window": -0.1}):  # fmt: skip
        with pytest.raises(ConfigError):
            RecoveryConfig(**bad)


def test_seeknet_is_the_policy_inside_the_recovery_and_the_ablation_is_the_policy_alone():
    policy = build_policy(POLICY)
    seeknet = make_controller("SeekNet", policy, POLICY, provisional_surrogate())
    assert isinstance(seeknet, ProgressRecovery) and isinstance(seeknet.inner, LearnedPolicy)
    assert seeknet.name == "SeekNet"
    alone = make_controller("SeekNetNoRecovery", policy, POLICY, provisional_surrogate())
    assert isinstance(alone, LearnedPolicy)


def test_node_runtime_recovers_a_stuck_policy_only_with_a_map(tmp_path):
    path = tmp_path / "tiny.pt"
    save_policy(build_policy(POLICY), POLICY, path, {"note": "untrained, for tests"})
    config = PolicyNodeConfig(checkpoint=str(path), recovery=RecoveryConfig(window=0.5))

    def drive(with_map: bool) -> ProgressRecovery:
        runtime = PolicyRuntime(config)
        if with_map:
            runtime.on_map(open_grid(), np.zeros(3), 0.0)
        runtime.on_goal(np.array([5.0, 2.0]), 0.0)
        tracks = np.zeros(0, TRACK_DTYPE)
        labels = np.zeros((16, 16), np.uint16)
        masks = np.zeros((0, 16, 16), bool)
        for step in range(20):  # the robot never moves, whatever it is told
            now = 0.1 * step
            runtime.on_odom(np.array([1.0, 2.0, 0.0]), np.zeros(2), now)
            runtime.on_scan(np.full(32, 6.0), -math.pi / 2, math.pi / 31, now)
            runtime.on_frame(tracks, labels, masks, now)
            runtime.step(now)
        return runtime.controller

    assert drive(with_map=True).recoveries[0] >= 1
    assert drive(with_map=False).recoveries[0] == 0


def test_the_node_runtime_planners_keep_to_the_nodes_safety_layer(tmp_path):
    # A wider robot's corridor: the recovery's checks, its fallback's local planner and the
    # planner baselines all use the node's `safety.*`, not the default.
    path = tmp_path / "tiny.pt"
    save_policy(build_policy(POLICY), POLICY, path, {"note": "untrained, for tests"})
    wide = SafetyConfig(sector_half_width=0.35, safety_radius=0.45)
    for controller in ("policy", "shortest_path", "greedy"):
        runtime = PolicyRuntime(PolicyNodeConfig(checkpoint=str(path), controller=controller,
                                                 safety=wide))  # fmt: skip
        planners = [runtime.controller.local]
        if controller == "policy":
            planners.append(runtime.controller.fallback.local)
        assert all(p.safety == wide for p in planners), controller
