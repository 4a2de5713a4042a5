"""The doorway partition augmentation: one wall across the world with one door, nothing cut."""

import dataclasses

import numpy as np
import pytest

import seeknet_core.policy.env as env_module
from seeknet_core.config import ConfigError
from seeknet_core.policy.env import EmbodiedRecognitionEnv, EnvConfig, GroundTruthView
from seeknet_core.policy.surrogate import provisional_surrogate
from sim_bridge.entities import Wall
from sim_bridge.geometry import point_in_obstacle, point_segment_vectors
from sim_bridge.scenarios import DOOR_WIDTH, add_doorway_partition, build_scenario


def partitioned(family: int, seed: int):
    spec = build_scenario(family, seed)
    for attempt in range(20):
        out = add_doorway_partition(spec, np.random.default_rng([seed, attempt]))
        if out is not None:
            return spec, out
    pytest.fail(f"no partition for family {family} seed {seed}")


@pytest.mark.parametrize("family", [1, 2, 3, 4])
def test_one_wall_with_one_door_between_start_and_goal(family):
    spec, out = partitioned(family, 3)
    new = out.walls[len(spec.walls) :]
    assert out.walls[: len(spec.walls)] == spec.walls and len(new) == 2
    (a_start, a_end), (b_start, _) = [(np.array(w.start), np.array(w.end)) for w in new]
    assert DOOR_WIDTH[0] <= np.hypot(*(b_start - a_end)) <= DOOR_WIDTH[1]
    axis = 0 if a_start[0] == a_end[0] else 1  # the coordinate the wall holds fixed
    start, goal = out.robots[0].start[axis], out.robots[0].goal[axis]
    assert min(start, goal) < a_start[axis] < max(start, goal)


@pytest.mark.parametrize("family", [1, 2, 3, 4])
def test_nothing_is_cut_and_people_are_renumbered(family):
    spec, out = partitioned(family, 5)
    new = out.walls[len(spec.walls) :]
    starts = np.array([w.start for w in new])
    ends = np.array([w.end for w in new])
    samples = np.concatenate([np.linspace(s, e, 200) for s, e in zip(starts, ends, strict=True)])
    for obstacle in out.obstacles:
        assert not point_in_obstacle(samples, obstacle).any()
    for person in out.people:
        assert point_segment_vectors(person.position[None], starts, ends)[1].min() > person.radius
    assert [p.id for p in out.people] == list(range(len(out.people)))
    assert len(out.people) <= len(spec.people) and len(out.obstacles) <= len(spec.obstacles)
    # The drawn world itself is untouched (people are copied, not renumbered in place).
    assert [p.id for p in spec.people] == list(range(len(spec.people)))
    assert build_scenario(family, 5).walls == spec.walls


def test_the_same_rng_gives_the_same_partition():
    spec = build_scenario(1, 7)
    one = add_doorway_partition(spec, np.random.default_rng(11))
    two = add_doorway_partition(spec, np.random.default_rng(11))
    assert one is not None and two is not None and one.walls == two.walls


def test_the_environment_partitions_reachable_worlds_only_when_asked():
    view = GroundTruthView(provisional_surrogate())
    plain = EmbodiedRecognitionEnv(EnvConfig(), view)
    doors = EmbodiedRecognitionEnv(EnvConfig(partition_probability=1.0), view)
    partitions = 0
    for seed in range(8):
        plain.reset(seed, 2)
        doors.reset(seed, 2)
        assert not plain.partitioned
        assert len(plain.world.walls) == len(build_scenario(2, seed).walls)
        partitions += doors.partitioned
        assert np.isfinite(doors.path_distance()).all()
        assert len(doors.world.walls) == len(plain.world.walls) + 2 * doors.partitioned
    assert partitions >= 6
    with pytest.raises(ConfigError, match="partition_probability"):
        EnvConfig(partition_probability=1.5)


def test_a_partition_that_cuts_the_goal_off_is_dropped(monkeypatch):
    def closed(spec, rng):  # a wall right across the room, no door
        x = 0.5 * (spec.robots[0].start[0] + spec.robots[0].goal[0])
        wall = Wall((x, spec.bounds[1]), (x, spec.bounds[3]), 2.5)
        return dataclasses.replace(spec, walls=[*spec.walls, wall])

    monkeypatch.setattr(env_module, "add_doorway_partition", closed)
    env = EmbodiedRecognitionEnv(EnvConfig(partition_probability=1.0),
                                 GroundTruthView(provisional_surrogate()))  # fmt: skip
    env.reset(0, 1)
    assert not env.partitioned and np.isfinite(env.path_distance()).all()
    assert len(env.world.walls) == len(build_scenario(1, 0).walls)
