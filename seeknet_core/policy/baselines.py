"""Controllers with one interface: the learned policy and the baselines it is compared with.

Every controller has ``reset(n_robots, seed)`` and ``act(obs, context) -> (R, 2)`` (v m/s,
w rad/s): ``obs`` is the policy observation dict (leading robot axis) and ``context`` a
:class:`ControlContext` (poses, goals, a map, targets). The simulator fills the context from the
world (:func:`context_from_env`); the ROS node from its inputs.

- ``Passive``: does not move.
- ``RandomPath``: random (v, w) from the policy's action grid, each held for ``hold`` steps.
- ``ShortestPath``: follows the shortest path to the goal on the known map (Yang et al. 2019's
  oracle-like baseline): the cost-to-go field of Dijkstra's algorithm from the goal (exact
  shortest paths; A* with a zero heuristic expands to the same paths) on the occupancy grid
  inflated by the robot radius, steered by pure pursuit of a point ``lookahead`` metres ahead.
- ``GreedyView``: a greedy next-best-view planner. Each step it rolls every action of the grid
  forward for ``horizon`` seconds (unicycle), drops endpoints in inflated obstacles, and scores
  each endpoint by the predicted confidence of the targets seen from there (line-of-sight
  visibility on the height map -> the confidence surrogate) plus the progress along the
  cost-to-go field; with no target it is ShortestPath. Its greediness (one step of look-ahead)
  is the paper's stated limitation of such planners.
- ``LearnedPolicy``: the trained SeekNet network (deterministic by default).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from seeknet_core.errors import UserError
from seeknet_core.policy.network import PolicyConfig, SeekNetPolicy
from seeknet_core.policy.safety import SafetyConfig, obstacle_ahead
from seeknet_core.policy.surrogate import ConfidenceSurrogate

CAMERA_HEIGHT = 1.1  # metres; sim_bridge.config.CameraConfig.mount_height default
PERSON_HEIGHT = 1.72  # metres; sim_bridge.entities.Appearance.height default
PERSON_HALF_WIDTH = 0.22  # metres; half the default shoulder width


@dataclass(frozen=True)
class GridMap:
    """A 2.5D height map of the static world: ``heights[row, col]`` metres, 0 = free floor.

    Cell (row, col) covers x in ``[x0 + col * res, x0 + (col + 1) * res)``, same for y/row.
    """

    x0: float
    y0: float
    resolution: float
    heights: np.ndarray  # (rows, cols) float32

    def cell(self, xy: np.ndarray) -> np.ndarray:
        """``(..., 2)`` metres -> ``(..., 2)`` int (row, col), clipped into the grid."""
        xy = np.asarray(xy, dtype=np.float64)
        col = np.floor((xy[..., 0] - self.x0) / self.resolution).astype(np.int64)
        row = np.floor((xy[..., 1] - self.y0) / self.resolution).astype(np.int64)
        rows, cols = self.heights.shape
        return np.stack([np.clip(row, 0, rows - 1), np.clip(col, 0, cols - 1)], axis=-1)

    def inside(self, xy: np.ndarray) -> np.ndarray:
        """``(...,)`` bool: points inside the grid's extent."""
        xy = np.asarray(xy, dtype=np.float64)
        rows, cols = self.heights.shape
        return (
            (xy[..., 0] >= self.x0)
            & (xy[..., 0] < self.x0 + cols * self.resolution)
            & (xy[..., 1] >= self.y0)
            & (xy[..., 1] < self.y0 + rows * self.resolution)
        )

    def inflated(self, radius: float) -> np.ndarray:
        """``(rows, cols)`` bool: cells within ``radius`` metres of anything (or off the map)."""
        occupied = (self.heights > 0.0).astype(np.uint8)
        k = max(1, math.ceil(radius / self.resolution))
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * k + 1, 2 * k + 1))
        grown = cv2.dilate(occupied, kernel) > 0
        grown[[0, -1], :] = True
        grown[:, [0, -1]] = True
        return grown

    @classmethod
    def from_world(cls, world, resolution: float = 0.1, margin: float = 0.5) -> GridMap:
        """Rasterise a ``sim_bridge`` world's walls and obstacles (people are not in the map)."""
        x_min, y_min, x_max, y_max = world.spec.bounds
        x0, y0 = x_min - margin, y_min - margin
        cols = math.ceil((x_max - x_min + 2 * margin) / resolution)
        rows = math.ceil((y_max - y_min + 2 * margin) / resolution)
        heights = np.zeros((rows, cols), np.float32)

        def px(points) -> np.ndarray:
            points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
            return np.round(
                np.stack([(points[:, 0] - x0), (points[:, 1] - y0)], 1) / resolution
            ).astype(np.int32)

        # Draw each height into its own layer so overlaps keep the tallest.
        for wall in world.walls:
            layer = np.zeros_like(heights)
            a, b = px([wall.start, wall.end])
            cv2.line(layer, tuple(map(int, a)), tuple(map(int, b)), float(wall.height), 1)
            np.maximum(heights, layer, out=heights)
        for obstacle in world.obstacles:
            layer = np.zeros_like(heights)
            if obstacle.shape == "round":
                centre = px([obstacle.center])[0]
                radius = max(1, round(obstacle.radius / resolution))
                cv2.circle(layer, tuple(map(int, centre)), radius, float(obstacle.height), -1)
            else:
                cv2.fillPoly(layer, [px(obstacle.corners())], float(obstacle.height))
            np.maximum(heights, layer, out=heights)
        return cls(x0, y0, resolution, heights)

    @classmethod
    def from_scan(
        cls,
        ranges: np.ndarray,
        angles: np.ndarray,
        pose: np.ndarray,
        extent: float = 6.0,
        resolution: float = 0.1,
        height: float = 2.5,
    ) -> GridMap:
        """A local map around ``pose`` with each LiDAR return as a ``height``-tall cell."""
        cols = rows = math.ceil(2 * extent / resolution)
        grid = cls(float(pose[0]) - extent, float(pose[1]) - extent, resolution,
                   np.zeros((rows, cols), np.float32))  # fmt: skip
        ranges = np.asarray(ranges, dtype=np.float64)
        hit = np.isfinite(ranges)
        bearing = float(pose[2]) + np.asarray(angles)[hit]
        points = np.asarray(pose[:2]) + ranges[hit, None] * np.stack(
            [np.cos(bearing), np.sin(bearing)], 1
        )
        points = points[grid.inside(points)]
        cells = grid.cell(points)
        grid.heights[cells[:, 0], cells[:, 1]] = height
        return grid


def cost_to_go(blocked: np.ndarray, goal_cell: tuple[int, int], resolution: float) -> np.ndarray:
    """``(rows, cols)`` shortest 8-connected path length (metres) from each cell to the goal.

    Dijkstra from the goal over free cells (``scipy.sparse.csgraph.dijkstra``); blocked or
    unreachable cells are ``inf``. A blocked goal cell is freed so a goal near a wall works.
    """
    rows, cols = blocked.shape
    free = ~blocked
    free[goal_cell] = True
    index = np.arange(rows * cols).reshape(rows, cols)
    sources, targets, weights = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r0, r1 = max(0, -dr), rows - max(0, dr)
        c0, c1 = max(0, -dc), cols - max(0, dc)
        a = free[r0:r1, c0:c1] & free[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
        sources.append(index[r0:r1, c0:c1][a])
        targets.append(index[r0 + dr : r1 + dr, c0 + dc : c1 + dc][a])
        weights.append(np.full(int(a.sum()), math.hypot(dr, dc) * resolution))
    src, dst, w = (np.concatenate(x) for x in (sources, targets, weights))
    graph = coo_matrix((w, (src, dst)), shape=(rows * cols, rows * cols)).tocsr()
    distance = dijkstra(graph, directed=False, indices=index[goal_cell])
    return distance.reshape(rows, cols)


def predicted_visibility(
    grid: GridMap,
    camera_xy: np.ndarray,
    target_xy: np.ndarray,
    occluders_xy: np.ndarray | None = None,
    samples: int = 24,
) -> np.ndarray:
    """Predicted visible fraction of each target from each camera position (2.5D line of sight).

    Rays from the camera (``CAMERA_HEIGHT``) to 3 points across the target's width at 3
    heights; a ray is blocked where the height map (plus other people as ``PERSON_HEIGHT``
    discs at ``occluders_xy``) rises above it. The fraction of free rays is returned.

    Args:
        camera_xy: ``(C, 2)`` metres. target_xy: ``(T, 2)`` metres.

    Returns:
        ``(C, T)`` in [0, 1].
    """
    camera_xy = np.asarray(camera_xy, dtype=np.float64).reshape(-1, 2)
    target_xy = np.asarray(target_xy, dtype=np.float64).reshape(-1, 2)
    heights = grid.heights
    if occluders_xy is not None and len(occluders_xy):
        heights = heights.copy()
        for centre in grid.cell(np.asarray(occluders_xy).reshape(-1, 2)):
            k = max(1, round(PERSON_HALF_WIDTH / grid.resolution))
            cv2.circle(heights, (int(centre[1]), int(centre[0])), k, PERSON_HEIGHT, -1)
    delta = target_xy[None] - camera_xy[:, None]  # (C, T, 2)
    distance = np.linalg.norm(delta, axis=-1)
    side = np.stack([-delta[..., 1], delta[..., 0]], -1) / np.maximum(distance, 1e-9)[..., None]
    lateral = np.array([-0.7, 0.0, 0.7]) * PERSON_HALF_WIDTH
    z_target = np.array([0.25, 0.55, 0.85]) * PERSON_HEIGHT
    # Sample points strictly between the camera and the target's front surface.
    s = np.linspace(0.05, 1.0, samples)[:, None, None, None]  # along the ray
    ends = target_xy[None, :, None] + lateral[None, None, :, None] * side[:, :, None]  # (C,T,3,2)
    shrink = np.maximum(1.0 - 0.25 / np.maximum(distance, 0.3), 0.0)[..., None, None]
    points = camera_xy[:, None, None] + shrink * (ends - camera_xy[:, None, None])
    path = camera_xy[None, :, None, None] + s[..., None] * (
        points[None] - camera_xy[None, :, None, None]
    )
    cells = grid.cell(path)  # (S, C, T, 3, 2)
    ground = heights[cells[..., 0], cells[..., 1]]  # (S, C, T, 3)
    ray_z = CAMERA_HEIGHT + s[..., None] * (z_target - CAMERA_HEIGHT)  # (S, 1, 1, 1, 3)
    blocked = (ground[..., None] > ray_z).any(axis=0)  # (C, T, 3 lateral, 3 heights)
    return 1.0 - blocked.reshape(*blocked.shape[:2], -1).mean(axis=-1)


@dataclass
class ControlContext:
    """What the controllers may know besides the policy observation.

    Attributes:
        poses: ``(R, 3)`` x, y, theta in the map (metres, radians).
        goals: ``(R, 2)`` metres.
        grid: the known map (simulation) or a local map from the scan (node); None if none.
        targets_xy: ``(R, K, 2)`` positions of each robot's targets, NaN for an empty slot.
        people_xy: ``(P, 2)`` positions of all people known (occluders), metres.
        dt: control period, seconds.
        scans: ``(R, B)`` latest LiDAR ranges, metres, beam i at ``angle_min + i *
            angle_increment`` radians (the baselines brake on them).
    """

    poses: np.ndarray
    goals: np.ndarray
    grid: GridMap | None
    targets_xy: np.ndarray
    people_xy: np.ndarray
    dt: float
    scans: np.ndarray
    angle_min: float
    angle_increment: float

    def blocked_ahead(self, commands: np.ndarray, safety: SafetyConfig) -> np.ndarray:
        """``(R,)`` bool: a LiDAR return lies in the corridor each command drives into."""
        return np.array(
            [
                obstacle_ahead(self.scans[i], self.angle_min, self.angle_increment, v, safety)
                for i, (v, _) in enumerate(commands)
            ],
            dtype=bool,
        )

    def freer_side(self, robot: int) -> float:
        """+1 if the left half of the scan reaches farther on average, else -1."""
        angles = self.angle_min + self.angle_increment * np.arange(self.scans.shape[1])
        ranges = np.where(np.isfinite(self.scans[robot]), self.scans[robot], 0.0)
        left = ranges[angles > 0].mean() if (angles > 0).any() else 0.0
        right = ranges[angles < 0].mean() if (angles < 0).any() else 0.0
        return 1.0 if left >= right else -1.0


class Controller(Protocol):
    """A controller: the policy or a baseline."""

    name: str

    def reset(self, n_robots: int, seed: int) -> None: ...

    def act(self, obs: dict[str, np.ndarray], context: ControlContext) -> np.ndarray: ...


class Passive:
    """Does not move."""

    name = "Passive"

    def reset(self, n_robots: int, seed: int) -> None:
        self.n_robots = n_robots

    def act(self, obs, context: ControlContext) -> np.ndarray:
        return np.zeros((len(context.poses), 2))


class RandomPath:
    """Random (v, w) from the action grid, each held for ``hold`` steps."""

    name = "RandomPath"

    def __init__(self, config: PolicyConfig, hold: int = 10) -> None:
        self.grid = config.action_grid()
        self.hold = hold

    def reset(self, n_robots: int, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.steps = 0
        self.current = np.zeros((n_robots, 2))

    def act(self, obs, context: ControlContext) -> np.ndarray:
        if self.steps % self.hold == 0:
            self.current = self.grid[self.rng.integers(len(self.grid), size=len(context.poses))]
        self.steps += 1
        return self.current.copy()


def pursue(pose: np.ndarray, point: np.ndarray, v_max: float = 1.0) -> np.ndarray:
    """(v, w) steering toward ``point`` (pure pursuit; slows for large heading errors)."""
    error = math.atan2(point[1] - pose[1], point[0] - pose[0]) - pose[2]
    error = math.atan2(math.sin(error), math.cos(error))
    w = float(np.clip(1.5 * error, -1.0, 1.0))
    v = v_max * max(math.cos(error), 0.0) ** 2
    return np.array([v, w])


class ShortestPath:
    """Follow the shortest path to the goal on the known map (see module docstring).

    People known to the context are added to the map as discs and the field is replanned every
    ``replan_every`` steps, so the oracle does not drive through a standing group.
    """

    name = "ShortestPath"

    def __init__(self, robot_radius: float = 0.2, clearance: float = 0.05,
                 lookahead: float = 0.5, person_radius: float = 0.22,
                 replan_every: int = 5, escape_steps: int = 10) -> None:  # fmt: skip
        self.inflate = robot_radius + clearance
        self.lookahead = lookahead
        self.person_radius = person_radius
        self.replan_every = replan_every
        self.escape_steps = escape_steps
        # Brake for what the map does not hold (walking people): the node's safety check.
        self.safety = SafetyConfig(safety_radius=robot_radius + 0.15,
                                   sector_half_width=robot_radius)  # fmt: skip

    def reset(self, n_robots: int, seed: int) -> None:
        self._fields: list[np.ndarray | None] = [None] * n_robots
        self._blocked: np.ndarray | None = None
        self._age = 0
        self._escape = np.zeros(n_robots)  # committed turn direction while escaping
        self._escape_steps = np.zeros(n_robots, dtype=np.int64)

    def brake(self, commands: np.ndarray, context: ControlContext) -> np.ndarray:
        """Stop before LiDAR returns ahead (walking people are not in the map) and escape.

        A blocked robot turns in place toward the freer side and keeps that direction for
        ``escape_steps`` steps, so it neither waits forever behind a person who stands still
        nor dithers left and right.
        """
        out = np.array(commands, dtype=np.float64)
        blocked = context.blocked_ahead(out, self.safety)
        for i in range(len(out)):
            if blocked[i] and self._escape_steps[i] == 0:
                self._escape[i] = context.freer_side(i)
                self._escape_steps[i] = self.escape_steps
            if self._escape_steps[i] > 0:
                self._escape_steps[i] -= 1
                if blocked[i] or self._escape_steps[i] > self.escape_steps // 2:
                    out[i] = (0.0, self._escape[i] * self.safety.w_limits[1])
        return out

    def blocked(self, context: ControlContext) -> np.ndarray:
        """Inflated static map plus the inflated discs of the known people."""
        grid = context.grid
        blocked = grid.inflated(self.inflate).astype(np.uint8)
        radius = max(1, round((self.person_radius + self.inflate) / grid.resolution))
        for row, col in grid.cell(np.asarray(context.people_xy).reshape(-1, 2)):
            cv2.circle(blocked, (int(col), int(row)), radius, 1, -1)
        return blocked > 0

    def update(self, context: ControlContext) -> None:
        """Replan every robot's cost-to-go field when due."""
        if self._age % self.replan_every == 0 or self._blocked is None:
            grid = context.grid
            static = grid.inflated(self.inflate)
            self._blocked = self.blocked(context)
            for i, goal in enumerate(context.goals):
                goal_cell = tuple(int(v) for v in grid.cell(goal))
                field = cost_to_go(self._blocked, goal_cell, grid.resolution)
                start = tuple(grid.cell(context.poses[i, :2]))
                if not np.isfinite(field[start]):  # people close the way: plan on the map only
                    field = cost_to_go(static, goal_cell, grid.resolution)
                self._fields[i] = field
        self._age += 1

    def waypoint(self, grid: GridMap, field: np.ndarray, pose: np.ndarray,
                 goal: np.ndarray) -> np.ndarray:  # fmt: skip
        """The point ``lookahead`` metres down the cost-to-go field from ``pose``.

        From inside an inflated zone (inf cost) the descent starts at the cheapest cell within
        0.3 m; with none, the goal itself is the waypoint.
        """
        rows, cols = field.shape
        r, c = (int(v) for v in grid.cell(pose[:2]))
        if not np.isfinite(field[r, c]):
            k = 3
            r0, c0 = max(r - k, 0), max(c - k, 0)
            window = field[r0 : r + k + 1, c0 : c + k + 1]
            if not np.isfinite(window).any():
                return np.asarray(goal, dtype=np.float64)
            flat = int(np.argmin(window))
            r, c = r0 + flat // window.shape[1], c0 + flat % window.shape[1]
        for _ in range(max(1, round(self.lookahead / grid.resolution))):
            r0, r1, c0, c1 = max(r - 1, 0), min(r + 2, rows), max(c - 1, 0), min(c + 2, cols)
            window = field[r0:r1, c0:c1]
            flat = int(np.argmin(window))
            nr, nc = r0 + flat // window.shape[1], c0 + flat % window.shape[1]
            if field[nr, nc] >= field[r, c]:
                break
            r, c = nr, nc
        if field[r, c] == 0.0:
            return np.asarray(goal, dtype=np.float64)
        return np.array([grid.x0 + (c + 0.5) * grid.resolution,
                         grid.y0 + (r + 0.5) * grid.resolution])  # fmt: skip

    def act(self, obs, context: ControlContext) -> np.ndarray:
        if context.grid is None:
            raise UserError(f"{self.name} needs a map (ControlContext.grid)")
        self.update(context)
        out = np.zeros((len(context.poses), 2))
        for i, (pose, goal) in enumerate(zip(context.poses, context.goals, strict=True)):
            out[i] = pursue(pose, self.waypoint(context.grid, self._fields[i], pose, goal))
        return self.brake(out, context)


class GreedyView(ShortestPath):
    """Greedy next-best-view planner (see module docstring)."""

    name = "Greedy"

    def __init__(self, config: PolicyConfig, surrogate: ConfidenceSurrogate,
                 horizon: float = 1.0, progress_weight: float = 0.3,
                 hfov: float = math.radians(70.0), **kwargs) -> None:  # fmt: skip
        super().__init__(**kwargs)
        self.actions = config.action_grid()
        self.surrogate = surrogate
        self.horizon = horizon
        self.progress_weight = progress_weight
        self.hfov = hfov

    def endpoints(self, pose: np.ndarray) -> np.ndarray:
        """``(A, 3)`` poses after holding each grid action for ``horizon`` seconds."""
        v, w = self.actions[:, 0], self.actions[:, 1]
        theta = pose[2] + w * self.horizon
        straight = np.abs(w) < 1e-9
        safe_w = np.where(straight, 1.0, w)
        dx = np.where(straight, v * self.horizon * np.cos(pose[2]),
                      v / safe_w * (np.sin(theta) - np.sin(pose[2])))  # fmt: skip
        dy = np.where(straight, v * self.horizon * np.sin(pose[2]),
                      -v / safe_w * (np.cos(theta) - np.cos(pose[2])))  # fmt: skip
        return np.stack([pose[0] + dx, pose[1] + dy, theta], 1)

    def scores(self, pose, targets_xy, people_xy, grid: GridMap, field, blocked) -> np.ndarray:
        """``(A,)`` score of each action (-inf where its endpoint is ``blocked``)."""
        ends = self.endpoints(pose)
        cells = grid.cell(ends[:, :2])
        here = field[tuple(grid.cell(pose[:2]))]
        there = field[cells[:, 0], cells[:, 1]]
        progress = np.where(np.isfinite(there), (here if np.isfinite(here) else 0.0) - there, 0.0)
        score = self.progress_weight * progress
        others = np.array([p for p in people_xy if not np.isclose(p, targets_xy).all(1).any()])
        vf = predicted_visibility(grid, ends[:, :2], targets_xy, others)
        delta = targets_xy[None] - ends[:, None, :2]
        distance = np.linalg.norm(delta, axis=-1)
        bearing = np.arctan2(delta[..., 1], delta[..., 0]) - ends[:, 2:3]
        bearing = np.arctan2(np.sin(bearing), np.cos(bearing))
        vf = np.where(np.abs(bearing) < 0.5 * self.hfov, vf, 0.0)
        confidence = self.surrogate.predict(vf.ravel(), distance.ravel(), bearing.ravel())
        score = score + confidence.reshape(vf.shape).sum(axis=1)
        return np.where(blocked[cells[:, 0], cells[:, 1]], -np.inf, score)

    def act(self, obs, context: ControlContext) -> np.ndarray:
        if context.grid is None:
            raise UserError(f"{self.name} needs a map (ControlContext.grid)")
        self.update(context)
        out = np.zeros((len(context.poses), 2))
        for i, (pose, goal) in enumerate(zip(context.poses, context.goals, strict=True)):
            field = self._fields[i]
            targets = context.targets_xy[i]
            targets = targets[np.all(np.isfinite(targets), axis=1)]
            if len(targets) == 0:
                out[i] = pursue(pose, self.waypoint(context.grid, field, pose, goal))
                continue
            score = self.scores(
                pose, targets, context.people_xy, context.grid, field, self._blocked
            )
            out[i] = self.actions[int(np.argmax(score))] if np.isfinite(score).any() else 0.0
        return self.brake(out, context)


class LearnedPolicy:
    """The trained SeekNet policy."""

    name = "SeekNet"

    def __init__(self, policy: SeekNetPolicy, config: PolicyConfig,
                 deterministic: bool = True) -> None:  # fmt: skip
        self.policy = policy
        self.config = config
        self.deterministic = deterministic

    def reset(self, n_robots: int, seed: int) -> None:
        self.policy.set_training_mode(False)

    def act(self, obs, context: ControlContext) -> np.ndarray:
        action, _ = self.policy.predict(obs, deterministic=self.deterministic)
        return self.config.action_to_velocity(action)


def context_from_env(env, grid: GridMap | None) -> ControlContext:
    """The :class:`ControlContext` of an ``EmbodiedRecognitionEnv`` (ground-truth positions)."""
    from sim_bridge.lidar import scan_angles

    world = env.world
    people = env.people_xy()
    targets = np.full((*env.targets.shape, 2), np.nan)
    valid = env.targets >= 0
    targets[valid] = people[env.targets[valid]]
    angle_min, _, increment = scan_angles(world.config.lidar)
    return ControlContext(
        poses=np.array([r.pose for r in world.robots]),
        goals=np.array([r.goal for r in world.robots], dtype=np.float64),
        grid=grid,
        targets_xy=targets,
        people_xy=people,
        dt=world.config.dt,
        scans=world.scan_all(),
        angle_min=angle_min,
        angle_increment=increment,
    )


class Runner:
    """A controller driving an ``EmbodiedRecognitionEnv``: ``reset(seed, family)``, ``act(obs)``.

    The map for ShortestPath and Greedy is rasterised from the world at every reset.
    """

    def __init__(self, env, controller: Controller) -> None:
        self.env = env
        self.controller = controller
        self.grid: GridMap | None = None

    def reset(self, seed: int, family: int | None = None) -> dict[str, np.ndarray]:
        obs = self.env.reset(seed=seed, family=family)
        self.grid = GridMap.from_world(self.env.world)
        self.controller.reset(self.env.config.n_robots, seed)
        return obs

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """``(R, 2)`` (v, w) for the current step."""
        return self.controller.act(obs, context_from_env(self.env, self.grid))
