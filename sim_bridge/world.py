"""The simulated world: unicycle robots among walls, obstacles and people.

``World.step`` advances people (social force, ``crowd.py``) and robots (unicycle kinematics),
then checks every robot against the same segments and circles its LiDAR sees and reports
contacts as ``CollisionEvent`` records. Static geometry is flattened into arrays once per reset;
dynamic state lives in the ``Person`` and ``Robot`` records, which the camera renderer, the
ground truth and the pictures read.

Bad commands are rejected, not dropped: ``step`` raises ``CommandError`` (a ``ValueError`` and a
``UserError``) for a NaN or infinite velocity, a wrong array shape or a robot index that does
not exist, and the world is left unchanged.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import numpy as np

from seeknet_core.errors import UserError
from sim_bridge import lidar
from sim_bridge.config import SimConfig
from sim_bridge.crowd import SocialForceCrowd
from sim_bridge.entities import (
    CollisionEvent,
    Obstacle,
    Person,
    Robot,
    Wall,
    WorldSpec,
)
from sim_bridge.geometry import KIND_WALL, StaticGeometry

# One gait cycle (two steps) per ~1.4 m: typical adult step length ~0.7 m.
_STRIDE_LENGTH = 1.4


class CommandError(UserError, ValueError):
    """A velocity command that cannot be applied (NaN/inf, wrong shape, unknown robot)."""


class World:
    """A world of walls, obstacles, people and robots, stepped in fixed or given time steps.

    Attributes:
        walls: list of ``Wall``.
        obstacles: list of ``Obstacle``.
        people: list of ``Person`` (positions and velocities are updated in place each step).
        robots: list of ``Robot``; ``World.step`` takes one (v, w) row per robot, in this order.
        time: simulated seconds since the last reset.
        config: the ``SimConfig``.
        rng: the ``numpy.random.Generator`` for sensor noise, reseeded by ``reset(seed)``.
        spec: the ``WorldSpec`` of the current episode (name, bounds, family, seed).
        static: the ``StaticGeometry`` arrays of walls and obstacles.
    """

    def __init__(
        self,
        make_spec: Callable[[int], WorldSpec],
        config: SimConfig | None = None,
        seed: int | None = None,
    ) -> None:
        """Build a world whose episodes come from ``make_spec(seed)``; see ``from_spec``."""
        self.config = config if config is not None else SimConfig()
        self._make_spec = make_spec
        self.rng = np.random.default_rng(seed)
        self.reset(seed)

    @classmethod
    def from_spec(
        cls, spec: WorldSpec, config: SimConfig | None = None, seed: int | None = None
    ) -> World:
        """A world that restarts from (a deep copy of) ``spec`` on every reset."""
        return cls(lambda _seed: copy.deepcopy(spec), config, seed)

    @classmethod
    def from_scenario(
        cls,
        family: int,
        seed: int = 0,
        config: SimConfig | None = None,
        n_robots: int = 1,
    ) -> World:
        """A world of scenario ``family`` (1..6); each ``reset(seed)`` draws a new layout."""
        from sim_bridge.scenarios import build_scenario

        return cls(lambda s: build_scenario(family, s, n_robots=n_robots), config, seed)

    # ------------------------------------------------------------------ episode state

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode.

        Args:
            seed: seeds ``rng`` and, for scenario worlds, the layout. ``None`` draws the next
                seed from the current ``rng`` (deterministic after a seeded reset).
        """
        if seed is None:
            seed = int(self.rng.integers(2**31))
        self.rng = np.random.default_rng(seed)
        spec = self._make_spec(seed)
        self.spec = spec
        self.walls: list[Wall] = spec.walls
        self.obstacles: list[Obstacle] = spec.obstacles
        self.people: list[Person] = spec.people
        self.robots: list[Robot] = spec.robots
        self.time = 0.0
        self.step_count = 0
        self._validate_spec()
        for person in self.people:
            person.position = np.asarray(person.position, dtype=float).copy()
            person.velocity = np.asarray(person.velocity, dtype=float).copy()
            person.waypoints = np.asarray(person.waypoints, dtype=float).reshape(-1, 2)
        for robot in self.robots:
            robot.pose = np.asarray(robot.pose, dtype=float).copy()
            robot.velocity = np.asarray(robot.velocity, dtype=float).copy()
        self.static = StaticGeometry.build(self.walls, self.obstacles)
        self._lidar = lidar.LidarCaster(
            self.config.lidar, self.static.seg_start, self.static.seg_end
        )
        self._cache_arrays()
        self._scan_cache: tuple[int, np.ndarray] | None = None

    def _validate_spec(self) -> None:
        ids = [p.id for p in self.people]
        if len(set(ids)) != len(ids):
            raise UserError(f"person ids must be unique, got {ids}")
        robot_ids = [r.id for r in self.robots]
        if len(set(robot_ids)) != len(robot_ids):
            raise UserError(f"robot ids must be unique, got {robot_ids}")
        for person in self.people:
            if person.behaviour == "walking" and len(person.waypoints) == 0:
                raise UserError(f"person {person.id}: a walking person needs waypoints")

    def _cache_arrays(self) -> None:
        """Per-episode constant arrays (limits, radii, who walks) so step() stays vectorised."""
        robots, people = self.robots, self.people
        v_limits = np.array([r.v_limits for r in robots], dtype=float).reshape(-1, 2)
        w_limits = np.array([r.w_limits for r in robots], dtype=float).reshape(-1, 2)
        self._command_low = np.stack([v_limits[:, 0], w_limits[:, 0]], axis=1)
        self._command_high = np.stack([v_limits[:, 1], w_limits[:, 1]], axis=1)
        self._accel_limits = np.array(
            [
                [
                    np.inf if r.max_linear_accel is None else r.max_linear_accel,
                    np.inf if r.max_angular_accel is None else r.max_angular_accel,
                ]
                for r in robots
            ]
        ).reshape(-1, 2)
        self._accel_limited = bool(np.isfinite(self._accel_limits).any())
        self._robot_radii = np.array([r.radius for r in robots], dtype=float)
        self._person_radii = np.array([p.radius for p in people], dtype=float)
        self._walking = np.array([p.behaviour == "walking" for p in people], dtype=bool)
        self._walker_indices = np.flatnonzero(self._walking).tolist()
        self._best_target_distance = np.full(len(people), np.inf)
        self._stalled_for = np.zeros(len(people))
        self._pref_speed = np.array([p.preferred_speed for p in people], dtype=float)
        self._targets = np.array(
            [
                p.waypoints[p.next_waypoint % len(p.waypoints)] if len(p.waypoints) else p.position
                for p in people
            ],
            dtype=float,
        ).reshape(-1, 2)
        n_static = len(self.static.circle_radius)
        n_people, n_robots = len(people), len(robots)
        # Discs (LiDAR and collisions): round obstacles, then people, then robots; a robot
        # ignores its own disc.
        self._disc_radii = np.concatenate(
            [self.static.circle_radius, self._person_radii, self._robot_radii]
        )
        self._crowd = SocialForceCrowd(
            self.config.crowd,
            self._person_radii,
            self._pref_speed,
            self._walking,
            self._robot_radii,
            self.static.seg_start,
            self.static.seg_end,
            self.static.circle_center,
            self.static.circle_radius,
        )
        self._seg_edge = self.static.seg_end - self.static.seg_start
        self._seg_inv_len_sq = 1.0 / np.maximum((self._seg_edge**2).sum(axis=1), 1e-12)
        self._exclude = np.zeros((n_robots, n_static + n_people + n_robots), dtype=bool)
        self._exclude[np.arange(n_robots), n_static + n_people + np.arange(n_robots)] = True
        self._exclude_twice = np.concatenate([self._exclude, self._exclude])
        # What each clearance column is, for collision events: (kind, id).
        self._segment_labels = [
            ("wall" if kind == KIND_WALL else "obstacle", int(owner))
            for kind, owner in zip(
                self.static.segment_kind.tolist(), self.static.segment_owner.tolist(), strict=True
            )
        ]
        self._disc_labels = (
            [("obstacle", int(owner)) for owner in self.static.circle_owner.tolist()]
            + [("person", p.id) for p in people]
            + [("robot", r.id) for r in robots]
        )
        self._robot_radii_twice = np.concatenate([self._robot_radii, self._robot_radii])[:, None]

    # ------------------------------------------------------------------ dynamics

    def step(self, actions: Any, dt: float | None = None) -> list[CollisionEvent]:
        """Advance the world by ``dt`` seconds.

        Args:
            actions: (N, 2) commanded (v m/s, w rad/s), one row per robot in ``robots`` order.
                Values are clamped to each robot's limits and acceleration limits.
            dt: step in seconds (default ``config.dt``).

        Returns:
            The contacts of this step, one event per (robot, thing touched) pair.

        Raises:
            CommandError: for a wrong shape or a non-finite value; nothing is changed.
        """
        dt = self.config.dt if dt is None else float(dt)
        if not dt > 0.0:
            raise CommandError(f"dt must be > 0 seconds, got {dt}")
        commands = self._check_actions(actions)

        # Robots: clamp to limits, then to the acceleration limits, then integrate exactly.
        poses = np.array([r.pose for r in self.robots], dtype=float).reshape(-1, 3)
        previous = np.array([r.velocity for r in self.robots], dtype=float).reshape(-1, 2)
        applied = np.minimum(np.maximum(commands, self._command_low), self._command_high)
        if self._accel_limited:
            change = self._accel_limits * dt
            applied = np.minimum(np.maximum(applied, previous - change), previous + change)
        v, w = applied[:, 0], applied[:, 1]
        new_poses = unicycle_step(poses, v, w, dt)

        # People react to the robots' current positions.
        robot_velocities = (previous[:, 0] * np.exp(1j * poses[:, 2])).view(np.float64)
        people_xy = self._step_people(poses[:, :2], robot_velocities.reshape(-1, 2), dt)

        events, revert = self._collisions(poses[:, :2], new_poses[:, :2], people_xy)
        if self.config.stop_on_collision and revert.any():
            new_poses[revert] = poses[revert]
            v[revert] = 0.0
            w[revert] = 0.0
        for i, robot in enumerate(self.robots):  # rows of fresh arrays: safe to hand out
            robot.pose = new_poses[i]
            robot.velocity = applied[i]
        self.time += dt
        self.step_count += 1
        return [
            CollisionEvent(robot_id, kind, other, position, self.time)
            for robot_id, kind, other, position in events
        ]

    def _check_actions(self, actions: Any) -> np.ndarray:
        n = len(self.robots)
        try:
            commands = np.asarray(actions, dtype=float)
        except (TypeError, ValueError) as exc:
            raise CommandError(f"actions must be a numeric (N, 2) array: {exc}") from exc
        if commands.shape == (2,) and n == 1:
            commands = commands[None, :]
        if commands.ndim != 2 or commands.shape[1] != 2:
            raise CommandError(f"actions must have shape ({n}, 2) [v, w], got {commands.shape}")
        if commands.shape[0] != n:
            raise CommandError(
                f"actions has {commands.shape[0]} rows but the world has {n} robot(s); "
                f"row i commands robots[i] (ids {[r.id for r in self.robots]})"
            )
        if not np.isfinite(commands).all():
            row, col = np.argwhere(~np.isfinite(commands))[0]
            raise CommandError(
                f"robot {self.robots[row].id}: command {'vw'[col]} is {commands[row, col]}; "
                "velocities must be finite numbers"
            )
        return commands

    def _step_people(
        self, robot_xy: np.ndarray, robot_velocities: np.ndarray, dt: float
    ) -> np.ndarray:
        """Move the walkers; returns (P, 2) everyone's positions after the step."""
        people = self.people
        positions = np.array([p.position for p in people], dtype=float).reshape(-1, 2)
        if not self._walker_indices:
            return positions
        velocities = np.array([p.velocity for p in people], dtype=float)
        new_pos, new_vel = self._crowd.step(
            positions,
            velocities,
            self._targets,
            robot_xy,
            robot_velocities,
            dt,
        )
        speeds = np.hypot(new_vel[:, 0], new_vel[:, 1])
        headings = np.arctan2(new_vel[:, 1], new_vel[:, 0]).tolist()
        turning = (speeds > 0.05).tolist()  # below this a walker keeps facing the same way
        phase_step = (2.0 * np.pi * dt / _STRIDE_LENGTH * speeds).tolist()
        crowd = self.config.crowd
        to_target = np.hypot(*(new_pos - self._targets).T)
        # A walker that has not got 0.1 m closer to its waypoint for stuck_timeout seconds
        # (blocked by a group, say) gives up on it and heads for the next one.
        progressed = to_target < self._best_target_distance - 0.1
        self._best_target_distance = np.where(progressed, to_target, self._best_target_distance)
        self._stalled_for = np.where(progressed, 0.0, self._stalled_for + dt)
        reached = (to_target < crowd.waypoint_tolerance) | (
            self._stalled_for > crowd.stuck_timeout
        )
        self._best_target_distance[reached] = np.inf
        self._stalled_for[reached] = 0.0
        reached = reached.tolist()
        for i in self._walker_indices:
            person = people[i]
            person.position = new_pos[i]
            person.velocity = new_vel[i]
            if turning[i]:
                person.heading = headings[i]
            person.walk_phase = (person.walk_phase + phase_step[i]) % (2.0 * np.pi)
            if reached[i]:
                person.next_waypoint = (person.next_waypoint + 1) % len(person.waypoints)
                self._targets[i] = person.waypoints[person.next_waypoint]
        return new_pos

    def _clearances(
        self, new_xy: np.ndarray, old_xy: np.ndarray, people_xy: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Signed clearances (metres, negative = overlap) of the robots' discs.

        Rows are the N robots at ``new_xy``, then the N robots at ``old_xy``, all measured
        against the other robots at ``new_xy``.

        Returns:
            (2N, S) to the static segments and (2N, C + P + R) to the discs: round obstacles,
            then people, then robots (a robot's own disc reads inf).
        """
        xy = np.concatenate([new_xy, old_xy])
        radii = self._robot_radii_twice
        x, y = xy[:, 0:1], xy[:, 1:2]
        static = self.static
        wx = x - static.seg_start[:, 0]
        wy = y - static.seg_start[:, 1]
        u = (wx * self._seg_edge[:, 0] + wy * self._seg_edge[:, 1]) * self._seg_inv_len_sq
        np.clip(u, 0.0, 1.0, out=u)
        dx = wx - u * self._seg_edge[:, 0]
        dy = wy - u * self._seg_edge[:, 1]
        to_segments = np.sqrt(dx * dx + dy * dy) - radii
        cx = np.concatenate([static.circle_center[:, 0], people_xy[:, 0], new_xy[:, 0]])
        cy = np.concatenate([static.circle_center[:, 1], people_xy[:, 1], new_xy[:, 1]])
        to_discs = np.sqrt((x - cx) ** 2 + (y - cy) ** 2) - self._disc_radii - radii
        to_discs[self._exclude_twice] = np.inf
        return to_segments, to_discs

    def _collisions(
        self, old_xy: np.ndarray, new_xy: np.ndarray, people_xy: np.ndarray
    ) -> tuple[list[tuple[int, str, int, tuple[float, float]]], np.ndarray]:
        """Contacts at the new robot positions, and which robots must stay put.

        A robot is stopped when its new position is in contact and deeper in contact than
        before (so a robot a walker bumped into can still drive away).
        """
        n = len(self.robots)
        if n == 0:
            return [], np.zeros(0, dtype=bool)
        to_segments, to_discs = self._clearances(new_xy, old_xy, people_xy)
        worst = np.minimum(to_segments.min(axis=1, initial=np.inf), to_discs.min(axis=1))
        new_worst, old_worst = worst[:n], worst[n:]
        touching = new_worst < 0.0
        if not touching.any():
            return [], touching
        revert = touching & (new_worst < old_worst)
        # (robot, kind, id) per contact; a box touched on two edges is one contact.
        contacts: dict[tuple[int, str, int], None] = {}
        rows, cols = np.nonzero(to_segments[:n] < 0.0)
        for row, col in zip(rows.tolist(), cols.tolist(), strict=True):
            contacts[(row, *self._segment_labels[col])] = None
        rows, cols = np.nonzero(to_discs[:n] < 0.0)
        for row, col in zip(rows.tolist(), cols.tolist(), strict=True):
            contacts[(row, *self._disc_labels[col])] = None
        positions = new_xy.tolist()
        events = [
            (self.robots[row].id, kind, other, (positions[row][0], positions[row][1]))
            for row, kind, other in contacts
        ]
        return events, revert

    # ------------------------------------------------------------------ sensors

    def scan_all(self) -> np.ndarray:
        """(R, beams) float32 LiDAR ranges of every robot for the current state.

        Computed once per step (noise drawn once) and cached; ``scan(i)`` returns row ``i``.
        """
        if self._scan_cache is not None and self._scan_cache[0] == self.step_count:
            return self._scan_cache[1]
        cfg = self.config.lidar
        if not self.robots:
            return np.zeros((0, cfg.beams), dtype=np.float32)
        poses = np.array([r.pose for r in self.robots], dtype=float)
        static = self.static
        people_xy = np.array([p.position for p in self.people], dtype=float).reshape(-1, 2)
        centers = np.concatenate([static.circle_center, people_xy, poses[:, :2]])
        ranges = self._lidar.cast(
            poses[:, :2],
            poses[:, 2],
            centers,
            self._disc_radii,
            self._exclude,
        )
        scans = lidar.corrupt(ranges, cfg, self.rng)
        self._scan_cache = (self.step_count, scans)
        return scans

    @property
    def lidar_offsets(self) -> np.ndarray:
        """(beams,) beam angles relative to the robot heading, radians (``lidar.beam_offsets``)."""
        return self._lidar.offsets

    def scan(self, robot_index: int) -> np.ndarray:
        """(beams,) float32 ranges of robot ``robot_index`` (see ``sim_bridge.lidar``)."""
        self._check_index(robot_index)
        return self.scan_all()[robot_index].copy()

    def camera(self, robot_index: int) -> Any:
        """Robot ``robot_index``'s camera frame: ``sim_bridge.camera.render`` of this world."""
        self._check_index(robot_index)
        from sim_bridge import camera  # the renderer is heavy and optional for LiDAR-only use

        return camera.render(self, robot_index, self.config.camera, self.rng)

    def _check_index(self, robot_index: int) -> None:
        if not 0 <= robot_index < len(self.robots):
            raise CommandError(
                f"robot index {robot_index} out of range: "
                f"the world has {len(self.robots)} robot(s)"
            )

    def robot_index(self, robot_id: int) -> int:
        """Position in ``robots`` of the robot with id ``robot_id``."""
        for index, robot in enumerate(self.robots):
            if robot.id == robot_id:
                return index
        raise CommandError(f"unknown robot id {robot_id}; known ids {[r.id for r in self.robots]}")


def unicycle_step(poses: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    """Exact unicycle integration over ``dt`` with constant (v, w).

    The robot moves along a circular arc; its displacement is the chord, of length
    ``v dt sinc(w dt / 2)`` in the direction ``theta + w dt / 2`` (straight lines included).

    Args:
        poses: (N, 3) x, y (metres), theta (radians).
        v: (N,) linear velocities, m/s.
        w: (N,) angular velocities, rad/s.
        dt: seconds.

    Returns:
        (N, 3) poses after the step, theta wrapped to (-pi, pi].
    """
    half_turn = 0.5 * dt * w
    straight = half_turn == 0.0
    sinc = (np.sin(half_turn) + straight) / (half_turn + straight)  # sin(x) / x, 1 at x = 0
    heading = poses[:, 2] + half_turn
    out = np.empty_like(poses)
    out[:, 0] = poses[:, 0] + v * dt * sinc * np.cos(heading)
    out[:, 1] = poses[:, 1] + v * dt * sinc * np.sin(heading)
    turned = heading + half_turn
    out[:, 2] = np.arctan2(np.sin(turned), np.cos(turned))
    return out
