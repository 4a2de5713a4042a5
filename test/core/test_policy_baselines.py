"""Baselines: cost-to-go, line-of-sight visibility, and each controller on a tiny world."""

import math

import numpy as np

from seeknet_core.policy.baselines import (
    GreedyView,
    GridMap,
    LearnedPolicy,
    Passive,
    RandomPath,
    Runner,
    ShortestPath,
    cost_to_go,
    predicted_visibility,
)
from seeknet_core.policy.env import EmbodiedRecognitionEnv, EnvConfig, GroundTruthView
from seeknet_core.policy.network import PolicyConfig, build_policy
from seeknet_core.policy.surrogate import provisional_surrogate
from sim_bridge.entities import Obstacle, Person, Robot, Wall, WorldSpec

POLICY = PolicyConfig(mask_size=16, human_channels=(4, 4, 4, 4), scan_beams=32)


def room(obstacles=(), people=(), goal=(5.0, 2.0), start=(1.0, 2.0, 0.0)) -> WorldSpec:
    corners = [(0, 0), (7, 0), (7, 4), (0, 4)]
    walls = [Wall(corners[i], corners[(i + 1) % 4]) for i in range(4)]
    robot = Robot(0, np.array(start), start=start[:2], goal=goal)
    return WorldSpec("room", walls, list(obstacles), list(people), [robot], (0, 0, 7, 4))


def make_env(spec: WorldSpec, max_steps: int = 200) -> EmbodiedRecognitionEnv:
    config = EnvConfig(max_steps=max_steps, camera_width=64, camera_height=48, policy=POLICY)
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
    scores = greedy.scores(pose, target, np.zeros((0, 2)), grid, np.zeros(grid.heights.shape),
                           grid.inflated(0.25))  # fmt: skip
    best = greedy.endpoints(pose)[int(np.argmax(scores))]
    assert predicted_visibility(grid, best[None, :2], target)[0, 0] == 1.0
    assert best[1] < pose[1]  # it moves right, away from the shelf's side
    velocity = runner.act(obs)[0]
    assert velocity[1] < 0.0 and velocity[0] > 0.0


def test_learned_policy_has_the_same_interface():
    env = make_env(room(), max_steps=5)
    _, path = run(env, LearnedPolicy(build_policy(POLICY), POLICY))
    assert path.shape == (6, 3)
