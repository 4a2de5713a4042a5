"""Baselines: cost-to-go, line-of-sight visibility, and each controller on a tiny world."""

import math

import numpy as np
import torch

from seeknet_core.policy.baselines import (
    GreedyView,
    LearnedPolicy,
    Passive,
    RandomPath,
    Runner,
    ShortestPath,
    predicted_visibility,
)
from seeknet_core.policy.env import EmbodiedRecognitionEnv, EnvConfig, GroundTruthView
from seeknet_core.policy.network import PolicyConfig, build_policy
from seeknet_core.policy.planning import GridMap, PathField, PlannerConfig, cost_to_go
from seeknet_core.policy.surrogate import provisional_surrogate
from sim_bridge.entities import Obstacle, Person, Robot, Wall, WorldSpec

POLICY = PolicyConfig(mask_size=16, human_channels=(4, 4, 4, 4), scan_beams=32)


def room(obstacles=(), people=(), goal=(5.0, 2.0), start=(1.0, 2.0, 0.0)) -> WorldSpec:
    corners = [(0, 0), (7, 0), (7, 4), (0, 4)]
    walls = [Wall(corners[i], corners[(i + 1) % 4]) for i in range(4)]
    robot = Robot(0, np.array(start), start=start[:2], goal=goal)
    return WorldSpec("room", walls, list(obstacles), list(people), [robot], (0, 0, 7, 4))


def make_env(
    spec: WorldSpec, max_steps: int = 200, shield: bool = False
) -> EmbodiedRecognitionEnv:
    config = EnvConfig(max_steps=max_steps, camera_width=64, camera_height=48, policy=POLICY,
                       shield=shield)  # fmt: skip
    return EmbodiedRecognitionEnv(config, GroundTruthView(provisional_surrogate()),
                                  make_spec=lambda seed: spec)  # fmt: skip


def run(env, controller, seed=0):
    runner = Runner(env, controller)
    obs = runner.reset(seed)
    path = [env.world.robots[0].pose.copy()]
    while not env.done:
        obs, _, _, _, infos = env.step(runner.act(obs))
        path.append(env.world.robots[0].pose.copy())
    return infos[0], np.array(path)


def test_cost_to_go_goes_around_a_wall():
    blocked = np.zeros((5, 7), bool)
    blocked[0:4, 3] = True  # a wall with a gap in the bottom row
    field = cost_to_go(blocked, (0, 6), 1.0)
    assert field[0, 6] == 0.0
    assert math.isinf(field[0, 3])
    # From (0, 0): down 4 diagonally/straight through the gap at row 4, then up to (0, 6).
    # From (0, 0) the path dips through the gap in row 4: longer than the 6 cells straight.
    assert np.isfinite(field[0, 0]) and field[0, 0] > 6.0 + 2.0


def test_tall_box_hides_a_person_but_a_low_one_does_not():
    spec = room()
    for height, hidden in ((2.0, True), (0.8, False)):
        spec.obstacles = [Obstacle("square", (3.0, 2.0), (0.6, 1.2), height)]
        env = make_env(spec)
        env.reset(0)
        grid = GridMap.from_world(env.world)
        vf = predicted_visibility(grid, [[1.0, 2.0], [3.0, 0.6]], [[5.0, 2.0]])
        if hidden:
            assert vf[0, 0] == 0.0 and vf[1, 0] == 1.0
        else:
            assert 0.0 < vf[0, 0] < 1.0  # the upper rays pass over the 0.8 m box


def test_shortest_path_reaches_the_goal_around_an_obstacle():
    spec = room(obstacles=[Obstacle("square", (3.0, 2.0), (0.8, 1.6), 1.0)])
    info, path = run(make_env(spec), ShortestPath())
    assert info["arrived"] and not info["collided"]
    assert np.abs(path[:, 1] - 2.0).max() > 0.8  # it went around the box


def test_passive_does_not_move_and_random_path_moves():
    env = make_env(room(), max_steps=30)
    _, path = run(env, Passive())
    assert np.allclose(path, path[0])
    _, path = run(env, RandomPath(POLICY, hold=5), seed=3)
    assert np.linalg.norm(path[-1, :2] - path[0, :2]) > 0.1 or abs(path[-1, 2] - path[0, 2]) > 0.1


def test_greedy_steers_to_uncover_a_half_hidden_target():
    # A tall shelf hides the left part of the person seen from the start.
    shelf = Obstacle("square", (3.0, 2.8), (0.3, 0.4), 2.0)
    person = Person(0, np.array([4.0, 2.6]), math.pi)
    spec = room(obstacles=[shelf], people=[person], goal=(6.0, 1.0), start=(1.5, 2.6, 0.0))
    env = make_env(spec, max_steps=25)
    greedy = GreedyView(POLICY, provisional_surrogate())
    runner = Runner(env, greedy)
    obs = runner.reset(0)
    assert env.targets[0, 0] == 0  # the half-hidden person is a weak detection: the target
    grid, pose, target = runner.grid, env.world.robots[0].pose, np.array([[4.0, 2.6]])
    before = predicted_visibility(grid, pose[None, :2], target)[0, 0]
    assert 0.0 < before < 1.0
    field = PathField(grid, np.array([6.0, 1.0]), PlannerConfig(), with_length=False)
    admissible = np.ones(len(greedy.actions), dtype=bool)
    scores = greedy.scores(pose, target, np.zeros((0, 2)), field, admissible)
    best = greedy.endpoints(pose)[int(np.argmax(scores))]
    assert predicted_visibility(grid, best[None, :2], target)[0, 0] == 1.0
    assert best[1] < pose[1]  # it moves right, away from the shelf's side
    velocity = runner.act(obs)[0]
    assert velocity[1] < 0.0 and velocity[0] > 0.0


def test_learned_policy_has_the_same_interface():
    env = make_env(room(), max_steps=5)
    _, path = run(env, LearnedPolicy(build_policy(POLICY), POLICY))
    assert path.shape == (6, 3)


def test_learned_policy_samples_reproducibly_from_its_distribution():
    torch.manual_seed(0)
    policy = build_policy(POLICY)
    env = make_env(room(), max_steps=5)
    obs = env.reset(seed=0)
    sampler = LearnedPolicy(policy, POLICY)
    draws = []
    for seed in (3, 3, 4):
        sampler.reset(1, seed)
        draws.append(np.concatenate([sampler.act(obs, None) for _ in range(200)]))
    assert np.array_equal(draws[0], draws[1]) and not np.array_equal(draws[0], draws[2])
    # the empirical action frequencies follow the policy's probabilities
    with torch.no_grad():
        tensors, _ = policy.obs_to_tensor(obs)
        probs = policy.get_distribution(tensors).distribution.probs.numpy()[0]
    grid = POLICY.action_grid()
    index = np.argmin(np.abs(draws[0][:, None] - grid[None]).sum(-1), axis=1)
    frequencies = np.bincount(index, minlength=len(grid)) / len(index)
    assert np.abs(frequencies - probs).max() < 0.1
    most_likely = LearnedPolicy(policy, POLICY, deterministic=True)
    most_likely.reset(1, 0)
    assert np.array_equal(most_likely.act(obs, None)[0], grid[int(np.argmax(probs))])


def test_learned_policy_samples_a_gaussian_head_around_its_mean():
    import dataclasses

    config = dataclasses.replace(POLICY, action_head="gaussian")
    torch.manual_seed(0)
    policy = build_policy(config)
    obs = make_env(room(), max_steps=5).reset(seed=0)  # same observation space
    sampler = LearnedPolicy(policy, config)
    sampler.reset(1, 7)
    first = np.concatenate([sampler.act(obs, None) for _ in range(300)])
    sampler.reset(1, 7)
    assert np.array_equal(first, np.concatenate([sampler.act(obs, None) for _ in range(300)]))
    assert first[:, 0].min() >= 0.0 and first[:, 0].max() <= 1.0  # clamped to the limits
    assert np.abs(first[:, 1]).max() <= 1.0 and first.std(axis=0).min() > 0.01
    with torch.no_grad():
        tensors, _ = policy.obs_to_tensor(obs)
        mean = policy.get_distribution(tensors).distribution.mean.numpy()[0]
    most_likely = LearnedPolicy(policy, config, deterministic=True)
    assert np.allclose(most_likely.act(obs, None)[0], config.action_to_velocity(mean)[0])


def test_shortest_path_passes_a_narrow_doorway_under_the_shield():
    # A 0.6 m doorway (the office's doorway half closed by a shelf leaves about that): a
    # dilation of the map by ceil(0.25 / 0.1) cells closed it; the robot (0.4 m) fits, and the
    # safety layer's corridor (0.25 m either side) lets it through when centred.
    spec = room(goal=(5.5, 2.0), start=(1.0, 2.0, 0.0))
    spec.walls += [Wall((3.5, 0.0), (3.5, 1.7)), Wall((3.5, 2.3), (3.5, 4.0))]
    env = make_env(spec, max_steps=300, shield=True)
    env.reset(0)
    field = PathField(env.grid, np.array([5.5, 2.0]), PlannerConfig())
    assert np.isfinite(field.length[tuple(env.grid.cell(np.array([1.0, 2.0])))])
    info, path = run(env, ShortestPath())
    assert info["arrived"] and not info["collided"]
    assert (path[:, 0] > 3.5).any()


def test_shortest_path_turns_away_from_a_dead_end_under_the_shield():
    # Start facing a wall 0.3 m ahead, the goal behind: the safety layer blocks every forward
    # command, so the planner must turn in place until it can drive, then reach the goal.
    spec = room(goal=(1.0, 2.0), start=(6.45, 2.0, 0.0))
    info, _ = run(make_env(spec, max_steps=200, shield=True), ShortestPath())
    assert info["arrived"] and not info["collided"]


def test_greedy_looks_then_goes_to_the_goal_within_its_budget():
    shelf = Obstacle("square", (3.0, 2.8), (0.3, 0.4), 2.0)
    person = Person(0, np.array([4.0, 2.6]), math.pi)
    spec = room(obstacles=[shelf], people=[person], goal=(6.0, 1.0), start=(1.5, 2.6, 0.0))
    env = make_env(spec, max_steps=200, shield=True)
    greedy = GreedyView(POLICY, provisional_surrogate(), look_budget=3.0)
    info, _ = run(env, greedy)
    assert info["arrived"] and not info["collided"]
    assert 0.0 < greedy.looked[0] <= 3.0 + 1e-9  # it looked, and no longer than its budget
