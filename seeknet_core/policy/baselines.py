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
  inflated by the robot radius, known people added and replanned every 0.5 s, with a cost
  near walls so paths keep to the middle of doorways (``planning.PathField``), steered by the
  dynamic-window ``planning.LocalPlanner`` that keeps clear of every LiDAR return.
- ``GreedyView``: a greedy next-best-view planner. Each step it rolls every action of the grid
  forward for ``horizon`` seconds (unicycle), drops endpoints in inflated obstacles, and scores
  each endpoint by the predicted confidence of the targets seen from there (line-of-sight
  visibility on the height map -> the confidence surrogate) plus the progress along the
  cost-to-go field, among the actions the local planner admits (clear of LiDAR returns); with
  no target, or once its ``look_budget`` seconds of looking are spent, it is ShortestPath. Its
  greediness (one step of look-ahead) is the paper's stated limitation of such planners.
- ``LearnedPolicy``: the trained SeekNet network (actions sampled with a seeded generator).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np
import torch

from seeknet_core.config import ConfigError, help_field
from seeknet_core.errors import UserError
from seeknet_core.policy.network import PolicyConfig, SeekNetPolicy
from seeknet_core.policy.planning import (
    GridMap,
    LocalConfig,
    LocalPlanner,
    PathField,
    PlannerConfig,
    rollout,
    scan_points,
)
from seeknet_core.policy.safety import SafetyConfig, obstacle_ahead
from seeknet_core.policy.surrogate import ConfidenceSurrogate

CAMERA_HEIGHT = 1.1  # metres; sim_bridge.config.CameraConfig.mount_height default
PERSON_HEIGHT = 1.72  # metres; sim_bridge.entities.Appearance.height default
PERSON_HALF_WIDTH = 0.22  # metres; half the default shoulder width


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
            angle_increment`` radians (the local planner keeps clear of them).
        people_velocity: ``(P, 2)`` velocities of ``people_xy``, m/s (the baselines dodge
            walkers); None where unknown (the node).
        path_fields: per robot, the shortest paths to its goal on the known map, as the
            caller already has them (the environment's, the node's with a ``map``); None
            without a known map.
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
    people_velocity: np.ndarray | None = None
    path_fields: list[PathField] | None = None

    def movers(self, robot: int, min_speed: float = 0.05) -> np.ndarray:
        """``(M, 4)`` walking people (speed above ``min_speed`` m/s) in robot ``robot``'s
        frame: position (x, y) and velocity (vx, vy); empty without velocities."""
        if self.people_velocity is None or len(self.people_xy) == 0:
            return np.zeros((0, 4))
        walking = np.hypot(*self.people_velocity.T) > min_speed
        x, y, theta = self.poses[robot]
        c, s = math.cos(theta), math.sin(theta)
        rotation = np.array([[c, s], [-s, c]])
        xy = (self.people_xy[walking] - (x, y)) @ rotation.T
        velocity = self.people_velocity[walking] @ rotation.T
        return np.concatenate([xy, velocity], axis=1)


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


# The baselines' planner (and so the recovery's) steers around passages the safety layer's
# corridor only fits well centred: 89% -> 93% arrivals for ShortestPath in the office on
# validation seeds (docs/policy.md). The policy's subgoal field keeps the plain planner it was
# trained with (EnvConfig.planner); the narrow cost there did not help it (same check).
BASELINE_PLANNER = PlannerConfig(narrow_weight=20.0)


class ShortestPath:
    """Follow the shortest path to the goal on the known map (see module docstring).

    People known to the context are added to the map as costly discs (``person_cost`` per
    metre, so paths go around them, through them only when nothing else is open) and the
    fields are replanned every ``replan_every`` steps; the
    :class:`~seeknet_core.policy.planning.LocalPlanner` steers along the field and keeps clear
    of every LiDAR return (walking people, anything the map lacks).
    """

    name = "ShortestPath"

    def __init__(self, planner: PlannerConfig | None = None, local: LocalConfig | None = None,
                 person_radius: float = 0.22, person_cost: float = 20.0,
                 replan_every: int = 5, safety: SafetyConfig | None = None) -> None:  # fmt: skip
        self.planner = planner or BASELINE_PLANNER
        # The safety layer that runs after it (the node's `safety.*`): its local planner does
        # not send commands that layer would stop.
        self.local = LocalPlanner(local, safety)
        self.person_radius = person_radius
        self.person_cost = person_cost
        self.replan_every = replan_every

    def reset(self, n_robots: int, seed: int) -> None:
        self._fields: list[PathField | None] = [None] * n_robots
        self._age = 0
        self._last = np.zeros((n_robots, 2))  # the previous command (turn hysteresis)

    def people_cost(self, context: ControlContext) -> np.ndarray:
        """``(rows, cols)`` extra steering cost per metre: ``person_cost`` on the discs of the
        known people grown by the planner's inflation (other robots are not in it)."""
        grid = context.grid
        cost = np.zeros(grid.heights.shape, np.float32)
        radius = max(1, round((self.person_radius + self.planner.inflation) / grid.resolution))
        for row, col in grid.cell(np.asarray(context.people_xy).reshape(-1, 2)):
            cv2.circle(cost, (int(col), int(row)), radius, self.person_cost, -1)
        return cost

    def update(self, context: ControlContext) -> None:
        """Replan every robot's field when due."""
        if self._age % self.replan_every == 0 or self._fields[0] is None:
            cost = self.people_cost(context)
            self._fields = [
                PathField(context.grid, goal, self.planner, cost, with_length=False)
                for goal in context.goals
            ]
        self._age += 1

    def steer(self, robot: int, context: ControlContext) -> np.ndarray:
        """``(2,)`` (v, w) of the local planner along robot ``robot``'s field."""
        points = scan_points(context.scans[robot], context.angle_min, context.angle_increment)
        command = self.local.choose(
            context.poses[robot],
            self._fields[robot],
            points,
            self._last[robot],
            context.movers(robot),
        )
        self._last[robot] = command
        return command

    def act(self, obs, context: ControlContext) -> np.ndarray:
        if context.grid is None:
            raise UserError(f"{self.name} needs a map (ControlContext.grid)")
        self.update(context)
        return np.stack([self.steer(i, context) for i in range(len(context.poses))])


class GreedyView(ShortestPath):
    """Greedy next-best-view planner (see module docstring).

    It looks for at most ``look_budget`` seconds per episode (summed over the steps it had a
    target), then drives to the goal like :class:`ShortestPath`, so it does not loiter.
    """

    name = "Greedy"

    def __init__(self, config: PolicyConfig, surrogate: ConfidenceSurrogate,
                 horizon: float = 1.0, progress_weight: float = 0.3,
                 hfov: float = math.radians(70.0), look_budget: float = 8.0,
                 **kwargs) -> None:  # fmt: skip
        super().__init__(**kwargs)
        self.actions = config.action_grid()
        self.surrogate = surrogate
        self.horizon = horizon
        self.progress_weight = progress_weight
        self.hfov = hfov
        self.look_budget = look_budget

    def reset(self, n_robots: int, seed: int) -> None:
        super().reset(n_robots, seed)
        self.looked = np.zeros(n_robots)  # seconds spent looking at targets this episode

    def endpoints(self, pose: np.ndarray) -> np.ndarray:
        """``(A, 3)`` poses after holding each grid action for ``horizon`` seconds."""
        ends = rollout(self.actions, self.horizon, 1)[:, -1]
        c, s = math.cos(pose[2]), math.sin(pose[2])
        x = pose[0] + c * ends[:, 0] - s * ends[:, 1]
        y = pose[1] + s * ends[:, 0] + c * ends[:, 1]
        return np.stack([x, y, pose[2] + ends[:, 2]], 1)

    def scores(self, pose, targets_xy, people_xy, field: PathField,
               admissible: np.ndarray) -> np.ndarray:  # fmt: skip
        """``(A,)`` score of each action (-inf where not ``admissible`` or its endpoint is in
        an inflated obstacle)."""
        grid = field.grid
        ends = self.endpoints(pose)
        progress = field.steering_cost(pose[:2]) - field.steering_cost(ends[:, :2])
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
        cells = grid.cell(ends[:, :2])
        free = ~field.blocked[cells[:, 0], cells[:, 1]]
        return np.where(admissible & free, score, -np.inf)

    def act(self, obs, context: ControlContext) -> np.ndarray:
        if context.grid is None:
            raise UserError(f"{self.name} needs a map (ControlContext.grid)")
        self.update(context)
        out = np.zeros((len(context.poses), 2))
        for i, pose in enumerate(context.poses):
            targets = context.targets_xy[i]
            targets = targets[np.all(np.isfinite(targets), axis=1)]
            if len(targets) == 0 or self.looked[i] >= self.look_budget:
                out[i] = self.steer(i, context)
                continue
            self.looked[i] += context.dt
            points = scan_points(context.scans[i], context.angle_min, context.angle_increment)
            admissible = self.local.allowed(self.actions, points, context.movers(i))
            score = self.scores(pose, targets, context.people_xy, self._fields[i], admissible)
            if not np.isfinite(score).any():  # nothing it may send: the planner's way out
                out[i] = self.steer(i, context)
                continue
            out[i] = self.actions[int(np.argmax(score))]
            self._last[i] = out[i]
        return out


class LearnedPolicy:
    """The trained SeekNet policy.

    By default it samples its action from the policy's distribution (as PPO trained it) with a
    generator seeded by :meth:`reset`, so a seeded episode replays exactly; sampling breaks
    the dead-locks (a forward command the safety layer keeps stopping) in which the most likely
    action repeats itself (docs/policy.md: 85% vs 75% arrivals on families 1-4).
    ``deterministic=True`` takes the most likely action (the mean for a Gaussian head).
    """

    name = "SeekNet"

    def __init__(self, policy: SeekNetPolicy, config: PolicyConfig,
                 deterministic: bool = False) -> None:  # fmt: skip
        self.policy = policy
        self.config = config
        self.deterministic = deterministic
        self.rng = np.random.default_rng(0)

    def reset(self, n_robots: int, seed: int) -> None:
        self.policy.set_training_mode(False)
        self.rng = np.random.default_rng(seed)

    def act(self, obs, context: ControlContext) -> np.ndarray:
        if self.deterministic:
            action, _ = self.policy.predict(obs, deterministic=True)
            return self.config.action_to_velocity(action)
        with torch.no_grad():
            tensors, _ = self.policy.obs_to_tensor(obs)
            distribution = self.policy.get_distribution(tensors).distribution
        if self.config.action_head == "categorical":
            probs = distribution.probs.numpy().astype(np.float64)
            cumulative = np.cumsum(probs / probs.sum(axis=1, keepdims=True), axis=1)
            draw = self.rng.random((len(probs), 1))
            action = np.minimum((cumulative < draw).sum(axis=1), probs.shape[1] - 1)
        else:
            mean, std = distribution.mean.numpy(), distribution.stddev.numpy()
            action = mean + std * self.rng.standard_normal(mean.shape)
        return self.config.action_to_velocity(action)


@dataclass(frozen=True)
class RecoveryConfig:
    """When a controller counts as stuck, and for how long the recovery drives."""

    window: float = help_field(
        3.0, "seconds over which the robot must shorten its path to the goal (0 = no recovery)"
    )
    min_progress: float = help_field(
        0.3, "metres of path length the robot must gain in each window, or it is stuck"
    )
    duration: float = help_field(
        2.0, "seconds the recovery (ShortestPath's local planner) drives at least"
    )
    exit_progress: float = help_field(
        1.0,
        "metres of path length the recovery must gain before it hands back (after"
        " `duration`; 0 = hand back after `duration`)",
    )
    max_duration: float = help_field(
        8.0, "seconds after which the recovery hands back, progress or not (>= duration)"
    )
    dodge_walkers: bool = help_field(
        True,
        "also hand a step to ShortestPath's local planner when a walker would come within its"
        " clearance along the controller's command (needs people's velocities: the"
        " simulator's, or the node's estimates from the tracks with camera_info)",
    )
    blocked_window: float = help_field(
        1.0,
        "seconds of commands in a row that drive into the safety layer's corridor (the"
        " layer stops them) after which the robot is stuck too (0 = only the progress window)",
    )

    def __post_init__(self) -> None:
        if self.window < 0.0 or self.min_progress <= 0.0 or self.duration <= 0.0:
            raise ConfigError("recovery: window must be >= 0, min_progress and duration > 0")
        if self.blocked_window < 0.0:
            raise ConfigError("recovery: blocked_window must be >= 0 seconds")
        if self.exit_progress < 0.0 or self.max_duration < self.duration:
            raise ConfigError("recovery: exit_progress must be >= 0, max_duration >= duration")


class ProgressRecovery:
    """A progress checker with a recovery behaviour around a controller, as nav2's controller
    server runs one around its local planner (its ``SimpleProgressChecker`` and recovery
    behaviours).

    Each robot's shortest-path length to its goal is read every step from the context's
    ``path_fields`` (the known map's, which the caller already has); a robot whose path has
    not shortened by ``min_progress`` metres within ``window`` seconds is stuck (so is one whose
    commands have driven into the safety layer's corridor for ``blocked_window`` seconds in a
    row: the layer stops each of them), and ``ShortestPath``'s local planner drives it for at
    least ``duration`` seconds and until it has shortened the path by ``exit_progress`` metres
    (at most ``max_duration`` seconds);
    then the wrapped controller takes over again with a fresh window. The policy's typical
    dead-lock is a doorway jamb in front of it: it keeps asking to drive forward, the safety
    layer keeps stopping it (docs/policy.md); handing back only once the path is shorter
    takes it through the doorway instead of back to the jamb. With ``dodge_walkers``, a step
    whose command would let a walking person (``context.movers``) come within the local
    planner's clearance is also ShortestPath's: the simulator's walkers do not yield, and the
    policy does not dodge them. Without path fields (no known map) it only passes the wrapped
    controller's commands through. Windows are counted in steps of ``context.dt``. Since the
    last :meth:`reset`, per robot: ``recoveries`` counts the recoveries, ``recovery_steps``
    the steps they drove and ``dodge_steps`` the steps handed over for a walker.
    """

    def __init__(self, inner: Controller, config: RecoveryConfig | None = None,
                 fallback: Controller | None = None,
                 safety: SafetyConfig | None = None) -> None:  # fmt: skip
        self.inner = inner
        self.name = inner.name
        self.config = config or RecoveryConfig()
        self.fallback = fallback or ShortestPath(safety=safety)
        self.local = LocalPlanner(safety=safety)  # walker threats, the blocked corridor

    def reset(self, n_robots: int, seed: int) -> None:
        self.inner.reset(n_robots, seed)
        self.fallback.reset(n_robots, seed)
        self._fields: list[PathField] = []
        self._history: list[list[float]] = [[] for _ in range(n_robots)]
        self._driven = np.full(n_robots, -1, np.int64)  # steps of the running recovery, -1: none
        self._start = np.zeros(n_robots)  # path length when the running recovery began, metres
        self._blocked = np.zeros(n_robots, np.int64)  # steps in a row driving into the corridor
        self.recoveries = np.zeros(n_robots, np.int64)
        self.recovery_steps = np.zeros(n_robots, np.int64)
        self.dodge_steps = np.zeros(n_robots, np.int64)

    def _distances(self, fields: list[PathField], poses: np.ndarray) -> np.ndarray:
        if len(fields) != len(self._fields) or any(
            new is not old for new, old in zip(fields, self._fields, strict=True)
        ):
            # A new map or goal: new path lengths; each robot's window starts again, and a
            # running recovery ends (its progress was measured on the old paths).
            self._fields = list(fields)
            self._history = [[] for _ in fields]
            self._driven[:] = -1
            self._blocked[:] = 0
        return np.array([f.distance(p[:2]) for f, p in zip(fields, poses, strict=True)])

    def act(self, obs, context: ControlContext) -> np.ndarray:
        command = np.asarray(self.inner.act(obs, context), np.float64).copy()
        if context.path_fields is None or self.config.window <= 0.0:
            return command
        distances = self._distances(context.path_fields, context.poses)
        window = max(1, round(self.config.window / context.dt))
        least = max(1, round(self.config.duration / context.dt))
        most = max(least, round(self.config.max_duration / context.dt))
        blocked_limit = round(self.config.blocked_window / context.dt)
        for i, distance in enumerate(distances):
            if self._driven[i] >= 0:
                gained = self._start[i] - distance >= self.config.exit_progress
                if self._driven[i] < least or (self._driven[i] < most and not gained):
                    continue
                self._driven[i] = -1  # handed back: a fresh window starts with this step
                self._history[i] = []
                self._blocked[i] = 0
            history = self._history[i]
            history.append(float(distance))
            stuck = False
            if len(history) > window:
                del history[0]
                stuck = history[0] - history[-1] < self.config.min_progress
            if blocked_limit > 0:
                self._blocked[i] = (
                    self._blocked[i] + 1 if self._into_corridor(i, command[i], context) else 0
                )
                stuck = stuck or self._blocked[i] >= blocked_limit
            if stuck:
                self._driven[i] = 0
                self._start[i] = distance
                self.recoveries[i] += 1
        recovering = self._driven >= 0
        dodge = np.zeros(len(command), bool)
        if self.config.dodge_walkers:
            for i in np.flatnonzero(~recovering):
                movers = context.movers(i)
                dodge[i] = len(movers) > 0 and bool(
                    self.local.walker_threat(command[i : i + 1], movers)[0]
                )
        if recovering.any() or dodge.any():
            fallback = self.fallback.act(obs, context)
            for i in np.flatnonzero(dodge):
                command[i] = fallback[i]
                self.dodge_steps[i] += 1
            for i in np.flatnonzero(recovering):
                command[i] = fallback[i]
                self.recovery_steps[i] += 1
                self._driven[i] += 1
        return command

    def _into_corridor(self, robot: int, command: np.ndarray, context: ControlContext) -> bool:
        """Whether the safety layer will stop ``command`` (its own test, ``obstacle_ahead``)."""
        return obstacle_ahead(
            context.scans[robot],
            context.angle_min,
            context.angle_increment,
            float(command[0]),
            self.local.safety,
        )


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
        people_velocity=np.array([p.velocity for p in world.people], float).reshape(-1, 2),
        path_fields=env.fields,
    )


class Runner:
    """A controller driving an ``EmbodiedRecognitionEnv``: ``reset(seed, family)``, ``act(obs)``.

    The map for ShortestPath and Greedy is the environment's known map (``env.grid``).
    """

    def __init__(self, env, controller: Controller) -> None:
        self.env = env
        self.controller = controller
        self.grid: GridMap | None = None

    def reset(self, seed: int, family: int | None = None) -> dict[str, np.ndarray]:
        obs = self.env.reset(seed=seed, family=family)
        self.grid = self.env.grid
        self.controller.reset(self.env.config.n_robots, seed)
        return obs

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """``(R, 2)`` (v, w) for the current step."""
        return self.controller.act(obs, context_from_env(self.env, self.grid))
