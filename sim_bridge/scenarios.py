"""The six scenario families, after the paper's training-scenario figure.

The figure shows grid worlds with black walls, square/rectangular/round obstacles, people
standing in the scene, a green start and a red goal. Each family here is one such layout; a seed
varies everything the figure leaves open: obstacle jitter, how many people stand where, facing
which way, how tall and how dressed, conversation groups (people facing each other, so they
occlude each other from outside), people walking waypoint loops, distractor objects with
person-like colours and heights, low furniture (0.4-0.8 m, hides legs) and tall shelves
(> 1.9 m, hides whole people), and each person's screening markers.

Families 1-4 are for training, 5 and 6 are held out (the paper reports on scenarios 5 and 6):

1. ``open_room``: a 10 x 10 m room, a few obstacles, scattered people and one group.
2. ``corridor``: an 18 x 4 m corridor with alcoves, benches, people along the walls, walkers.
3. ``clutter``: a 10 x 10 m room with a jittered grid of low boxes and tall shelves.
4. ``crowd``: a 12 x 12 m hall with several conversation groups and walkers.
5. ``office`` (held out): two rooms joined by a doorway to a corridor, shelves, people in all.
6. ``atrium`` (held out): an L-shaped hall with pillars, dense groups and walkers.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from seeknet_core.errors import UserError
from sim_bridge.entities import (
    RGB,
    Appearance,
    Markers,
    Obstacle,
    Person,
    Robot,
    Wall,
    WorldSpec,
)
from sim_bridge.geometry import point_in_obstacle, point_segment_vectors

TRAIN_FAMILIES = (1, 2, 3, 4)
HELD_OUT_FAMILIES = (5, 6)
FAMILY_NAMES = {
    1: "open_room",
    2: "corridor",
    3: "clutter",
    4: "crowd",
    5: "office",
    6: "atrium",
}

WALL_HEIGHT = 2.5  # metres; taller than anyone, so walls hide people completely
# Skin tones spanning light to dark (sRGB approximations of Fitzpatrick types I-VI).
SKIN_TONES: tuple[RGB, ...] = (
    (247, 214, 190),
    (234, 192, 160),
    (214, 160, 120),
    (180, 124, 88),
    (132, 88, 58),
    (84, 56, 38),
)
HAIR_COLOURS: tuple[RGB, ...] = (
    (25, 20, 18),
    (60, 40, 28),
    (110, 75, 45),
    (190, 150, 90),
    (150, 60, 30),
    (160, 160, 160),
)
TROUSER_COLOURS: tuple[RGB, ...] = (
    (35, 35, 45),
    (40, 55, 95),
    (90, 80, 65),
    (20, 20, 20),
    (110, 110, 115),
    (70, 45, 30),
)
OBSTACLE_COLOURS: tuple[RGB, ...] = ((70, 70, 75), (120, 95, 70), (150, 150, 155), (95, 60, 45))


@dataclass
class _Layout:
    """What a family is building, with the free-space checks used to place things."""

    rng: np.random.Generator
    walls: list[Wall] = field(default_factory=list)
    obstacles: list[Obstacle] = field(default_factory=list)
    people: list[Person] = field(default_factory=list)
    robots: list[Robot] = field(default_factory=list)
    reserved: list[tuple[float, float, float]] = field(default_factory=list)  # x, y, radius

    def room(self, x0: float, y0: float, x1: float, y1: float) -> None:
        """Four walls around the rectangle [x0, x1] x [y0, y1]."""
        corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        for k in range(4):
            self.wall(corners[k], corners[(k + 1) % 4])

    def wall(self, start: tuple[float, float], end: tuple[float, float]) -> None:
        self.walls.append(Wall(start, end, WALL_HEIGHT))

    def is_free(self, point: np.ndarray, radius: float) -> bool:
        """True if a disc of ``radius`` at ``point`` touches no wall, obstacle or reserved disc."""
        point = np.asarray(point, dtype=float)
        if self.walls:
            starts = np.array([w.start for w in self.walls], dtype=float)
            ends = np.array([w.end for w in self.walls], dtype=float)
            if point_segment_vectors(point[None], starts, ends)[1].min() < radius:
                return False
        for obstacle in self.obstacles:
            if point_in_obstacle(point, obstacle, margin=radius)[0]:
                return False
        for x, y, r in self.reserved:
            if math.hypot(point[0] - x, point[1] - y) < r + radius:
                return False
        return True

    def free_point(
        self, box: tuple[float, float, float, float], radius: float, tries: int = 200
    ) -> np.ndarray | None:
        """A uniformly drawn free point in box (x0, y0, x1, y1), or None after ``tries``."""
        x0, y0, x1, y1 = box
        for _ in range(tries):
            point = np.array([self.rng.uniform(x0, x1), self.rng.uniform(y0, y1)])
            if self.is_free(point, radius):
                return point
        return None

    def obstacle(
        self,
        shape: str,
        center: tuple[float, float],
        size: tuple[float, float],
        height: float,
        jitter: float = 0.3,
        yaw_jitter: float = 0.2,
        **kwargs: object,
    ) -> None:
        """An obstacle near ``center``: moved up to ``jitter`` m, turned up to ``yaw_jitter``."""
        base_yaw = float(kwargs.pop("yaw", 0.0))
        color = kwargs.pop("color", OBSTACLE_COLOURS[self.rng.integers(len(OBSTACLE_COLOURS))])
        for _ in range(20):  # re-jitter off reserved robot starts and goals; else leave it out
            cx = center[0] + self.rng.uniform(-jitter, jitter)
            cy = center[1] + self.rng.uniform(-jitter, jitter)
            yaw = base_yaw + self.rng.uniform(-yaw_jitter, yaw_jitter)
            candidate = Obstacle(shape, (cx, cy), size, height, yaw=yaw, color=color, **kwargs)  # type: ignore[arg-type]
            if not any(point_in_obstacle((x, y), candidate, r)[0] for x, y, r in self.reserved):
                self.obstacles.append(candidate)
                return

    def low_or_tall(self, center: tuple[float, float], jitter: float = 0.3) -> None:
        """A low box (hides legs) or a tall shelf (hides whole people), equally likely."""
        if self.rng.random() < 0.5:
            size = (self.rng.uniform(0.6, 1.4), self.rng.uniform(0.5, 0.9))
            self.obstacle("rectangle", center, size, self.rng.uniform(0.4, 0.8), jitter)
        else:
            size = (self.rng.uniform(0.8, 1.8), self.rng.uniform(0.4, 0.6))
            self.obstacle(
                "rectangle", center, size, self.rng.uniform(1.95, 2.3), jitter,
                yaw=float(self.rng.choice([0.0, math.pi / 2])),
            )  # fmt: skip

    def distractors(self, box: tuple[float, float, float, float], count: int) -> None:
        """Person-like objects: coat stands and mannequin columns in clothing/skin colours."""
        for _ in range(count):
            point = self.free_point(box, 0.35)
            if point is None:
                continue
            if self.rng.random() < 0.5:
                color = _shirt_colour(self.rng)
                size = (self.rng.uniform(0.3, 0.45),) * 2
                self.obstacle("round", tuple(point), size, self.rng.uniform(1.5, 1.9), 0.0,
                              color=color, distractor=True)  # fmt: skip
            else:
                color = SKIN_TONES[self.rng.integers(len(SKIN_TONES))]
                size = (self.rng.uniform(0.35, 0.5), self.rng.uniform(0.12, 0.2))
                self.obstacle("rectangle", tuple(point), size, self.rng.uniform(1.55, 1.85), 0.0,
                              yaw_jitter=math.pi, color=color, distractor=True)  # fmt: skip

    def person(
        self,
        position: np.ndarray,
        heading: float,
        group: int = -1,
        waypoints: np.ndarray | None = None,
        speed: float = 0.0,
    ) -> Person:
        appearance = _appearance(self.rng, gesturing=group >= 0 and self.rng.random() < 0.4)
        walking = waypoints is not None
        person = Person(
            id=len(self.people),
            position=np.asarray(position, dtype=float),
            heading=float(heading),
            appearance=appearance,
            radius=round(0.5 * appearance.shoulder_width + 0.02, 3),
            behaviour="walking" if walking else "standing",
            waypoints=np.zeros((0, 2)) if waypoints is None else np.asarray(waypoints, float),
            preferred_speed=speed,
            group=group,
            markers=Markers(
                cough=bool(self.rng.random() < 0.2),
                flush=bool(self.rng.random() < 0.15),
                mask_worn=bool(self.rng.random() < 0.35),
            ),
            walk_phase=float(self.rng.uniform(0.0, 2.0 * math.pi)),
        )
        self.people.append(person)
        self.reserved.append((person.position[0], person.position[1], person.radius))
        return person

    def standing(self, box: tuple[float, float, float, float], count: int) -> None:
        """``count`` people standing alone at free points of ``box``, facing anywhere."""
        for _ in range(count):
            point = self.free_point(box, 0.45)
            if point is not None:
                self.person(point, self.rng.uniform(-math.pi, math.pi))

    def group(self, box: tuple[float, float, float, float], size: int) -> None:
        """A conversation group: ``size`` people on a small circle, facing its centre."""
        ring = 0.45 + 0.12 * size
        centre = self.free_point(box, ring + 0.3)
        if centre is None:
            return
        group_id = 1 + max([p.group for p in self.people], default=-1)
        start = self.rng.uniform(0.0, 2.0 * math.pi)
        for k in range(size):
            angle = start + 2.0 * math.pi * k / size + self.rng.uniform(-0.25, 0.25)
            offset = ring * self.rng.uniform(0.85, 1.1)
            point = centre + offset * np.array([math.cos(angle), math.sin(angle)])
            if self.is_free(point, 0.25):
                facing = math.atan2(centre[1] - point[1], centre[0] - point[0])
                self.person(point, facing + self.rng.uniform(-0.3, 0.3), group=group_id)

    def walkers(self, box: tuple[float, float, float, float], count: int) -> None:
        """``count`` people walking loops through 2-4 free waypoints of ``box``."""
        for _ in range(count):
            start = self.free_point(box, 0.45)
            if start is None:
                continue
            points = [start]
            for _ in range(int(self.rng.integers(1, 4))):
                point = self.free_point(box, 0.4)
                if point is not None and np.hypot(*(point - points[-1])) > 2.0:
                    points.append(point)
            if len(points) < 2:
                continue
            waypoints = np.array(points[1:] + points[:1])
            self.reserved.extend((x, y, 0.3) for x, y in points[1:])  # keep the route open
            heading = math.atan2(*(waypoints[0] - start)[::-1])
            self.person(start, heading, waypoints=waypoints, speed=self.rng.uniform(0.6, 1.2))

    def robots_between(
        self,
        n_robots: int,
        start_box: tuple[float, float, float, float],
        goal_box: tuple[float, float, float, float],
    ) -> None:
        """Robot starts drawn in ``start_box``, goals in ``goal_box``, each kept free.

        Called before people are placed, so starts and goals are reserved for the robots.
        """
        for index in range(n_robots):
            start = self.free_point(start_box, 0.5, tries=500)
            goal = self.free_point(goal_box, 0.5, tries=500)
            if start is None or goal is None:
                raise UserError(f"no room for robot {index} of {n_robots} in this scenario")
            self.reserved.append((start[0], start[1], 0.6))
            self.reserved.append((goal[0], goal[1], 0.6))
            heading = math.atan2(goal[1] - start[1], goal[0] - start[0])
            self.robots.append(
                Robot(
                    id=index,
                    pose=np.array([start[0], start[1], heading]),
                    start=(float(start[0]), float(start[1])),
                    goal=(float(goal[0]), float(goal[1])),
                )
            )


def _shirt_colour(rng: np.random.Generator) -> RGB:
    """A saturated or muted clothing colour (random hue)."""
    hue = rng.uniform(0.0, 1.0)
    saturation = rng.uniform(0.3, 0.9)
    value = rng.uniform(0.35, 0.95)
    return _hsv_to_rgb(hue, saturation, value)


def _hsv_to_rgb(h: float, s: float, v: float) -> RGB:
    i = int(h * 6.0) % 6
    f = h * 6.0 - int(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    r, g, b = [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i]
    return (round(255 * r), round(255 * g), round(255 * b))


def _appearance(rng: np.random.Generator, gesturing: bool) -> Appearance:
    # Adult stature ~ N(1.70, 0.09) m (pooled adult heights, NCD-RisC 2016), clipped.
    height = float(np.clip(rng.normal(1.70, 0.09), 1.50, 1.95))
    return Appearance(
        height=round(height, 3),
        shoulder_width=round(float(np.clip(rng.normal(0.42, 0.035), 0.34, 0.50)), 3),
        skin=SKIN_TONES[rng.integers(len(SKIN_TONES))],
        hair=HAIR_COLOURS[rng.integers(len(HAIR_COLOURS))],
        shirt=_shirt_colour(rng),
        trousers=TROUSER_COLOURS[rng.integers(len(TROUSER_COLOURS))],
        arm_pose=float(rng.uniform(0.3, 1.2)) if gesturing else float(rng.uniform(0.0, 0.1)),
    )


# ---------------------------------------------------------------------- the six families


def _open_room(lay: _Layout, n_robots: int) -> tuple[float, float, float, float]:
    lay.room(0.0, 0.0, 10.0, 10.0)
    lay.robots_between(n_robots, (0.6, 0.6, 3.0, 3.0), (7.0, 7.0, 9.4, 9.4))
    lay.obstacle("square", (3.5, 6.5), (1.0, 1.0), lay.rng.uniform(0.8, 1.2))
    lay.obstacle("rectangle", (6.5, 3.5), (2.0, 0.6), lay.rng.uniform(0.4, 0.8), yaw=0.4)
    lay.obstacle("round", (5.0, 5.0), (0.8, 0.8), lay.rng.uniform(0.9, 1.1))
    lay.low_or_tall((7.5, 6.0))
    interior = (1.0, 1.0, 9.0, 9.0)
    lay.group(interior, int(lay.rng.integers(2, 4)))
    lay.standing(interior, int(lay.rng.integers(2, 5)))
    lay.walkers(interior, int(lay.rng.integers(0, 2)))
    lay.distractors(interior, int(lay.rng.integers(1, 3)))
    return (0.0, 0.0, 10.0, 10.0)


def _corridor(lay: _Layout, n_robots: int) -> tuple[float, float, float, float]:
    length, width = 18.0, 4.0
    # Corridor walls with two alcoves (1.5 m deep) on the north side.
    lay.wall((0.0, 0.0), (length, 0.0))
    lay.wall((length, 0.0), (length, width))
    lay.wall((0.0, width), (0.0, 0.0))
    north = [(length, width), (12.5, width), (12.5, width + 1.5), (10.0, width + 1.5),
             (10.0, width), (7.0, width), (7.0, width + 1.5), (4.5, width + 1.5),
             (4.5, width), (0.0, width)]  # fmt: skip
    for a, b in itertools.pairwise(north):
        lay.wall(a, b)
    lay.robots_between(n_robots, (0.5, 0.5, 2.0, 3.5), (16.0, 0.5, 17.5, 3.5))
    for x in (3.0, 9.0, 15.0):  # benches along the south wall: low, they hide legs
        lay.obstacle("rectangle", (x, 0.5), (1.6, 0.5), lay.rng.uniform(0.4, 0.55), 0.4, 0.05)
    lay.obstacle("round", (8.5, 3.2), (0.5, 0.5), lay.rng.uniform(1.0, 1.2), 0.5)  # a bin
    lay.low_or_tall((11.2, 5.0), jitter=0.1)
    lay.group((4.6, 3.5, 7.0, 5.4), int(lay.rng.integers(2, 4)))
    lay.group((10.0, 3.5, 12.5, 5.4), 2)
    lay.standing((2.0, 0.8, 16.0, 3.4), int(lay.rng.integers(1, 4)))
    lay.walkers((1.0, 0.6, 17.0, 3.4), int(lay.rng.integers(1, 4)))
    lay.distractors((2.0, 1.0, 16.0, 3.2), int(lay.rng.integers(1, 3)))
    return (0.0, 0.0, length, width + 1.5)


def _clutter(lay: _Layout, n_robots: int) -> tuple[float, float, float, float]:
    lay.room(0.0, 0.0, 10.0, 10.0)
    lay.robots_between(n_robots, (0.6, 0.6, 2.5, 9.4), (7.5, 0.6, 9.4, 9.4))
    for x in (3.0, 5.0, 7.0):
        for y in (2.0, 5.0, 8.0):
            if lay.rng.random() < 0.8:
                lay.low_or_tall((x, y), jitter=0.35)
    shape = lay.rng.choice(["round", "square"])
    size = (0.7, 0.7)
    lay.obstacle(str(shape), (4.0, 3.5), size, lay.rng.uniform(0.6, 1.2), 0.4)
    lay.obstacle("round", (6.0, 6.5), (0.6, 0.6), lay.rng.uniform(0.6, 1.2), 0.4)
    interior = (1.0, 1.0, 9.0, 9.0)
    lay.standing(interior, int(lay.rng.integers(3, 7)))
    lay.group(interior, 2)
    lay.walkers(interior, int(lay.rng.integers(0, 2)))
    lay.distractors(interior, int(lay.rng.integers(1, 4)))
    return (0.0, 0.0, 10.0, 10.0)


def _crowd(lay: _Layout, n_robots: int) -> tuple[float, float, float, float]:
    lay.room(0.0, 0.0, 12.0, 12.0)
    lay.robots_between(n_robots, (0.6, 0.6, 2.5, 2.5), (9.5, 9.5, 11.4, 11.4))
    lay.obstacle("round", (4.0, 8.0), (0.6, 0.6), 1.1, 0.4)
    lay.obstacle("square", (8.0, 4.0), (0.8, 0.8), lay.rng.uniform(0.5, 0.8), 0.4)
    interior = (1.5, 1.5, 10.5, 10.5)
    for _ in range(int(lay.rng.integers(2, 5))):
        lay.group(interior, int(lay.rng.integers(2, 6)))
    lay.standing(interior, int(lay.rng.integers(1, 4)))
    lay.walkers((0.8, 0.8, 11.2, 11.2), int(lay.rng.integers(2, 5)))
    lay.distractors(interior, int(lay.rng.integers(1, 3)))
    return (0.0, 0.0, 12.0, 12.0)


def _office(lay: _Layout, n_robots: int) -> tuple[float, float, float, float]:
    # Two 6 x 5 m rooms (south-west, south-east) with doorways onto a 12 x 3 m corridor (north).
    lay.room(0.0, 0.0, 12.0, 8.0)
    door_west = lay.rng.uniform(1.5, 4.0)
    door_east = lay.rng.uniform(7.5, 10.0)
    lay.wall((0.0, 5.0), (door_west, 5.0))
    lay.wall((door_west + 1.0, 5.0), (door_east, 5.0))
    lay.wall((door_east + 1.0, 5.0), (12.0, 5.0))
    lay.wall((6.0, 0.0), (6.0, 5.0))
    lay.robots_between(n_robots, (0.6, 0.6, 2.5, 2.5), (9.5, 0.6, 11.4, 2.5))
    lay.low_or_tall((3.5, 2.5), jitter=0.4)
    lay.obstacle("rectangle", (1.2, 4.2), (1.8, 0.45), lay.rng.uniform(1.95, 2.2), 0.2, 0.0)
    lay.obstacle("rectangle", (9.0, 3.0), (1.4, 0.8), lay.rng.uniform(0.7, 0.8), 0.4)  # desk
    lay.obstacle("round", (10.5, 4.0), (0.5, 0.5), lay.rng.uniform(0.45, 0.7), 0.3)
    lay.low_or_tall((6.0, 6.5), jitter=0.5)
    lay.standing((0.6, 0.6, 5.4, 4.4), int(lay.rng.integers(1, 4)))
    lay.standing((6.6, 0.6, 11.4, 4.4), int(lay.rng.integers(1, 4)))
    lay.group((0.8, 5.5, 11.2, 7.5), int(lay.rng.integers(2, 4)))
    lay.walkers((0.6, 5.4, 11.4, 7.6), int(lay.rng.integers(1, 3)))
    lay.distractors((0.6, 0.6, 11.4, 7.4), int(lay.rng.integers(1, 3)))
    return (0.0, 0.0, 12.0, 8.0)


def _atrium(lay: _Layout, n_robots: int) -> tuple[float, float, float, float]:
    # An L-shaped hall: 14 x 6 m along the south, 6 x 8 m up the east side.
    outline = [(0.0, 0.0), (14.0, 0.0), (14.0, 14.0), (8.0, 14.0), (8.0, 6.0), (0.0, 6.0)]
    for k in range(len(outline)):
        lay.wall(outline[k], outline[(k + 1) % len(outline)])
    lay.robots_between(n_robots, (0.6, 0.6, 2.5, 5.4), (8.6, 11.5, 13.4, 13.4))
    for x, y in ((4.0, 3.0), (7.0, 3.0), (11.0, 3.0), (11.0, 7.0), (11.0, 10.5)):
        diameter = lay.rng.uniform(0.5, 0.8)
        lay.obstacle("round", (x, y), (diameter, diameter), WALL_HEIGHT, 0.2, 0.0)  # pillars
    lay.low_or_tall((5.5, 1.0), jitter=0.3)
    lay.low_or_tall((9.5, 8.5), jitter=0.3)
    for box in ((1.0, 0.8, 7.5, 5.2), (8.8, 0.8, 13.2, 5.2), (8.8, 6.5, 13.2, 13.0)):
        for _ in range(int(lay.rng.integers(1, 3))):
            lay.group(box, int(lay.rng.integers(2, 5)))
    lay.standing((1.0, 0.8, 13.2, 5.2), int(lay.rng.integers(1, 4)))
    lay.walkers((0.8, 0.8, 13.2, 5.2), int(lay.rng.integers(1, 3)))
    lay.walkers((8.6, 0.8, 13.4, 13.2), int(lay.rng.integers(1, 3)))
    lay.distractors((1.0, 0.8, 13.2, 5.2), int(lay.rng.integers(1, 3)))
    return (0.0, 0.0, 14.0, 14.0)


_BUILDERS: dict[int, Callable[[_Layout, int], tuple[float, float, float, float]]] = {
    1: _open_room,
    2: _corridor,
    3: _clutter,
    4: _crowd,
    5: _office,
    6: _atrium,
}


def build_scenario(family: int, seed: int, n_robots: int = 1) -> WorldSpec:
    """Draw one world of a scenario family.

    Args:
        family: 1..6 (1-4 training, 5-6 held out).
        seed: any int; the same (family, seed, n_robots) always gives the same world.
        n_robots: robots to place, each with its own start and goal.

    Returns:
        The ``WorldSpec`` (walls, obstacles, people, robots, bounds) for ``World.from_spec``.

    Raises:
        UserError: for an unknown family or a robot count the layout cannot hold.
    """
    if isinstance(family, bool) or not isinstance(family, (int, np.integer)):
        raise UserError(f"scenario family must be an integer 1..6, got {family!r}")
    if family not in _BUILDERS:
        raise UserError(f"unknown scenario family {family}; choose one of 1..6 ({FAMILY_NAMES})")
    if n_robots < 1:
        raise UserError(f"n_robots must be >= 1, got {n_robots}")
    if seed < 0:
        raise UserError(f"scenario seed must be >= 0, got {seed}")
    # Family and seed both enter the stream, so seed 0 of family 1 and of family 2 differ.
    layout = _Layout(rng=np.random.default_rng([int(family), int(seed)]))
    bounds = _BUILDERS[int(family)](layout, n_robots)
    return WorldSpec(
        name=f"{FAMILY_NAMES[int(family)]}_s{seed}",
        walls=layout.walls,
        obstacles=layout.obstacles,
        people=layout.people,
        robots=layout.robots,
        bounds=bounds,
        family=int(family),
        seed=int(seed),
    )


# ---------------------------------------------------------------------- doorway partitions

DOOR_WIDTH = (0.9, 1.2)  # metres; the held-out office's doors are 1.0 m, common doors 0.8-1.2
_PARTITION_CLEARANCE = 0.7  # metres kept between the wall and every robot's start and goal


def add_doorway_partition(spec: WorldSpec, rng: np.random.Generator) -> WorldSpec | None:
    """``spec`` with a wall across the world between robot 0's start and goal, broken by one
    doorway (``DOOR_WIDTH``): the narrow passage between rooms that the training families lack
    and buildings have. A training augmentation (``EnvConfig.partition_probability``), not a
    family: the perception data and the held-out families are untouched.

    The wall runs across the whole ``bounds``, perpendicular to the start-goal direction, between
    30% and 70% of the way. Obstacles and standing people it would cut through are left out, and
    walkers whose loop crosses it outside the doorway; the remaining people are renumbered.

    Returns:
        The new spec, or None when no placement keeps every robot's start and goal
        ``_PARTITION_CLEARANCE`` from the wall with a free doorway. The doorway may still lead
        outside the building in odd layouts: callers check that the goal stays reachable.
    """
    start, goal = np.asarray(spec.robots[0].start), np.asarray(spec.robots[0].goal)
    axis = 0 if abs(goal[0] - start[0]) >= abs(goal[1] - start[1]) else 1  # the wall's normal
    across = 1 - axis
    low, high = sorted((float(start[axis]), float(goal[axis])))
    at = rng.uniform(low + 0.3 * (high - low), high - 0.3 * (high - low))
    ends = (spec.bounds[across], spec.bounds[across + 2])
    width = rng.uniform(*DOOR_WIDTH)

    def point(along: float, across_value: float) -> np.ndarray:
        out = np.empty(2)
        out[axis], out[across] = along, across_value
        return out

    for robot in spec.robots:
        if min(abs(robot.start[axis] - at), abs(robot.goal[axis] - at)) < _PARTITION_CLEARANCE:
            return None
    layout = _Layout(rng=rng, walls=list(spec.walls), obstacles=list(spec.obstacles))
    door = None
    for _ in range(40):
        centre = rng.uniform(ends[0] + 0.5 * width + 0.3, ends[1] - 0.5 * width - 0.3)
        if layout.is_free(point(at, centre), 0.5 * width) and all(
            layout.is_free(point(at + side, centre), 0.35) for side in (-0.7, 0.7)
        ):
            door = centre
            break
    if door is None:
        return None
    pieces = [(ends[0], door - 0.5 * width), (door + 0.5 * width, ends[1])]
    walls = [Wall(tuple(point(at, a)), tuple(point(at, b)), WALL_HEIGHT) for a, b in pieces]
    starts = np.array([w.start for w in walls])
    stops = np.array([w.end for w in walls])

    def cut(position: np.ndarray, radius: float) -> bool:
        distances = point_segment_vectors(np.atleast_2d(position), starts, stops)[1]
        return bool(distances.min() < radius)

    samples = np.concatenate([np.linspace(s, e, max(2, int(np.hypot(*(e - s)) / 0.05)))
                              for s, e in zip(starts, stops, strict=True)])  # fmt: skip
    obstacles = [o for o in spec.obstacles if not point_in_obstacle(samples, o, 0.1).any()]

    def crosses(person: Person) -> bool:
        if cut(person.position, person.radius + 0.25):
            return True
        if person.behaviour != "walking":
            return False
        loop = np.vstack([person.position, person.waypoints, person.position[None]])
        for a, b in itertools.pairwise(loop):
            if (a[axis] - at) * (b[axis] - at) < 0.0:  # the leg crosses the wall's line
                t = (at - a[axis]) / (b[axis] - a[axis])
                if abs(a[across] + t * (b[across] - a[across]) - door) > 0.5 * width - 0.3:
                    return True
        return bool(any(cut(w, 0.3) for w in person.waypoints))

    kept = [p for p in spec.people if not crosses(p)]
    people = [dataclasses.replace(p, id=index) for index, p in enumerate(kept)]
    return dataclasses.replace(
        spec, walls=[*spec.walls, *walls], obstacles=obstacles, people=people,
        name=f"{spec.name}_door",
    )  # fmt: skip
