"""Planning on a known 2.5D map: grids, shortest-path fields, subgoals and a local planner.

- :class:`GridMap`: the height map of the static world (walls, obstacles), from the simulator
  or from a ``nav_msgs/OccupancyGrid``.
- :func:`cost_to_go`: Dijkstra's shortest 8-connected path cost from every cell to the goal.
- :class:`PathField`: one goal on one map: the path length to the goal in metres (the
  geodesic distance of the hierarchical goal reward), a steering cost that keeps paths off
  walls, and the subgoal a fixed distance down the path (the policy's goal input).
- :func:`subgoal_state` / :func:`policy_state`: the policy's robot-state input built from a
  subgoal (or the goal, ``PolicyConfig.goal_input``).
- :class:`LocalPlanner`: a dynamic-window planner (Fox, Burgard and Thrun 1997, "The dynamic
  window approach to collision avoidance"): each (v, w) of a grid is rolled forward, those
  passing too close to a LiDAR return are dropped, the rest are scored by progress along the
  field and heading toward the path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numba
import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from seeknet_core.config import ConfigError, help_field
from seeknet_core.errors import UserError
from seeknet_core.policy.safety import SafetyConfig

if TYPE_CHECKING:  # the network module imports torch; the simulator node rasterises maps here
    from seeknet_core.policy.network import PolicyConfig

ROBOT_RADIUS = 0.2  # metres; sim_bridge.entities.Robot.radius default
PERSON_RADIUS = 0.22  # metres; sim_bridge.entities.Person.radius default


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

    def centre(self, row: int, col: int) -> np.ndarray:
        """``(2,)`` metres: the centre of cell (row, col)."""
        return np.array(
            [self.x0 + (col + 0.5) * self.resolution, self.y0 + (row + 0.5) * self.resolution]
        )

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

    def obstacle_distance(self) -> np.ndarray:
        """``(rows, cols)`` metres from each cell's centre to the nearest occupied cell's
        centre (0 on occupied cells): the exact Euclidean distance transform."""
        free = (self.heights <= 0.0).astype(np.uint8)
        distance = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        return distance * self.resolution

    def inflated(self, radius: float, distance: np.ndarray | None = None) -> np.ndarray:
        """``(rows, cols)`` bool: cells whose centre is closer than ``radius`` metres to an
        occupied cell's centre (or on the map's border); ``distance``: this grid's
        :meth:`obstacle_distance` if the caller has it already.

        The exact Euclidean distance transform, not a dilation by ``ceil(radius / res)``
        cells: that rounds up by up to a cell on each side and closed 0.6 m gaps a 0.4 m robot
        drives through (the office's doorway behind a shelf).
        """
        grown = (self.obstacle_distance() if distance is None else distance) < radius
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

    @classmethod
    def from_occupancy(
        cls,
        data: np.ndarray,
        width: int,
        height: int,
        resolution: float,
        occupied_height: float = 2.5,
    ) -> GridMap:
        """A ``nav_msgs/OccupancyGrid``'s cells (row-major, 0-100, -1 unknown) as a GridMap in
        the grid's own frame (cell (0, 0) at the origin; the caller keeps the origin's pose).

        Cells of 50 or more, and unknown cells, become ``occupied_height`` tall (the grid
        carries no heights; planning only needs free/occupied).

        Raises:
            UserError: the data does not hold ``width * height`` cells or the resolution is
                not positive.
        """
        data = np.asarray(data, dtype=np.int16)
        if width < 1 or height < 1 or data.size != width * height:
            raise UserError(f"occupancy grid: {data.size} cells for {width} x {height}")
        if not resolution > 0.0:
            raise UserError(f"occupancy grid: resolution must be > 0, got {resolution}")
        cells = data.reshape(height, width)
        heights = np.where((cells >= 50) | (cells < 0), occupied_height, 0.0).astype(np.float32)
        return cls(0.0, 0.0, float(resolution), heights)

    def to_occupancy(self) -> np.ndarray:
        """``(rows * cols,)`` int8 row-major OccupancyGrid data: 100 occupied, 0 free."""
        return np.where(self.heights > 0.0, 100, 0).astype(np.int8).reshape(-1)


def cost_to_go(
    blocked: np.ndarray,
    goal_cell: tuple[int, int],
    resolution: float,
    cell_cost: np.ndarray | None = None,
) -> np.ndarray:
    """``(rows, cols)`` shortest 8-connected path cost from each cell to the goal.

    Dijkstra from the goal over free cells (``scipy.sparse.csgraph.dijkstra``); blocked or
    unreachable cells are ``inf``. A blocked goal cell is freed so a goal near a wall works.
    Each edge costs its length (metres) times the mean ``cell_cost`` of its two cells (1
    everywhere if None, so the field is the path length in metres).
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
        weight = np.full(int(a.sum()), math.hypot(dr, dc) * resolution)
        if cell_cost is not None:
            pair = cell_cost[r0:r1, c0:c1][a] + cell_cost[r0 + dr : r1 + dr, c0 + dc : c1 + dc][a]
            weight = weight * 0.5 * pair
        weights.append(weight)
    src, dst, w = (np.concatenate(x) for x in (sources, targets, weights))
    graph = coo_matrix((w, (src, dst)), shape=(rows * cols, rows * cols)).tocsr()
    distance = dijkstra(graph, directed=False, indices=index[goal_cell])
    return distance.reshape(rows, cols)


@dataclass(frozen=True)
class PlannerConfig:
    """The known-map planner of the baselines and of the hierarchical goal."""

    inflation: float = help_field(
        ROBOT_RADIUS + 0.05, "obstacles are grown by this for planning, metres (robot radius +"
        " 5 cm, so 1 m doorways stay open)"
    )  # fmt: skip
    wall_range: float = help_field(
        0.5, "free cells closer than this to an inflated obstacle cost more to steer through, m"
    )
    wall_weight: float = help_field(
        3.0, "extra steering cost per metre at the inflated obstacle's edge (0 = none)"
    )
    narrow_band: float = help_field(
        0.1,
        "free cells closer than inflation + this to an obstacle are a narrow passage's, metres"
        " (a gap under 0.7 m: the safety layer's 0.5 m corridor only fits it well centred)",
    )
    narrow_weight: float = help_field(
        0.0, "extra steering cost per metre in a narrow passage (costly, never blocked; 0 = none)"
    )

    def __post_init__(self) -> None:
        if min(self.inflation, self.wall_weight, self.narrow_band, self.narrow_weight) < 0.0:
            raise ConfigError("inflation, wall_weight, narrow_band and narrow_weight must be >= 0")
        if self.wall_range <= 0.0:
            raise ConfigError("wall_range must be > 0 metres")


def _filled(field: np.ndarray, resolution: float) -> np.ndarray:
    """``field`` with each inf cell set to its nearest finite cell's value plus the distance."""
    finite = np.isfinite(field)
    if not finite.any():
        return field
    distance, (rows, cols) = ndimage.distance_transform_edt(~finite, return_indices=True)
    return field[rows, cols] + distance * resolution


class PathField:
    """Shortest paths to one goal on one map (see the module docstring).

    Args:
        grid: the known map.
        goal: ``(2,)`` metres.
        config: inflation and wall cost.
        extra_cost: ``(rows, cols)`` steering cost per metre added to cells (the baselines put
            known people here: costly, not blocked, so a crowd never disconnects the goal).
        with_length: also compute the path length field (:meth:`distance`).
    """

    def __init__(
        self,
        grid: GridMap,
        goal: np.ndarray,
        config: PlannerConfig,
        extra_cost: np.ndarray | None = None,
        with_length: bool = True,
    ) -> None:
        self.grid = grid
        self.goal = np.asarray(goal, dtype=np.float64).reshape(2)
        self.config = config
        obstacle_distance = grid.obstacle_distance()
        self.blocked = grid.inflated(config.inflation, obstacle_distance)
        goal_cell = tuple(int(v) for v in grid.cell(self.goal))
        self.length = cost_to_go(self.blocked, goal_cell, grid.resolution) if with_length else None
        clearance = cv2.distanceTransform((~self.blocked).astype(np.uint8), cv2.DIST_L2, 5)
        near = np.clip(1.0 - clearance * grid.resolution / config.wall_range, 0.0, 1.0)
        weight = 1.0 + config.wall_weight * near
        if config.narrow_weight > 0.0:
            narrow = obstacle_distance < config.inflation + config.narrow_band
            weight = weight + config.narrow_weight * narrow
        if extra_cost is not None:
            weight = weight + extra_cost
        self.cost = cost_to_go(self.blocked, goal_cell, grid.resolution, weight)
        self._length_filled = _filled(self.length, grid.resolution) if with_length else None
        self._cost_filled = _filled(self.cost, grid.resolution)

    def _bilinear(self, table: np.ndarray, xy: np.ndarray) -> np.ndarray:
        grid = self.grid
        xy = np.asarray(xy, dtype=np.float64)
        values = _bilinear_kernel(
            table, np.ascontiguousarray(xy.reshape(-1, 2)), grid.x0, grid.y0, grid.resolution
        )
        return values.reshape(xy.shape[:-1])[()]  # a numpy scalar for one point

    def distance(self, xy: np.ndarray) -> np.ndarray:
        """``(...,)`` path length to the goal, metres (bilinear; inside an inflated zone: the
        nearest free cell's length plus the straight distance to it).

        Raises:
            UserError: the field was built ``with_length=False``.
        """
        if self._length_filled is None:
            raise UserError("this PathField was built without its length field")
        return self._bilinear(self._length_filled, xy)

    def steering_cost(self, xy: np.ndarray) -> np.ndarray:
        """``(...,)`` the wall-averse path cost to the goal (metres weighted by wall cost)."""
        return self._bilinear(self._cost_filled, xy)

    def descend(self, xy: np.ndarray, metres: float) -> np.ndarray:
        """``(2,)`` the point about ``metres`` down the wall-averse path from ``xy``.

        Follows the steepest 8-neighbour descent of the steering cost from the cell of ``xy``
        (from inside an inflated zone: from the nearest free cell); the goal if it is nearer.
        """
        grid = self.grid
        r, c = (int(v) for v in grid.cell(xy))
        r, c, travelled = _descend_kernel(self._cost_filled, r, c, grid.resolution, metres)
        if np.hypot(*(self.goal - np.asarray(xy)[:2])) <= travelled or self.cost[r, c] == 0.0:
            return self.goal.copy()
        return grid.centre(r, c)


# Compiled: the environment asks for a subgoal and two path lengths every robot step, and in
# numpy each costs dozens of calls on a handful of numbers.
@numba.njit(cache=True, nogil=True)
def _bilinear_kernel(table, xy, x0, y0, resolution):
    """Bilinear look-up of ``table`` (cell centres) at the ``(N, 2)`` points ``xy``, metres."""
    rows, cols = table.shape
    out = np.empty(len(xy))
    for k in range(len(xy)):
        u = (xy[k, 0] - x0) / resolution - 0.5
        v = (xy[k, 1] - y0) / resolution - 0.5
        c0 = min(max(math.floor(u), 0), cols - 2)
        r0 = min(max(math.floor(v), 0), rows - 2)
        fu = min(max(u - c0, 0.0), 1.0)
        fv = min(max(v - r0, 0.0), 1.0)
        top = table[r0, c0] * (1 - fu) + table[r0, c0 + 1] * fu
        bottom = table[r0 + 1, c0] * (1 - fu) + table[r0 + 1, c0 + 1] * fu
        out[k] = top * (1 - fv) + bottom * fv
    return out


@numba.njit(cache=True, nogil=True)
def _descend_kernel(cost, r, c, resolution, metres):
    """Steepest 8-neighbour descent of ``cost`` from cell (r, c) for about ``metres``: the
    last cell and the length walked. Ties go to the first neighbour in row-major order
    (``np.argmin`` of the 3x3 window)."""
    rows, cols = cost.shape
    travelled = 0.0
    while travelled < metres:
        nr, nc = r, c
        best = np.inf
        for rr in range(max(r - 1, 0), min(r + 2, rows)):
            for cc in range(max(c - 1, 0), min(c + 2, cols)):
                if cost[rr, cc] < best:
                    best, nr, nc = cost[rr, cc], rr, cc
        if best >= cost[r, c]:
            break
        travelled += math.hypot(nr - r, nc - c) * resolution
        r, c = nr, nc
    return r, c, travelled


def subgoal_state(
    velocity: np.ndarray,
    pose: np.ndarray,
    subgoal: np.ndarray,
    path_length: float,
    goal: np.ndarray,
    goal_scale: float,
) -> np.ndarray:
    """The ``(8,)`` float32 robot state of the hierarchical goal, all in the robot frame.

    ``[v_{t-1}, w_{t-1}, subgoal x, subgoal y, remaining path length, goal x, goal y, straight
    distance to the goal]``, positions and lengths divided by ``goal_scale`` (metres).

    Args:
        velocity: (v m/s, w rad/s) commanded at t-1.
        pose: (x, y, theta) in the map, metres and radians.
        subgoal, goal: (x, y) in the map, metres.
        path_length: remaining shortest-path length to the goal on the known map, metres.
    """
    x, y, theta = (float(value) for value in pose)
    c, s = math.cos(theta), math.sin(theta)

    def robot_frame(point: np.ndarray) -> tuple[float, float]:
        dx, dy = float(point[0]) - x, float(point[1]) - y
        return c * dx + s * dy, -s * dx + c * dy

    sx, sy = robot_frame(subgoal)
    gx, gy = robot_frame(goal)
    values = [sx, sy, path_length, gx, gy, math.hypot(gx, gy)]
    return np.array(
        [velocity[0], velocity[1], *(value / goal_scale for value in values)], dtype=np.float32
    )


def policy_state(config: PolicyConfig, velocity: np.ndarray, pose: np.ndarray,
                 goal: np.ndarray, field: PathField | None) -> np.ndarray:  # fmt: skip
    """The ``(8,)`` state input the policy ``config`` expects (``PolicyConfig.goal_input``).

    ``subgoal`` with a ``field``: the subgoal down its path and its path length; without a
    field (no map): the point ``subgoal_lookahead`` metres along the straight line to the goal
    and the straight distance. ``goal``: ``observation.robot_state``.
    """
    goal = np.asarray(goal, dtype=np.float64).reshape(2)
    if config.goal_input == "goal":
        from seeknet_core.policy.observation import robot_state  # imports torch via network

        return robot_state(velocity, pose, goal, config.goal_scale)
    pose = np.asarray(pose, dtype=np.float64)
    if field is not None:
        subgoal = field.descend(pose[:2], config.subgoal_lookahead)
        length = float(field.distance(pose[:2]))
    else:
        delta = goal - pose[:2]
        length = float(np.hypot(*delta))
        subgoal = pose[:2] + delta * min(1.0, config.subgoal_lookahead / max(length, 1e-9))
    return subgoal_state(velocity, pose, subgoal, length, goal, config.goal_scale)


def rollout(actions: np.ndarray, horizon: float, samples: int) -> np.ndarray:
    """``(A, samples, 3)`` robot-frame poses along each (v, w) held for ``horizon`` seconds.

    Exact unicycle arcs from the origin facing +x, at ``horizon * k / samples``, k = 1..samples.
    """
    v, w = actions[:, 0:1], actions[:, 1:2]
    t = horizon * np.arange(1, samples + 1)[None] / samples
    theta = w * t
    straight = np.abs(w) < 1e-9
    safe_w = np.where(straight, 1.0, w)
    x = np.where(straight, v * t, v / safe_w * np.sin(theta))
    y = np.where(straight, 0.0, v / safe_w * (1.0 - np.cos(theta)))
    return np.stack([x, y, theta], axis=-1)


def scan_points(ranges: np.ndarray, angle_min: float, angle_increment: float,
                within: float = np.inf) -> np.ndarray:  # fmt: skip
    """``(N, 2)`` robot-frame points of the finite returns of a scan (metres) within
    ``within`` metres."""
    ranges = np.asarray(ranges, dtype=np.float64)
    angles = angle_min + angle_increment * np.arange(ranges.size)
    hit = np.isfinite(ranges) & (ranges < within)
    return np.stack([ranges[hit] * np.cos(angles[hit]), ranges[hit] * np.sin(angles[hit])], 1)


def mover_clearance(actions: np.ndarray, movers: np.ndarray, horizon: float,
                    samples: int = 5) -> np.ndarray:  # fmt: skip
    """``(A,)`` metres: the closest any walking person's centre comes to the robot centre
    along each action, people extrapolated at constant velocity.

    Args:
        movers: ``(M, 4)`` robot-frame position (x, y) and velocity (vx, vy), m and m/s.
    """
    if len(movers) == 0:
        return np.full(len(actions), np.inf)
    path = rollout(actions, horizon, samples)[..., :2]  # (A, S, 2)
    t = horizon * np.arange(1, samples + 1) / samples
    future = movers[None, :, :2] + t[:, None, None] * movers[None, :, 2:]  # (S, M, 2)
    gap = np.linalg.norm(path[:, :, None] - future[None], axis=-1)  # (A, S, M)
    return gap.min(axis=(1, 2))


def corridor_blocked(points: np.ndarray, poses: np.ndarray, safety: SafetyConfig) -> np.ndarray:
    """``(K,)`` bool: from each robot-frame pose, a point lies in the safety layer's corridor
    (``safety.obstacle_ahead`` for forward motion: ``safety_radius`` ahead, within
    ``sector_half_width`` to either side)."""
    if len(points) == 0:
        return np.zeros(len(poses), dtype=bool)
    c, s = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
    dx = points[None, :, 0] - poses[:, 0:1]
    dy = points[None, :, 1] - poses[:, 1:2]
    ahead, side = c * dx + s * dy, -s * dx + c * dy
    inside = (
        (ahead > 0.0) & (ahead < safety.safety_radius) & (np.abs(side) < safety.sector_half_width)
    )
    return inside.any(axis=1)


def clearance(actions: np.ndarray, points: np.ndarray, horizon: float,
              samples: int = 5) -> np.ndarray:  # fmt: skip
    """``(A,)`` metres: the closest any point comes to the robot centre along each action
    (after the start; ``inf`` without points)."""
    if len(points) == 0:
        return np.full(len(actions), np.inf)
    path = rollout(actions, horizon, samples)[..., :2]  # (A, S, 2)
    gap = np.linalg.norm(path[:, :, None] - points[None, None], axis=-1)  # (A, S, N)
    return gap.min(axis=(1, 2))


@dataclass(frozen=True)
class LocalConfig:
    """The dynamic-window local planner (the baselines' steering)."""

    v_samples: int = help_field(6, "linear velocities tried, evenly over [0, v_max]")
    w_samples: int = help_field(11, "angular velocities tried, evenly over [-w_max, w_max]")
    v_max: float = help_field(1.0, "m/s (paper's action space)")
    w_max: float = help_field(1.0, "rad/s (paper's action space)")
    horizon: float = help_field(1.0, "seconds each candidate is rolled forward")
    clearance: float = help_field(
        ROBOT_RADIUS + 0.06, "a moving candidate must keep LiDAR returns this far from the robot"
        " centre, metres"
    )  # fmt: skip
    tight_clearance: float = help_field(
        ROBOT_RADIUS + 0.02, "the clearance used when no candidate keeps ``clearance`` (narrow"
        " gaps: a 0.55 m gap between a door frame and a bin must stay passable), metres"
    )  # fmt: skip
    heading_weight: float = help_field(
        0.4, "score per radian of heading error toward the waypoint at the rollout's end"
    )
    clearance_weight: float = help_field(
        0.2, "score per metre of clearance along the rollout (up to clearance + 0.5 m)"
    )
    path_lookahead: float = help_field(1.0, "waypoint distance down the path, metres")
    mover_horizon: float = help_field(
        1.5, "seconds walking people are extrapolated (constant velocity) against each candidate"
    )
    mover_margin: float = help_field(
        0.25, "extra clearance kept from walking people (they do not stop for the robot), m"
    )


class LocalPlanner:
    """Dynamic-window steering along a :class:`PathField` (see the module docstring)."""

    def __init__(self, config: LocalConfig | None = None,
                 safety: SafetyConfig | None = None) -> None:  # fmt: skip
        self.config = config or LocalConfig()
        self.safety = safety or SafetyConfig()
        cfg = self.config
        v = np.linspace(0.0, cfg.v_max, cfg.v_samples)
        w = np.linspace(-cfg.w_max, cfg.w_max, cfg.w_samples)
        self.actions = np.stack(np.meshgrid(v, w, indexing="ij"), axis=-1).reshape(-1, 2)
        self._ends = rollout(self.actions, cfg.horizon, 1)[:, -1]  # (A, 3) robot frame

    def gaps(self, actions: np.ndarray, points: np.ndarray) -> np.ndarray:
        """``(A,)`` :func:`clearance` of each action against the nearby ``points``."""
        cfg = self.config
        near = points[np.linalg.norm(points, axis=1) < cfg.v_max * cfg.horizon + cfg.clearance]
        return clearance(actions, near, cfg.horizon)

    def admissible(self, actions: np.ndarray, points: np.ndarray,
                   gaps: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
        """``(A,)`` bool: turning in place, or moving with ``clearance``; where nothing moves
        so, with ``tight_clearance`` (a narrow gap); when already closer than that (a person
        stepped up), moving without getting closer."""
        cfg = self.config
        gaps = self.gaps(actions, points) if gaps is None else gaps
        now = float(np.linalg.norm(points, axis=1).min()) if len(points) else np.inf
        moving = actions[:, 0] > 0.0
        clear = gaps >= min(cfg.clearance, now)
        if not (clear & moving).any():
            clear = gaps >= min(cfg.tight_clearance, now)
        return ~moving | (clear & (gaps > ROBOT_RADIUS))

    def choose(
        self,
        pose: np.ndarray,
        field: PathField,
        points: np.ndarray,
        previous: np.ndarray | None = None,
        movers: np.ndarray | None = None,
    ) -> np.ndarray:
        """``(2,)`` (v, w): the admissible candidate with the best progress and heading.

        Args:
            pose: (x, y, theta) in the map.
            points: ``(N, 2)`` robot-frame LiDAR returns (:func:`scan_points`).
            previous: the last (v, w) command (turn hysteresis; a turn in place continues the
                same way while nothing may drive).
            movers: optional ``(M, 4)`` walking people, robot frame (:func:`mover_clearance`):
                candidates that would come closer to one than ``clearance + mover_margin``
                (surface to centre) within ``mover_horizon`` are dropped, and if that leaves
                none, the one keeping farthest from them is taken.
        """
        cfg = self.config
        c, s = math.cos(pose[2]), math.sin(pose[2])
        ends = self._ends
        xy = pose[:2] + np.stack([c * ends[:, 0] - s * ends[:, 1],
                                  s * ends[:, 0] + c * ends[:, 1]], 1)  # fmt: skip
        heading = pose[2] + ends[:, 2]
        progress = field.steering_cost(pose[:2]) - field.steering_cost(xy)
        waypoint = field.descend(pose[:2], cfg.path_lookahead)
        bearing = np.arctan2(waypoint[1] - xy[:, 1], waypoint[0] - xy[:, 0]) - heading
        error = np.abs(np.arctan2(np.sin(bearing), np.cos(bearing)))
        near_goal = np.hypot(*(field.goal - xy).T) < 0.3  # no heading term on the goal itself
        gaps = self.gaps(self.actions, points)
        score = progress - cfg.heading_weight * np.where(near_goal, 0.0, error)
        score = score + cfg.clearance_weight * np.minimum(gaps, cfg.clearance + 0.5)
        # Keep turning the same way when the choice is close (no left-right dithering).
        previous = np.zeros(2) if previous is None else np.asarray(previous, dtype=np.float64)
        score = score + 0.05 * (np.sign(self.actions[:, 1]) == np.sign(previous[1]))
        moving = self.actions[:, 0] > 0.0
        allowed = self.allowed(self.actions, points, movers, gaps)
        if not (allowed & moving).any():
            # Nothing may drive: turn toward the drivable heading that makes the most
            # progress (the heading term alone would sit still).
            if previous[0] == 0.0 and previous[1] != 0.0:  # already turning in place: go on
                return np.array([0.0, math.copysign(cfg.w_max, previous[1])])
            return self._unstick(points, field, pose)
        score = np.where(allowed, score, -np.inf)
        best = self.actions[int(np.argmax(score))].copy()
        if (
            best[0] == 0.0
            and abs(best[1]) < cfg.w_max
            and np.hypot(*(field.goal - pose[:2])) >= 0.3
        ):
            # Standing (or a small turn) away from the goal is a dead-lock: the path's way is
            # closed (a person beside it, the safety corridor), so driving scores below
            # standing and turning costs heading. Turn toward a drivable heading instead, and
            # keep turning until driving scores best.
            if previous[0] == 0.0 and abs(previous[1]) == cfg.w_max:
                return previous.copy()
            return self._unstick(points, field, pose)
        return best

    def allowed(self, actions: np.ndarray, points: np.ndarray, movers: np.ndarray | None = None,
                gaps: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
        """``(A,)`` bool: the candidates any controller may send (see :meth:`choose`).

        :meth:`admissible`; not driving where the safety layer (an obstacle in the corridor
        ahead -> v = 0, which runs after every controller) would stop the robot within half
        the horizon; keeping clear of walking people, or if none does, those keeping
        farthest from them.
        """
        cfg = self.config
        moving = actions[:, 0] > 0.0
        path = np.concatenate(
            [np.zeros((len(actions), 1, 3)), rollout(actions, 0.5 * cfg.horizon, 3)], 1
        )
        shielded = corridor_blocked(points, path.reshape(-1, 3), self.safety)
        shielded = shielded.reshape(path.shape[:2]).any(axis=1)
        if corridor_blocked(points, np.zeros((1, 3)), self.safety)[0]:
            shielded[:] = True
        allowed = self.admissible(actions, points, gaps) & (~moving | ~shielded)
        if movers is None or len(movers) == 0 or not allowed.any():
            return allowed
        meet = self.walker_gap(actions, movers)
        away = allowed & (meet >= cfg.clearance + cfg.mover_margin)
        if away.any():
            return away
        best = np.max(np.where(allowed, meet, -np.inf))  # a walker comes at it: dodge
        return allowed & (meet >= best - 1e-9)

    def walker_gap(self, actions: np.ndarray, movers: np.ndarray) -> np.ndarray:
        """``(A,)`` metres from the robot centre to the nearest walker's surface along each
        action within ``mover_horizon`` (:func:`mover_clearance`)."""
        return mover_clearance(actions, movers, self.config.mover_horizon) - PERSON_RADIUS

    def walker_threat(self, actions: np.ndarray, movers: np.ndarray) -> np.ndarray:
        """``(A,)`` bool: a walker would come closer than ``clearance + mover_margin`` along
        the action (the candidates :meth:`allowed` drops)."""
        cfg = self.config
        return self.walker_gap(actions, movers) < cfg.clearance + cfg.mover_margin

    def _unstick(self, points: np.ndarray, field: PathField, pose: np.ndarray) -> np.ndarray:
        """``(2,)`` a turn in place toward the heading from which a straight 0.3 m drive is
        allowed (clear of the safety corridor and of returns) and ends lowest on the field."""
        cfg = self.config
        # Headings the half-plane LiDAR sees well enough to judge (+-60 degrees).
        headings = np.linspace(-math.pi / 3, math.pi / 3, 25)
        step = np.linspace(0.0, 0.3, 4)  # a straight drive of 0.3 m
        poses = np.stack(
            [
                step[None] * np.cos(headings)[:, None],
                step[None] * np.sin(headings)[:, None],
                np.repeat(headings[:, None], len(step), 1),
            ],
            -1,
        )  # (H, 4, 3)
        blocked = corridor_blocked(points, poses.reshape(-1, 3), self.safety)
        blocked = blocked.reshape(len(headings), len(step)).any(axis=1)
        if len(points):
            ends = poses[:, -1, :2]
            gap = np.linalg.norm(ends[:, None] - points[None], axis=-1).min(axis=1)
            blocked |= gap < cfg.tight_clearance
        if (~blocked).any():
            c, s = math.cos(pose[2]), math.sin(pose[2])
            ends = poses[~blocked, -1, :2]
            xy = pose[:2] + np.stack([c * ends[:, 0] - s * ends[:, 1],
                                      s * ends[:, 0] + c * ends[:, 1]], 1)  # fmt: skip
            target = float(headings[~blocked][np.argmin(field.steering_cost(xy))])
            return np.array([0.0, math.copysign(cfg.w_max, target)])
        return np.array([0.0, cfg.w_max])  # boxed in ahead: turn to see more
