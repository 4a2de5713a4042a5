"""Planning: inflation, path fields, the subgoal state, and the local planner's safety rules."""

import math

import numpy as np
import pytest

from seeknet_core.config import ConfigError
from seeknet_core.errors import UserError
from seeknet_core.policy.network import PolicyConfig
from seeknet_core.policy.planning import (
    GridMap,
    LocalPlanner,
    PathField,
    PlannerConfig,
    corridor_blocked,
    policy_state,
    subgoal_state,
)
from seeknet_core.policy.safety import SafetyConfig


def walled_grid() -> GridMap:
    """8 x 5 m at 0.1 m: border walls and a wall at x = 4 m with a 1 m gap at y 0.5-1.5 m."""
    heights = np.zeros((50, 80), np.float32)
    heights[[0, -1], :] = 2.5
    heights[:, [0, -1]] = 2.5
    heights[15:, 40] = 2.5
    return GridMap(0.0, 0.0, 0.1, heights)


def test_inflation_is_exact_and_keeps_a_robot_sized_gap_open():
    heights = np.zeros((20, 20), np.float32)
    heights[:, 4] = heights[:, 11] = 1.0  # walls 0.7 m apart (centres), a 0.6 m free gap
    grid = GridMap(0.0, 0.0, 0.1, heights)
    blocked = grid.inflated(0.25)
    # Cells 7 and 8 are 0.3 m from both walls: free; cells 5, 6, 9, 10 (0.1-0.2 m) blocked.
    np.testing.assert_array_equal(blocked[10, 4:12], [1, 1, 1, 0, 0, 1, 1, 1])


def test_path_field_measures_the_way_around_a_wall():
    grid = walled_grid()
    goal = np.array([6.0, 4.0])
    field = PathField(grid, goal, PlannerConfig())
    start = np.array([2.0, 4.0])
    straight = np.hypot(*(goal - start))
    # Down to the gap at y ~ 1 m and back up: about 2 * hypot(2, 3) m, far more than 4 m.
    assert field.distance(start) > straight + 2.5
    assert field.distance(goal) < 0.1
    # The field is continuous: a 5 cm step changes it by at most about 5 cm.
    steps = np.stack([np.linspace(2.0, 3.0, 21), np.full(21, 4.0)], 1)
    assert np.abs(np.diff(field.distance(steps))).max() < 0.08


def two_gap_grid(narrow_cells: int) -> GridMap:
    """8 x 5 m at 0.1 m: a wall at x = 4 m with a narrow gap at y ~ 3.5 m (``narrow_cells``
    free cells between the wall's cells) and a 1 m doorway at y 0.5-1.5 m."""
    grid = walled_grid()
    heights = grid.heights.copy()
    heights[35 : 35 + narrow_cells, 40] = 0.0
    return GridMap(0.0, 0.0, 0.1, heights)


def test_narrow_passages_cost_more_to_steer_through_but_stay_open():
    start, goal = np.array([2.0, 3.5]), np.array([6.0, 3.5])
    # A 0.6 m gap (cell centres 0.7 m apart): open at 0.25 m inflation, 0.05 m of slack a
    # side in the safety layer's 0.5 m corridor.
    grid = two_gap_grid(6)
    plain = PathField(grid, goal, PlannerConfig())
    averse = PathField(grid, goal, PlannerConfig(narrow_weight=20.0))
    np.testing.assert_array_equal(plain.blocked, averse.blocked)
    np.testing.assert_array_equal(plain.length, averse.length)  # path lengths unchanged
    assert plain.distance(start) < 4.5  # straight through the gap (8-connected: 4.24 m)
    assert plain.descend(start, 1.5)[1] > 3.0  # steers through the gap
    assert averse.descend(start, 1.5)[1] < 3.0  # steers down to the doorway instead
    # A 1 m doorway at the same place has no narrow cells on its centre line.
    wide = PathField(two_gap_grid(10), goal, PlannerConfig(narrow_weight=20.0))
    assert wide.descend(start, 1.5)[1] > 3.0
    # The only way through stays a way: costly, never blocked.
    heights = grid.heights.copy()
    heights[5:16, 40] = 2.5  # the doorway closed
    alone = PathField(GridMap(0.0, 0.0, 0.1, heights), goal, PlannerConfig(narrow_weight=20.0))
    assert np.isfinite(alone.cost[grid.cell(start)[0], grid.cell(start)[1]])
    assert alone.descend(start, 1.5)[1] > 3.0
    with pytest.raises(ConfigError, match="narrow_weight"):
        PlannerConfig(narrow_weight=-1.0)


def test_subgoal_lies_down_the_path_toward_the_gap():
    grid = walled_grid()
    field = PathField(grid, np.array([6.0, 4.0]), PlannerConfig())
    subgoal = field.descend(np.array([2.0, 4.0]), 2.5)
    assert subgoal[1] < 3.0  # heads down toward the gap, not straight at the goal
    assert 1.5 < np.hypot(*(subgoal - [2.0, 4.0])) <= 2.6
    near = field.descend(np.array([5.9, 3.9]), 2.5)
    np.testing.assert_allclose(near, [6.0, 4.0])  # the goal itself when it is nearer


def test_path_lookups_interpolate_between_cell_centres_and_clamp_outside_the_grid():
    grid = walled_grid()
    field = PathField(grid, np.array([6.0, 4.0]), PlannerConfig())
    table = field._length_filled
    centre = grid.centre(20, 30)
    assert field.distance(centre) == table[20, 30]
    assert isinstance(field.distance(centre), np.float64)  # a scalar for one point
    between = centre + np.array([0.05, 0.0])  # midway to the next column's centre
    assert field.distance(between) == pytest.approx(0.5 * (table[20, 30] + table[20, 31]))
    assert field.distance(np.array([-5.0, -5.0])) == table[0, 0]  # clamped to the corner
    points = np.stack([np.linspace(0.5, 7.5, 12), np.full(12, 2.0)], 1).reshape(3, 4, 2)
    values = field.distance(points)
    assert values.shape == (3, 4)
    np.testing.assert_array_equal(values[1], field.distance(points[1]))


def test_descent_takes_the_first_lowest_neighbour_in_row_major_order():
    # A reference walk with np.argmin over each 3x3 window (its first minimum) on random
    # integer fields, which have many ties.
    rng = np.random.default_rng(2)
    grid = walled_grid()
    field = PathField(grid, np.array([6.0, 4.0]), PlannerConfig())
    rows, cols = field._cost_filled.shape
    for _ in range(20):
        field._cost_filled = rng.integers(0, 6, (rows, cols)).astype(np.float64)
        start = rng.uniform([0.2, 0.2], [7.8, 4.8])
        r, c = (int(v) for v in grid.cell(start))
        travelled = 0.0
        cost = field._cost_filled
        while travelled < 1.5:
            r0, c0 = max(r - 1, 0), max(c - 1, 0)
            window = cost[r0 : r + 2, c0 : c + 2]
            flat = int(np.argmin(window))
            nr, nc = r0 + flat // window.shape[1], c0 + flat % window.shape[1]
            if cost[nr, nc] >= cost[r, c]:
                break
            travelled += math.hypot(nr - r, nc - c) * grid.resolution
            r, c = nr, nc
        got = field.descend(start, 1.5)
        if np.hypot(*(field.goal - start)) > travelled and field.cost[r, c] != 0.0:
            np.testing.assert_array_equal(got, grid.centre(r, c))


def test_subgoal_state_is_in_the_robot_frame():
    pose = np.array([1.0, 2.0, math.pi / 2])  # facing +y
    state = subgoal_state(np.array([0.5, -0.2]), pose, np.array([1.0, 4.0]), 7.0,
                          np.array([3.0, 2.0]), goal_scale=10.0)  # fmt: skip
    np.testing.assert_allclose(
        state, [0.5, -0.2, 0.2, 0.0, 0.7, 0.0, -0.2, 0.2], atol=1e-6
    )  # subgoal 2 m ahead; goal 2 m to the right


def test_policy_state_without_a_map_uses_the_straight_line():
    config = PolicyConfig(subgoal_lookahead=2.5)
    pose, goal = np.array([0.0, 0.0, 0.0]), np.array([10.0, 0.0])
    state = policy_state(config, np.zeros(2), pose, goal, None)
    np.testing.assert_allclose(state[2:5], [0.25, 0.0, 1.0], atol=1e-6)
    paper = policy_state(PolicyConfig(goal_input="goal"), np.zeros(2), pose, goal, None)
    np.testing.assert_allclose(paper[2:4], [1.0, 0.0], atol=1e-6)  # observation.robot_state


def test_occupancy_round_trip_and_bad_grids():
    grid = walled_grid()
    back = GridMap.from_occupancy(grid.to_occupancy(), 80, 50, 0.1)
    np.testing.assert_array_equal(back.heights > 0, grid.heights > 0)
    unknown = np.full(4, -1, np.int8)
    assert (GridMap.from_occupancy(unknown, 2, 2, 0.1).heights > 0).all()
    with pytest.raises(UserError, match="cells"):
        GridMap.from_occupancy(np.zeros(5, np.int8), 2, 2, 0.1)
    with pytest.raises(UserError, match="resolution"):
        GridMap.from_occupancy(np.zeros(4, np.int8), 2, 2, 0.0)


def test_local_planner_never_drives_into_the_safety_corridor():
    grid = walled_grid()
    field = PathField(grid, np.array([7.0, 2.5]), PlannerConfig())
    planner = LocalPlanner()
    # A return 0.3 m straight ahead: the safety layer would stop any forward motion.
    points = np.array([[0.3, y] for y in np.linspace(-0.3, 0.3, 13)])
    command = planner.choose(np.array([1.0, 2.5, 0.0]), field, points)
    assert command[0] == 0.0 and command[1] != 0.0  # it turns in place
    assert corridor_blocked(points, np.zeros((1, 3)), SafetyConfig())[0]
    # Free space: it drives toward the goal.
    command = planner.choose(np.array([1.0, 2.5, 0.0]), field, np.zeros((0, 2)))
    assert command[0] > 0.5


def test_local_planner_yields_to_a_walker_crossing_its_path():
    grid = walled_grid()
    field = PathField(grid, np.array([7.0, 2.5]), PlannerConfig())
    planner = LocalPlanner()
    pose = np.array([1.0, 2.5, 0.0])
    free = planner.choose(pose, field, np.zeros((0, 2)))
    # A walker 1 m ahead and 1 m to the left, crossing at 1 m/s toward the robot's path.
    walker = np.array([[1.0, 1.0, 0.0, -1.0]])
    yielded = planner.choose(pose, field, np.zeros((0, 2)), movers=walker)
    assert yielded[0] < free[0]


def test_local_planner_turns_out_of_a_dead_lock_beside_a_person():
    # Open floor, the goal 3 m straight ahead, a standing person 0.65 m ahead and 0.2 m to the
    # right: the safety corridor closes the straight way, driving around scores below
    # standing, and turning costs heading. The planner stood still here for good (or dithered
    # with small turns); it must turn to a drivable heading and get past within 4 s.
    heights = np.zeros((50, 80), np.float32)
    heights[[0, -1], :] = 2.5
    heights[:, [0, -1]] = 2.5
    field = PathField(GridMap(0.0, 0.0, 0.1, heights), np.array([4.0, 3.0]), PlannerConfig())
    angles = np.linspace(0.0, 2.0 * math.pi, 48, endpoint=False)
    for person_y in (2.75, 2.8, 2.85):
        surface = np.array([1.65, person_y]) + 0.22 * np.stack([np.cos(angles), np.sin(angles)], 1)
        planner, pose, previous = LocalPlanner(), np.array([1.0, 3.0, 0.0]), np.zeros(2)
        for _ in range(40):
            c, s = math.cos(pose[2]), math.sin(pose[2])
            d = surface - pose[:2]
            points = np.stack([c * d[:, 0] + s * d[:, 1], c * d[:, 1] - s * d[:, 0]], 1)
            points = points[points[:, 0] > 0.0]  # the half-plane LiDAR
            previous = planner.choose(pose, field, points, previous)
            assert not corridor_blocked(points, np.zeros((1, 3)), SafetyConfig())[0] or (
                previous[0] == 0.0
            )
            pose = pose + 0.1 * np.array([previous[0] * c, previous[0] * s, previous[1]])
            if pose[0] > 2.3:
                break
        assert pose[0] > 2.3, f"stuck at {pose} beside a person at y = {person_y}"
        assert np.linalg.norm(surface - pose[:2], axis=1).min() > 0.2  # never touched them
