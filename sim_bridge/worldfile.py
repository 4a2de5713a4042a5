"""World files: a YAML scene (walls, polygons, obstacles, people, robots, an occupancy map) or a
reference to a scenario family, validated with messages that name the bad field.

A scene::

    name: my_lab
    map: maps/lab.yaml            # optional map_server map; its occupied boundaries become walls
    walls:
      - {start: [0, 0], end: [12, 0]}
    polygons:                     # closed wall outlines
      - {vertices: [[0, 0], [12, 0], [12, 12], [0, 12]], height: 2.5}
    obstacles:
      - {shape: rectangle, center: [5, 5], size: [2.0, 0.6], height: 0.5, yaw: 0.3}
    people:
      - {position: [3, 3], heading: 0.0}
      - {position: [6, 2], behaviour: walking, waypoints: [[6, 10], [6, 2]], speed: 1.0}
    robots:
      - {pose: [1, 1, 0], goal: [11, 11]}

or a scenario family::

    scenario: {family: 3, seed: 7, robots: 2}

Errors read like ``world.yaml: obstacles[2].shape: expected one of ['square', 'rectangle',
'round'], got 'triangle'``. Relative ``map`` paths are relative to the world file.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from seeknet_core.config import ConfigError, from_dict, help_field, load_yaml
from sim_bridge.entities import (
    Appearance,
    Markers,
    Obstacle,
    Person,
    Robot,
    Wall,
    WorldSpec,
)
from sim_bridge.geometry import segments_from_polygon
from sim_bridge.maps import load_map, map_walls
from sim_bridge.scenarios import build_scenario

Point = tuple[float, float]


def _positive(name: str, value: float) -> None:
    if not value > 0.0:
        raise ValueError(f"{name} must be > 0, got {value}")


@dataclass(frozen=True)
class WallEntry:
    """One wall segment."""

    start: Point = help_field((0.0, 0.0), "segment start (x, y), metres")
    end: Point = help_field((0.0, 0.0), "segment end (x, y), metres")
    height: float = help_field(2.5, "metres")

    def __post_init__(self) -> None:
        _positive("height", self.height)
        if self.start == self.end:
            raise ValueError("start and end are the same point")


@dataclass(frozen=True)
class PolygonEntry:
    """A closed wall outline."""

    vertices: list[Point] = help_field([], "at least 3 (x, y) vertices, metres, in order")
    height: float = help_field(2.5, "metres")

    def __post_init__(self) -> None:
        _positive("height", self.height)
        if len(self.vertices) < 3:
            raise ValueError(f"vertices: a polygon needs at least 3, got {len(self.vertices)}")


@dataclass(frozen=True)
class ObstacleEntry:
    """A square, rectangular or round obstacle."""

    shape: Literal["square", "rectangle", "round"] = help_field("square", "footprint shape")
    center: Point = help_field((0.0, 0.0), "(x, y), metres")
    size: Point = help_field(
        (1.0, 1.0), "(length, width) metres; (diameter, diameter) for round ones"
    )
    height: float = help_field(1.0, "metres; < 0.9 hides legs, > 1.9 hides whole people")
    yaw: float = help_field(0.0, "rotation, radians counter-clockwise")
    color: tuple[int, int, int] = help_field((90, 90, 90), "RGB 0-255")
    distractor: bool = help_field(False, "a person-like object that is not a person")

    def __post_init__(self) -> None:
        _positive("height", self.height)
        if min(self.size) <= 0.0:
            raise ValueError(f"size must be > 0, got {self.size}")
        if self.shape == "square" and not math.isclose(self.size[0], self.size[1]):
            raise ValueError(f"a square needs equal sides, got size {self.size}")
        if any(not 0 <= c <= 255 for c in self.color):
            raise ValueError(f"color must be RGB in 0..255, got {self.color}")


@dataclass(frozen=True)
class PersonEntry:
    """A standing or walking person."""

    position: Point = help_field((0.0, 0.0), "(x, y), metres")
    heading: float = help_field(0.0, "the way they face, radians")
    behaviour: Literal["standing", "walking"] = help_field("standing", "standing or walking")
    waypoints: list[Point] = help_field([], "walking: loop of (x, y) points, metres")
    speed: float = help_field(1.0, "walking: preferred speed, m/s")
    radius: float = help_field(0.22, "collision and LiDAR radius, metres")
    group: int = help_field(-1, "conversation group id, -1 for none")
    appearance: Appearance = help_field(Appearance(), "height, width, colours, arm pose")
    markers: Markers = help_field(Markers(), "screening markers")

    def __post_init__(self) -> None:
        _positive("radius", self.radius)
        if self.behaviour == "walking":
            if not self.waypoints:
                raise ValueError("waypoints: a walking person needs at least one")
            _positive("speed", self.speed)


@dataclass(frozen=True)
class RobotEntry:
    """A unicycle robot with a goal."""

    pose: tuple[float, float, float] = help_field((0.0, 0.0, 0.0), "(x, y, theta) m, m, rad")
    goal: Point = help_field((0.0, 0.0), "(x, y), metres")
    radius: float = help_field(0.2, "metres")
    max_linear_accel: float | None = help_field(None, "m/s^2; null for unlimited")
    max_angular_accel: float | None = help_field(None, "rad/s^2; null for unlimited")

    def __post_init__(self) -> None:
        _positive("radius", self.radius)
        for name in ("max_linear_accel", "max_angular_accel"):
            value = getattr(self, name)
            if value is not None:
                _positive(name, value)


@dataclass(frozen=True)
class ScenarioEntry:
    """A scenario family instead of a hand-written scene."""

    family: int = help_field(1, "1..6 (5 and 6 are held out)")
    seed: int = help_field(0, "layout seed, >= 0")
    robots: int = help_field(1, "number of robots")

    def __post_init__(self) -> None:
        if self.family not in range(1, 7):
            raise ValueError(f"family must be 1..6, got {self.family}")
        if self.seed < 0 or self.robots < 1:
            raise ValueError("seed must be >= 0 and robots >= 1")


@dataclass(frozen=True)
class WorldFile:
    """The top level of a world file."""

    name: str = help_field("world", "shown in pictures and logs")
    scenario: ScenarioEntry | None = help_field(None, "use a scenario family instead of a scene")
    map: str | None = help_field(None, "map_server YAML whose occupied boundaries become walls")
    map_wall_height: float = help_field(2.5, "height of walls made from the map, metres")
    walls: list[WallEntry] = help_field([], "wall segments")
    polygons: list[PolygonEntry] = help_field([], "closed wall outlines")
    obstacles: list[ObstacleEntry] = help_field([], "obstacles")
    people: list[PersonEntry] = help_field([], "people")
    robots: list[RobotEntry] = help_field([], "robots, in World.step action-row order")
    bounds: tuple[float, float, float, float] | None = help_field(
        None, "picture frame (x_min, y_min, x_max, y_max) m; default: fit everything"
    )

    def __post_init__(self) -> None:
        scene = self.map or self.walls or self.polygons or self.obstacles or self.people
        if self.scenario is not None and (scene or self.robots):
            raise ValueError("give either scenario or a scene (map/walls/.../robots), not both")
        if self.scenario is None and not self.robots:
            raise ValueError("robots: a scene needs at least one robot")


def parse_world(data: dict[str, Any], base_dir: Path = Path(".")) -> WorldSpec:
    """Validate a parsed world file and build its ``WorldSpec``.

    Raises:
        ConfigError: naming the dotted path of the bad field.
    """
    entry = from_dict(WorldFile, data)
    if entry.scenario is not None:
        s = entry.scenario
        return build_scenario(s.family, s.seed, n_robots=s.robots)
    walls = [Wall(w.start, w.end, w.height) for w in entry.walls]
    for polygon in entry.polygons:
        for a, b in segments_from_polygon(np.array(polygon.vertices)):
            walls.append(
                Wall((float(a[0]), float(a[1])), (float(b[0]), float(b[1])), polygon.height)
            )
    map_bounds = None
    if entry.map is not None:
        map_path = Path(entry.map)
        grid = load_map(map_path if map_path.is_absolute() else base_dir / map_path)
        walls += map_walls(grid, entry.map_wall_height)
        map_bounds = grid.bounds
    obstacles = [
        Obstacle(o.shape, o.center, o.size, o.height, o.yaw, o.color, o.distractor)
        for o in entry.obstacles
    ]
    people = [
        Person(
            id=index,
            position=np.array(p.position, dtype=float),
            heading=p.heading,
            appearance=copy.copy(p.appearance),
            radius=p.radius,
            behaviour=p.behaviour,
            waypoints=np.array(p.waypoints, dtype=float).reshape(-1, 2),
            preferred_speed=p.speed if p.behaviour == "walking" else 0.0,
            group=p.group,
            markers=copy.copy(p.markers),
        )
        for index, p in enumerate(entry.people)
    ]
    robots = [
        Robot(
            id=index,
            pose=np.array(r.pose, dtype=float),
            radius=r.radius,
            start=(r.pose[0], r.pose[1]),
            goal=r.goal,
            max_linear_accel=r.max_linear_accel,
            max_angular_accel=r.max_angular_accel,
        )
        for index, r in enumerate(entry.robots)
    ]
    bounds = entry.bounds or map_bounds or _fit_bounds(walls, obstacles, people, robots)
    return WorldSpec(entry.name, walls, obstacles, people, robots, bounds)


def load_world(path: str | Path) -> WorldSpec:
    """Read and validate a world file; errors start with the file name."""
    path = Path(path)
    data = load_yaml(path)
    try:
        return parse_world(data, path.parent)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from exc


def _fit_bounds(
    walls: list[Wall], obstacles: list[Obstacle], people: list[Person], robots: list[Robot]
) -> tuple[float, float, float, float]:
    points = [w.start for w in walls] + [w.end for w in walls]
    points += [o.center for o in obstacles] + [tuple(p.position) for p in people]
    points += [tuple(r.pose[:2]) for r in robots] + [r.goal for r in robots]
    xy = np.array(points, dtype=float)
    margin = 0.5
    return (
        float(xy[:, 0].min() - margin),
        float(xy[:, 1].min() - margin),
        float(xy[:, 0].max() + margin),
        float(xy[:, 1].max() + margin),
    )
