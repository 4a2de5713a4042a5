"""World files (YAML, field-named errors) and ROS map_server maps as walls."""

import math
from pathlib import Path

import numpy as np
import pytest

from seeknet_core.config import ConfigError
from sim_bridge.config import LidarConfig, SimConfig
from sim_bridge.maps import OccupancyMap, load_map, map_segments
from sim_bridge.scenarios import build_scenario
from sim_bridge.world import World
from sim_bridge.worldfile import load_world, parse_world

ROOT = Path(__file__).resolve().parents[2]
MAPS = ROOT.parent / "shared" / "data" / "maps" / "nav2_bringup"

SCENE = {
    "name": "lab",
    "polygons": [{"vertices": [[0, 0], [6, 0], [6, 4], [0, 4]]}],
    "obstacles": [{"shape": "round", "center": [3, 2], "size": [0.6, 0.6], "height": 0.5}],
    "people": [
        {"position": [1, 3], "heading": 0.5},
        {"position": [5, 1], "behaviour": "walking", "waypoints": [[5, 3], [5, 1]], "speed": 0.8},
    ],
    "robots": [{"pose": [1, 1, 0], "goal": [5, 3]}],
}


def test_bench_world_file_matches_the_irsim_scene():
    spec = load_world(ROOT / "config" / "worlds" / "bench_irsim.yaml")
    assert (len(spec.walls), len(spec.obstacles), len(spec.people), len(spec.robots)) == (
        4,
        6,
        8,
        2,
    )
    assert {o.shape for o in spec.obstacles} == {"square", "rectangle", "round"}
    assert all(p.behaviour == "walking" for p in spec.people)
    assert spec.robots[1].goal == (11.0, 1.0)


def test_scene_builds_a_world_that_steps():
    spec = parse_world(SCENE)
    assert spec.name == "lab" and len(spec.walls) == 4
    walker = spec.people[1]
    assert walker.behaviour == "walking" and walker.preferred_speed == 0.8
    assert walker.waypoints.shape == (2, 2)
    world = World.from_spec(spec, seed=0)
    for _ in range(10):
        world.step([[0.2, 0.0]])
    assert world.people[1].position[1] > 1.0  # walking toward (5, 3)


def test_scenario_entry_is_the_scenario_family():
    spec = parse_world({"scenario": {"family": 2, "seed": 3, "robots": 2}})
    reference = build_scenario(2, 3, n_robots=2)
    assert spec.name == reference.name and len(spec.robots) == 2
    np.testing.assert_array_equal(
        [p.position for p in spec.people], [p.position for p in reference.people]
    )


def _with(path, value):
    data = {k: [dict(x) for x in v] if isinstance(v, list) else v for k, v in SCENE.items()}
    target = data
    *parents, last = path
    for key in parents:
        target = target[key]
    target[last] = value
    return data


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (("obstacles", 0, "shape"), "triangle", r"obstacles\[0\]\.shape: expected one of"),
        (("obstacles", 0, "height"), -1.0, r"obstacles\[0\]: height must be > 0"),
        (("obstacles", 0, "size"), [1, 1, 1], r"obstacles\[0\]\.size: expected 2 values"),
        (("people", 0, "position"), "here", r"people\[0\]\.position: expected a list"),
        (("people", 1, "waypoints"), [], r"people\[1\]: waypoints: a walking person needs"),
        (("people", 0, "behaviour"), "running", r"people\[0\]\.behaviour: expected one of"),
        (("people", 0, "hat"), True, r"people\[0\]\.hat: unknown field"),
        (("robots", 0, "radius"), 0.0, r"robots\[0\]: radius must be > 0"),
        (("robots", 0, "pose"), [1, "x", 0], r"robots\[0\]\.pose\[1\]: expected a number"),
        (("robots",), [], r"robots: a scene needs at least one robot"),
        (("robts",), [], r"robts: unknown field"),
    ],
)
def test_bad_fields_are_named_in_the_error(path, value, message):
    with pytest.raises(ConfigError, match=message):
        parse_world(_with(path, value))


def test_square_needs_equal_sides_and_scenario_excludes_a_scene():
    bad = _with(("obstacles", 0, "shape"), "square")
    bad["obstacles"][0]["size"] = [1.0, 2.0]
    with pytest.raises(ConfigError, match="a square needs equal sides"):
        parse_world(bad)
    with pytest.raises(ConfigError, match="either scenario or a scene"):
        parse_world({**SCENE, "scenario": {"family": 1}})
    with pytest.raises(ConfigError, match=r"scenario: family must be 1\.\.6, got 9"):
        parse_world({"scenario": {"family": 9}})


def test_world_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("walls: [unclosed\n")
    with pytest.raises(ConfigError, match=r"broken\.yaml: invalid YAML"):
        load_world(bad)
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text("robots: [{pose: [0, 0]}]\n")
    with pytest.raises(ConfigError, match=r"wrong\.yaml: robots\[0\]\.pose: expected 3 values"):
        load_world(wrong)
    with pytest.raises(ConfigError, match="no such file"):
        load_world(tmp_path / "missing.yaml")


# ---------------------------------------------------------------------- occupancy maps


def _occupied_at(grid: OccupancyMap, points: np.ndarray) -> np.ndarray:
    height, width = grid.occupied.shape
    col = np.floor((points[:, 0] - grid.origin[0]) / grid.resolution).astype(int)
    row = height - 1 - np.floor((points[:, 1] - grid.origin[1]) / grid.resolution).astype(int)
    inside = (row >= 0) & (row < height) & (col >= 0) & (col < width)
    out = np.zeros(len(points), dtype=bool)
    out[inside] = grid.occupied[row[inside], col[inside]]
    return out


@pytest.mark.parametrize("name", ["tb3_sandbox", "warehouse"])
def test_map_boundaries_separate_occupied_from_free(name):
    grid = load_map(MAPS / f"{name}.yaml")
    segments = map_segments(grid)
    assert grid.occupied.any() and len(segments) > 10
    start, end = segments[:, 0], segments[:, 1]
    edge = end - start
    assert np.all((np.abs(edge[:, 0]) < 1e-9) | (np.abs(edge[:, 1]) < 1e-9))  # axis-aligned
    # Pixel by pixel, each boundary has an occupied pixel on exactly one side.
    res = grid.resolution
    length = np.hypot(edge[:, 0], edge[:, 1])
    normal = np.stack([-edge[:, 1], edge[:, 0]], axis=1) / length[:, None]
    along = edge / length[:, None]
    for frac in (0.5 / (length / res), 1.0 - 0.5 / (length / res)):  # first and last pixel
        point = start + along * (frac * length)[:, None]
        left = _occupied_at(grid, point + 0.5 * res * normal)
        right = _occupied_at(grid, point - 0.5 * res * normal)
        assert np.all(left != right)
    # Runs are maximal: no horizontal segment ends where another on the same line starts.
    horizontal = np.abs(edge[:, 1]) < 1e-9
    ends = {(round(x, 6), round(y, 6)) for x, y in np.maximum(start, end)[horizontal]}
    starts = {(round(x, 6), round(y, 6)) for x, y in np.minimum(start, end)[horizontal]}
    assert not ends & starts
    x0, y0, x1, y1 = grid.bounds
    assert segments[..., 0].min() >= x0 - 1e-9 and segments[..., 0].max() <= x1 + 1e-9
    assert segments[..., 1].min() >= y0 - 1e-9 and segments[..., 1].max() <= y1 + 1e-9


def test_lidar_in_a_map_world_agrees_with_ray_marching_the_grid(tmp_path):
    grid = load_map(MAPS / "tb3_sandbox.yaml")
    world_file = tmp_path / "sandbox.yaml"
    robot = "{pose: [-2.0, -0.5, 0.3], goal: [0, 0]}"
    world_file.write_text(f"map: {MAPS / 'tb3_sandbox.yaml'}\nrobots:\n  - {robot}\n")
    spec = load_world(world_file)
    assert spec.bounds == grid.bounds
    config = SimConfig(lidar=LidarConfig(beams=72, fov=2 * math.pi, range_max=10.0))
    world = World.from_spec(spec, config, seed=0)
    assert not _occupied_at(grid, world.robots[0].pose[None, :2])[0]
    scan = world.scan(0)
    assert np.all(scan < 10.0)  # the sandbox is closed: every beam hits a wall
    x, y, theta = world.robots[0].pose
    steps = np.arange(0.0, 10.0, 0.0005)
    for beam, offset in enumerate(world.lidar_offsets):
        direction = np.array([math.cos(theta + offset), math.sin(theta + offset)])
        marched = steps[_occupied_at(grid, np.array([x, y]) + steps[:, None] * direction)][0]
        # The boundary lies between the last free and the first occupied 0.5 mm sample (a
        # coarser march misses rays that clip a pixel corner).
        assert abs(scan[beam] - marched) < 0.002, (beam, scan[beam], marched)


def test_map_file_errors_name_the_field(tmp_path):
    (tmp_path / "a.yaml").write_text("image: a.pgm\norigin: [0, 0, 0]\n")
    with pytest.raises(ConfigError, match="resolution: missing"):
        load_map(tmp_path / "a.yaml")
    (tmp_path / "b.yaml").write_text("image: none.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(ConfigError, match="image: cannot read"):
        load_map(tmp_path / "b.yaml")
    (tmp_path / "c.yaml").write_text("image: x.pgm\nresolution: 0.05\norigin: [0, 0]\n")
    with pytest.raises(ConfigError, match=r"origin: expected \[x, y, yaw\]"):
        load_map(tmp_path / "c.yaml")
