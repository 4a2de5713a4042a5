"""The things a simulated world holds: walls, obstacles, people and robots.

Plain mutable records shared by the dynamics, the LiDAR, the camera renderer, the ground truth
and the top-down pictures. Units: metres, radians, seconds; the world frame is ``map`` with
x forward/east, y left/north, z up (REP-103), headings counter-clockwise from +x.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

RGB = tuple[int, int, int]

ObstacleShape = Literal["square", "rectangle", "round"]
PersonBehaviour = Literal["standing", "walking"]


@dataclass
class Wall:
    """A wall segment from ``start`` to ``end`` (metres), ``height`` tall, drawn with ``color``."""

    start: tuple[float, float]
    end: tuple[float, float]
    height: float = 2.5
    color: RGB = (200, 196, 188)


@dataclass
class Obstacle:
    """A solid prism standing on the floor.

    ``size`` is (length along the obstacle's local x, width along local y) for squares and
    rectangles, (diameter, diameter) for round ones. ``height`` decides what it hides: a 0.5 m
    box hides legs, a 2 m shelf hides a whole person. ``distractor`` marks objects made to look
    person-like (a coat stand, a mannequin-coloured column) that must not be labelled as people.
    """

    shape: ObstacleShape
    center: tuple[float, float]
    size: tuple[float, float]
    height: float
    yaw: float = 0.0
    color: RGB = (90, 90, 90)
    distractor: bool = False

    @property
    def radius(self) -> float:
        """Radius of a round obstacle (metres)."""
        return 0.5 * self.size[0]

    def corners(self) -> np.ndarray:
        """(4, 2) corners of a square/rectangle in the world frame, counter-clockwise."""
        half_l, half_w = 0.5 * self.size[0], 0.5 * self.size[1]
        local = np.array(
            [[half_l, half_w], [-half_l, half_w], [-half_l, -half_w], [half_l, -half_w]]
        )
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return local @ np.array([[c, s], [-s, c]]) + np.asarray(self.center)


@dataclass
class Appearance:
    """How a person looks: sizes in metres, colours as RGB in 0-255."""

    height: float = 1.72
    shoulder_width: float = 0.44
    skin: RGB = (224, 172, 140)
    hair: RGB = (50, 35, 25)
    shirt: RGB = (40, 90, 170)
    trousers: RGB = (40, 40, 50)
    arm_pose: float = 0.0  # radians of arm swing away from the body, e.g. gesturing


@dataclass
class Markers:
    """Hidden screening markers (issue 7): what visual screeners try to observe."""

    cough: bool = False
    flush: bool = False
    mask_worn: bool = False


@dataclass
class Person:
    """A person: a circle of ``radius`` for collisions and LiDAR, a figure for the camera.

    Walking people follow ``waypoints`` (K, 2) in a loop at ``preferred_speed``; standing people
    keep ``position`` and ``heading`` (the way they face). ``group`` ties people in conversation.
    """

    id: int
    position: np.ndarray
    heading: float
    appearance: Appearance = field(default_factory=Appearance)
    radius: float = 0.22
    behaviour: PersonBehaviour = "standing"
    waypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    preferred_speed: float = 0.0
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    next_waypoint: int = 0
    group: int = -1
    markers: Markers = field(default_factory=Markers)
    walk_phase: float = 0.0  # radians; legs and arms swing with it while walking


@dataclass
class Robot:
    """A unicycle robot: pose (x, y, theta), commanded and actual (v, w), its goal and sensors.

    Limits follow the paper's action space: v in [0, 1] m/s, w in [-1, 1] rad/s.
    """

    id: int
    pose: np.ndarray  # (3,) x, y, theta
    radius: float = 0.2
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))  # (v, w) actual
    start: tuple[float, float] = (0.0, 0.0)
    goal: tuple[float, float] = (0.0, 0.0)
    v_limits: tuple[float, float] = (0.0, 1.0)
    w_limits: tuple[float, float] = (-1.0, 1.0)
    max_linear_accel: float | None = None  # m/s^2; None = unlimited
    max_angular_accel: float | None = None  # rad/s^2; None = unlimited
    color: RGB = (230, 230, 235)


CollisionKind = Literal["wall", "obstacle", "person", "robot"]


@dataclass(frozen=True)
class CollisionEvent:
    """A robot touching something during a step.

    ``other_id`` indexes ``World.walls`` / ``World.obstacles`` for walls and obstacles, and is
    the ``Person.id`` / ``Robot.id`` for people and robots. ``position`` is the robot's (x, y)
    in metres where the contact was detected (the pose it tried to move to); ``time`` the sim
    time in seconds at the end of the step.
    """

    robot_id: int
    kind: CollisionKind
    other_id: int
    position: tuple[float, float]
    time: float


@dataclass
class WorldSpec:
    """Everything needed to build a World: what ``scenarios.build_scenario`` and world files make.

    ``bounds`` (x_min, y_min, x_max, y_max) in metres frames the top-down pictures. ``family``
    is the scenario family (0 for hand-written or loaded worlds) and ``seed`` the seed it was
    drawn with.
    """

    name: str
    walls: list[Wall]
    obstacles: list[Obstacle]
    people: list[Person]
    robots: list[Robot]
    bounds: tuple[float, float, float, float]
    family: int = 0
    seed: int | None = None
