"""The six scenario families: valid layouts, seeded variety, held-out split, bad input."""

import math

import numpy as np
import pytest

from seeknet_core.errors import UserError
from sim_bridge.geometry import point_in_obstacle, point_segment_vectors
from sim_bridge.scenarios import HELD_OUT_FAMILIES, TRAIN_FAMILIES, build_scenario
from sim_bridge.world import World


def _clearance_ok(spec, point, radius):
    starts = np.array([w.start for w in spec.walls], float)
    ends = np.array([w.end for w in spec.walls], float)
    if point_segment_vectors(np.asarray(point, float)[None], starts, ends)[1].min() < radius:
        return False
    return not any(point_in_obstacle(point, o, radius)[0] for o in spec.obstacles)


@pytest.mark.parametrize("family", [1, 2, 3, 4, 5, 6])
def test_every_family_builds_a_valid_world(family):
    for seed in range(3):
        spec = build_scenario(family, seed, n_robots=2)
        assert spec.family == family and spec.seed == seed
        assert spec.walls and spec.obstacles and len(spec.people) >= 3
        assert len(spec.robots) == 2
        for robot in spec.robots:
            assert _clearance_ok(spec, robot.pose[:2], robot.radius + 0.2)
            assert _clearance_ok(spec, robot.goal, robot.radius + 0.2)
            assert math.hypot(robot.goal[0] - robot.start[0], robot.goal[1] - robot.start[1]) > 3
        for person in spec.people:
            assert _clearance_ok(spec, person.position, person.radius)
        positions = np.array([p.position for p in spec.people])
        radii = np.array([p.radius for p in spec.people])
        gaps = np.hypot(*(positions[:, None] - positions[None]).transpose(2, 0, 1))
        gaps -= radii[:, None] + radii[None, :]
        np.fill_diagonal(gaps, np.inf)
        assert gaps.min() >= 0.0, "two people overlap"
        x0, y0, x1, y1 = spec.bounds
        assert all(x0 <= p.position[0] <= x1 and y0 <= p.position[1] <= y1 for p in spec.people)
        # A fresh world starts with no contact at all.
        assert World.from_spec(spec).step(np.zeros((2, 2))) == []


def test_split_is_four_train_two_held_out():
    assert TRAIN_FAMILIES == (1, 2, 3, 4) and HELD_OUT_FAMILIES == (5, 6)


def test_same_seed_same_world_other_seed_other_people():
    a, b = build_scenario(3, 5), build_scenario(3, 5)
    assert [p.appearance for p in a.people] == [p.appearance for p in b.people]
    np.testing.assert_array_equal([p.position for p in a.people], [p.position for p in b.people])
    assert [o.center for o in a.obstacles] == [o.center for o in b.obstacles]
    c = build_scenario(3, 6)
    assert [o.center for o in a.obstacles] != [o.center for o in c.obstacles]  # jitter
    assert [p.appearance for p in a.people] != [p.appearance for p in c.people]


def test_seeds_vary_people_and_cover_the_occlusion_cases():
    specs = [build_scenario(family, seed) for family in (1, 2, 3, 4) for seed in range(6)]
    counts = {len(s.people) for s in specs}
    assert len(counts) >= 4
    people = [p for s in specs for p in s.people]
    heights = np.array([p.appearance.height for p in people])
    assert heights.min() >= 1.5 and heights.max() <= 1.95 and heights.std() > 0.05
    assert len({p.appearance.skin for p in people}) >= 4
    assert len({p.appearance.shirt for p in people}) > len(people) // 2
    assert any(p.appearance.arm_pose > 0.3 for p in people)  # someone gestures
    assert any(p.behaviour == "walking" for p in people)
    assert any(p.markers.cough for p in people) and any(p.markers.mask_worn for p in people)
    assert not all(p.markers.cough for p in people)
    obstacles = [o for s in specs for o in s.obstacles]
    assert any(0.4 <= o.height <= 0.8 and not o.distractor for o in obstacles)  # hides legs
    assert any(o.height > 1.9 and not o.distractor for o in obstacles)  # hides whole people
    distractors = [o for o in obstacles if o.distractor]
    assert distractors and all(1.4 <= o.height <= 1.95 for o in distractors)


def test_conversation_groups_face_their_centre():
    spec = build_scenario(4, 2)
    groups = {}
    for person in spec.people:
        if person.group >= 0:
            groups.setdefault(person.group, []).append(person)
    assert groups and any(len(members) >= 2 for members in groups.values())
    for members in groups.values():
        centre = np.mean([p.position for p in members], axis=0)
        for person in members:
            if len(members) < 2:
                continue
            to_centre = math.atan2(*(centre - person.position)[::-1])
            off = abs((person.heading - to_centre + math.pi) % (2 * math.pi) - math.pi)
            assert off < 1.2


def test_walkers_have_loops_of_free_waypoints():
    walkers = [
        (s, p)
        for s in (build_scenario(f, k) for f in (2, 4, 6) for k in range(3))
        for p in s.people
        if p.behaviour == "walking"
    ]
    assert walkers
    for spec, person in walkers:
        assert len(person.waypoints) >= 2 and 0.6 <= person.preferred_speed <= 1.2
        for waypoint in person.waypoints:
            assert _clearance_ok(spec, waypoint, 0.3)


@pytest.mark.parametrize(
    ("family", "message"), [(0, "unknown scenario family 0"), (7, "1..6"), ("1", "integer")]
)
def test_unknown_family_is_a_clear_error(family, message):
    with pytest.raises(UserError, match=message):
        build_scenario(family, 0)


def test_bad_seed_and_robot_count_are_clear_errors():
    with pytest.raises(UserError, match="seed must be >= 0"):
        build_scenario(1, -1)
    with pytest.raises(UserError, match="n_robots must be >= 1"):
        build_scenario(1, 0, n_robots=0)
