"""World dynamics: unicycle motion, limits, collisions, bad commands, determinism, people."""

import math

import numpy as np
import pytest

from seeknet_core.errors import UserError
from sim_bridge.config import SimConfig
from sim_bridge.entities import Obstacle, Person, Robot, Wall, WorldSpec
from sim_bridge.world import CommandError, World


def _world(walls=(), obstacles=(), people=(), robots=None, **config) -> World:
    robots = robots if robots is not None else [Robot(0, np.array([0.0, 0.0, 0.0]))]
    spec = WorldSpec("test", list(walls), list(obstacles), list(people), robots, (-9, -9, 9, 9))
    return World.from_spec(spec, SimConfig(**config), seed=0)


def test_unicycle_straight_and_quarter_arc():
    world = _world()
    for _ in range(10):
        world.step([[1.0, 0.0]], dt=0.1)
    np.testing.assert_allclose(world.robots[0].pose, [1.0, 0.0, 0.0], atol=1e-12)
    assert world.time == pytest.approx(1.0)
    arc = _world()
    steps = 50
    for _ in range(steps):  # v = w = 1: a unit circle about (0, 1); a quarter turn ends at (1, 1)
        arc.step([[1.0, 1.0]], dt=(math.pi / 2) / steps)
    np.testing.assert_allclose(arc.robots[0].pose, [1.0, 1.0, math.pi / 2], atol=1e-9)


def test_commands_are_clamped_to_limits_and_acceleration():
    world = _world()
    world.step([[5.0, -3.0]], dt=0.1)
    np.testing.assert_allclose(world.robots[0].velocity, [1.0, -1.0])
    robot = Robot(0, np.array([0.0, 0.0, 0.0]), max_linear_accel=0.5, max_angular_accel=1.0)
    limited = _world(robots=[robot])
    limited.step([[1.0, 1.0]], dt=0.2)
    np.testing.assert_allclose(limited.robots[0].velocity, [0.1, 0.2])
    limited.step([[0.0, 0.0]], dt=0.1)
    np.testing.assert_allclose(limited.robots[0].velocity, [0.05, 0.1])


@pytest.mark.parametrize("bad", [[[math.nan, 0.0]], [[0.5, math.inf]], [[0.5, -math.inf]]])
def test_non_finite_commands_are_rejected_and_change_nothing(bad):
    world = _world()
    with pytest.raises(CommandError, match="finite"):
        world.step(bad)
    assert isinstance(CommandError("x"), ValueError) and isinstance(CommandError("x"), UserError)
    np.testing.assert_array_equal(world.robots[0].pose, [0.0, 0.0, 0.0])
    assert world.time == 0.0


def test_commands_for_unknown_robots_are_rejected():
    world = _world()
    with pytest.raises(CommandError, match="2 rows but the world has 1 robot"):
        world.step([[0.5, 0.0], [0.5, 0.0]])
    with pytest.raises(CommandError, match="shape"):
        world.step([0.5, 0.0, 1.0])
    with pytest.raises(CommandError, match="unknown robot id 7"):
        world.robot_index(7)
    with pytest.raises(CommandError, match="out of range"):
        world.scan(3)


def test_driving_into_a_wall_reports_it_and_stops_before_it():
    world = _world(walls=[Wall((1.0, -2.0), (1.0, 2.0)), Wall((-3.0, -2.0), (-3.0, 2.0))])
    events = []
    for _ in range(20):
        events += world.step([[1.0, 0.0]], dt=0.1)
    assert events, "the robot drove 2 m toward a wall 1 m away without touching it"
    first = events[0]
    assert (first.robot_id, first.kind, first.other_id) == (0, "wall", 0)
    assert first.position[0] > 0.8 - 1e-9  # contact: centre within one radius of x = 1
    x = world.robots[0].pose[0]
    assert x <= 0.8 + 1e-9 and x > 0.6  # stopped at the last free pose, never inside
    np.testing.assert_allclose(world.robots[0].velocity, [0.0, 0.0])
    # It can still back away: reverse is out of the action space, so turn around and leave.
    for _ in range(32):
        world.step([[0.0, 1.0]], dt=0.1)
    assert world.step([[1.0, 0.0]], dt=0.1) == []
    assert world.robots[0].pose[0] < x


def test_collisions_with_obstacle_person_and_robot_name_what_was_hit():
    box = Obstacle("square", (0.7, 0.0), (0.4, 0.4), 0.5)
    world = _world(obstacles=[box])
    kinds = {(e.kind, e.other_id) for _ in range(5) for e in world.step([[1.0, 0.0]])}
    assert kinds == {("obstacle", 0)}

    person = Person(42, np.array([0.7, 0.0]), 0.0, radius=0.25)
    world = _world(people=[person])
    kinds = {(e.kind, e.other_id) for _ in range(5) for e in world.step([[1.0, 0.0]])}
    assert kinds == {("person", 42)}

    robots = [Robot(3, np.array([0.0, 0.0, 0.0])), Robot(5, np.array([0.55, 0.0, math.pi]))]
    world = _world(robots=robots)
    events = world.step([[1.0, 0.0], [1.0, 0.0]], dt=0.1)
    assert {(e.robot_id, e.kind, e.other_id) for e in events} == {
        (3, "robot", 5),
        (5, "robot", 3),
    }
    assert all(e.time == pytest.approx(0.1) for e in events)


def test_round_obstacle_collision_uses_its_radius():
    pillar = Obstacle("round", (1.0, 0.0), (0.6, 0.6), 2.0)
    world = _world(obstacles=[pillar])
    while not world.step([[0.5, 0.0]], dt=0.05):
        assert world.time < 5.0
    assert world.robots[0].pose[0] == pytest.approx(0.5, abs=0.03)  # 1.0 - 0.3 - 0.2


def test_seeded_worlds_are_deterministic():
    config = SimConfig().lidar.__class__(noise_std=0.02, dropout=0.05)
    runs = []
    for _ in range(2):
        world = World.from_scenario(4, seed=11, config=SimConfig(lidar=config), n_robots=2)
        trace = []
        for k in range(40):
            world.step([[0.4, 0.3 * math.sin(k)], [0.3, -0.2]])
            trace.append(
                np.concatenate([world.scan_all().ravel(), *[p.position for p in world.people]])
            )
        runs.append(np.array(trace))
    np.testing.assert_array_equal(runs[0], runs[1])
    other = World.from_scenario(4, seed=12, n_robots=2)
    assert len(other.people) != len(World.from_scenario(4, seed=11, n_robots=2).people) or not (
        np.allclose(other.people[0].position, World.from_scenario(4, seed=11).people[0].position)
    )


def test_reset_restores_the_spec_and_reseeds():
    world = World.from_scenario(2, seed=3)
    start = [p.position.copy() for p in world.people]
    for _ in range(30):
        world.step([[0.5, 0.0]])
    world.reset(3)
    assert world.time == 0.0
    for person, position in zip(world.people, start, strict=True):
        np.testing.assert_array_equal(person.position, position)
    world.reset(4)
    assert world.spec.seed == 4


def test_walkers_follow_waypoints_and_avoid_each_other():
    # Two walkers swapping ends of a 6 m corridor, head on.
    walls = [Wall((-4.0, -1.5), (4.0, -1.5)), Wall((-4.0, 1.5), (4.0, 1.5))]
    a = Person(0, np.array([-3.0, 0.0]), 0.0, radius=0.25, behaviour="walking",
               waypoints=np.array([[3.0, 0.0], [-3.0, 0.0]]), preferred_speed=1.0)  # fmt: skip
    b = Person(1, np.array([3.0, 0.02]), math.pi, radius=0.25, behaviour="walking",
               waypoints=np.array([[-3.0, 0.02], [3.0, 0.02]]), preferred_speed=1.0)  # fmt: skip
    world = _world(walls=walls, people=[a, b], robots=[])
    a, b = world.people  # the world works on its own copy of the spec
    closest = np.inf
    for _ in range(100):
        world.step(np.zeros((0, 2)))
        closest = min(closest, float(np.hypot(*(a.position - b.position))))
        assert np.all(np.abs([a.position[1], b.position[1]]) < 1.5 - 0.2)  # stay off the walls
    assert closest > 0.45, f"walkers overlapped: closest centres {closest:.2f} m"
    assert a.position[0] > 2.0 or a.next_waypoint == 1  # a got to the far end
    assert a.next_waypoint == 1 and b.next_waypoint == 1
    assert abs(a.heading) > 0.0 or a.walk_phase > 0.0


def test_walkers_keep_clear_of_a_robot_in_their_way():
    route = np.array([[3.0, 0.0], [-3.0, 0.0]])
    walker = Person(0, np.array([-3.0, 0.0]), 0.0, radius=0.25, behaviour="walking",
                    waypoints=route, preferred_speed=0.8)  # fmt: skip
    world = _world(people=[walker], robots=[Robot(0, np.array([0.0, 0.05, 0.0]))])
    walker = world.people[0]
    events = [e for _ in range(80) for e in world.step([[0.0, 0.0]])]
    assert events == []
    assert walker.position[0] > 1.0  # it went round the robot, not stuck behind it


def test_standing_people_do_not_move():
    person = Person(0, np.array([1.0, 1.0]), 0.3)
    route = np.array([[2.0, 1.0], [-2.0, 1.0]])
    walker = Person(1, np.array([-2.0, 1.0]), 0.0, behaviour="walking",
                    waypoints=route, preferred_speed=1.0)  # fmt: skip
    world = _world(people=[person, walker], robots=[])
    person = world.people[0]
    for _ in range(30):
        world.step(np.zeros((0, 2)))
    np.testing.assert_array_equal(person.position, [1.0, 1.0])
    assert person.heading == 0.3


def test_a_walker_without_waypoints_is_a_clear_error():
    bad = Person(0, np.zeros(2), 0.0, behaviour="walking")
    with pytest.raises(UserError, match="person 0: a walking person needs waypoints"):
        _world(people=[bad])


def test_camera_delegates_to_the_renderer_module():
    world = _world()
    try:
        import sim_bridge.camera  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError):
            world.camera(0)
        return
    frame = world.camera(0)
    assert frame.rgb.shape == (world.config.camera.height, world.config.camera.width, 3)


def test_people_do_not_interpenetrate_in_a_busy_corridor():
    world = World.from_scenario(2, seed=0, n_robots=2)  # walkers squeezing past groups
    radii = np.array([p.radius for p in world.people])
    worst = np.inf
    for _ in range(300):
        world.step(np.zeros((2, 2)))
        xy = np.array([p.position for p in world.people])
        gaps = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1)) - radii[:, None] - radii
        np.fill_diagonal(gaps, np.inf)
        worst = min(worst, float(gaps.min()))
    assert worst > -0.03, f"two people overlapped by {-worst:.2f} m"


def test_a_blocked_walker_gives_up_on_its_waypoint():
    # The first waypoint is behind a wall the walker cannot get round: after stuck_timeout
    # seconds without progress it heads for the next one.
    wall = Wall((1.0, -3.0), (1.0, 3.0))
    route = np.array([[3.0, 0.0], [-3.0, 0.0]])
    walker = Person(0, np.array([0.0, 0.0]), 0.0, radius=0.25, behaviour="walking",
                    waypoints=route, preferred_speed=1.0)  # fmt: skip
    world = _world(walls=[wall], people=[walker], robots=[])
    walker = world.people[0]
    timeout = world.config.crowd.stuck_timeout
    for _ in range(round(timeout / 0.1) + 20):
        world.step(np.zeros((0, 2)))
        assert walker.position[0] < 1.0 - 0.2  # never through the wall
        if walker.next_waypoint == 1:
            break
    assert walker.next_waypoint == 1
    assert world.time > timeout - 1.0  # it did try for a while first
