"""The embodied-recognition environment: navigate to a goal while seeing weak detections better.

Built on the simulator ``sim_bridge.world.World`` (any number of robots sharing one world,
CrowdMove style: every robot is one PPO "agent" with the same parameters). Each step:

1. the robots' (v, w) commands advance the world; contacts are collisions;
2. every robot's camera is rendered and turned into a :class:`PersonView` by a *view model*:
   :class:`GroundTruthView` (camera ground-truth masks, confidence from the surrogate) for
   training, or :class:`NetworkView` (the real perception network's detections and amodal
   masks, matched to ground-truth people) for evaluation;
3. people in a robot's view with confidence below lambda are candidate targets; free robots
   get one by the Hungarian method (``targets.assign_targets``), no person is pursued by two
   robots. A robot keeps its target while the confidence stays below lambda and the person
   within range, even out of view (looking away does not end a pursuit, or the r_n penalty),
   for at most ``targets.pursuit_timeout`` seconds; then it gives up on that person for the
   episode;
4. reward per robot ``r = r_g + r_c + r_w + r_h`` (``seeknet_core/rewards.py``, the paper's
   constants); r_g's progress is measured along the shortest path on the known map
   (``EnvConfig.progress: geodesic``, the hierarchical goal; ``euclidean``: CrowdMove's straight
   line), arrival by the straight distance;
5. a robot that reaches its goal or collides terminates; that ends the world's episode: the
   other robots are truncated (PPO bootstraps their value), as they all are after
   ``max_steps``. Ending the whole world keeps every observation exact (no robot is teleported
   mid-episode); with one robot per world it is the usual episode.

Observations are per-robot dicts (``network.PolicyConfig.observation_space``), built by
``observation.ObservationHistory``; the state input is ``planning.policy_state`` (by default the
subgoal 2.5 m down the known-map shortest path, from ``planning.PathField``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from seeknet_core.config import ConfigError, help_field
from seeknet_core.policy.network import PolicyConfig
from seeknet_core.policy.observation import ObservationHistory
from seeknet_core.policy.planning import GridMap, PathField, PlannerConfig, policy_state
from seeknet_core.policy.safety import SafetyConfig, obstacle_ahead
from seeknet_core.policy.surrogate import ConfidenceSurrogate
from seeknet_core.policy.targets import TargetConfig, assign_targets
from seeknet_core.rewards import RewardConfig, total_reward
from sim_bridge.config import CameraConfig, SimConfig
from sim_bridge.entities import WorldSpec
from sim_bridge.scenarios import TRAIN_FAMILIES, add_doorway_partition, build_scenario
from sim_bridge.world import World

PARTITION_STREAM = 0x646F6F72  # seeds the doorway augmentation apart from the world's own draws


@dataclass(frozen=True)
class EnvConfig:
    """The embodied-recognition environment."""

    families: tuple[int, ...] = help_field(TRAIN_FAMILIES, "scenario families drawn at reset")
    n_robots: int = help_field(1, "robots sharing one world (shared policy parameters)")
    max_steps: int = help_field(400, "steps before the world is truncated (dt = 0.1 s)")
    camera_width: int = help_field(64, "rendered camera width, pixels (320 = full simulator)")
    camera_height: int = help_field(48, "rendered camera height, pixels")
    # The nested configs are frozen, so sharing one default instance is safe.
    policy: PolicyConfig = help_field(PolicyConfig(), "the policy network's inputs")
    rewards: RewardConfig = help_field(RewardConfig(), "reward constants")
    targets: TargetConfig = help_field(TargetConfig(), "target selection")
    shield: bool = help_field(
        False, "apply the policy node's safety layer (obstacle ahead -> v = 0) to every command"
    )
    safety: SafetyConfig = help_field(SafetyConfig(), "the safety layer used when shield is on")
    progress: Literal["geodesic", "euclidean"] = help_field(
        "geodesic",
        "distance whose decrease r_g rewards: the shortest-path length on the known map"
        " (hierarchical goal, docs/policy.md) or the straight line (CrowdMove)",
    )
    planner: PlannerConfig = help_field(
        PlannerConfig(), "the known-map planner of the subgoal and the geodesic distance"
    )
    partition_probability: float = help_field(
        0.0,
        "share of worlds given a wall with one doorway between start and goal "
        "(sim_bridge.scenarios.add_doorway_partition): a training augmentation, 0 = the families "
        "as drawn",
    )

    def __post_init__(self) -> None:
        if not self.families or any(f not in range(1, 7) for f in self.families):
            raise ConfigError(f"families: expected scenario families in 1..6, got {self.families}")
        if self.n_robots < 1 or self.max_steps < 1:
            raise ConfigError("n_robots and max_steps must be >= 1")
        if self.progress not in ("geodesic", "euclidean"):
            raise ConfigError(f"progress: 'geodesic' or 'euclidean', got {self.progress!r}")
        if not 0.0 <= self.partition_probability <= 1.0:
            raise ConfigError(
                "partition_probability: expected a share in [0, 1], "
                f"got {self.partition_probability}"
            )

    def sim_config(self) -> SimConfig:
        """The simulator config with this environment's camera size."""
        return SimConfig(camera=CameraConfig(width=self.camera_width, height=self.camera_height))


@dataclass(frozen=True)
class PersonView:
    """What one robot's perception says about every person in the world, this frame.

    Attributes:
        confidence: ``(P,)`` detection confidence per person (``world.people`` order), 0 when
            not detected.
        in_view: ``(P,)`` bool, the person can be pursued from this frame (ground truth: some
            pixels visible; perception: detected).
        visible_masks, amodal_masks: person id -> ``(H, W)`` bool masks.
    """

    confidence: np.ndarray
    in_view: np.ndarray
    visible_masks: dict[int, np.ndarray]
    amodal_masks: dict[int, np.ndarray]


class ViewModel(Protocol):
    """Turns a rendered ``sim_bridge.camera.CameraFrame`` into a :class:`PersonView`."""

    def __call__(self, frame) -> PersonView: ...


def in_view(people: np.ndarray) -> np.ndarray:
    """``(P,)`` bool: ground-truth rows with some visible pixels (a detector could see them)."""
    return people["visible_fraction"] > 0.0


class GroundTruthView:
    """Camera ground-truth masks; confidence from a :class:`ConfidenceSurrogate`."""

    def __init__(self, surrogate: ConfidenceSurrogate) -> None:
        self.surrogate = surrogate

    def __call__(self, frame) -> PersonView:
        people = frame.people
        confidence = self.surrogate.predict(
            people["visible_fraction"], people["distance"], people["bearing"]
        )
        return PersonView(
            confidence.astype(np.float64), in_view(people), frame.visible_masks, frame.amodal_masks
        )


def person_view(frame, result, matches: np.ndarray) -> PersonView:
    """The :class:`PersonView` of a perception result matched to a frame's ground truth.

    Args:
        frame: the ``sim_bridge.camera.CameraFrame`` (``people`` gives the world order).
        result: its ``seeknet_core.perception.inference.SegmentationResult``.
        matches: ``PERSON_MATCH_DTYPE`` rows (``seeknet_core.perception.evaluate``) of the people
            with pixels in the image.

    Returns:
        Confidence = the matched detection's score (0 if missed); only detected people are in
        view (the robot knows nobody else); masks are the detection's visible pixels and
        amodal mask, keyed by the matched person's id.
    """
    ids = frame.people["person_id"].astype(np.int64)
    row_of = {int(person): k for k, person in enumerate(ids)}
    confidence = np.zeros(len(ids))
    seen = np.zeros(len(ids), dtype=bool)
    visible: dict[int, np.ndarray] = {}
    amodal: dict[int, np.ndarray] = {}
    for match in matches[matches["detection_index"] >= 0]:
        person = int(match["person_id"])
        detection = int(match["detection_index"])
        k = row_of[person]
        confidence[k] = float(match["score"])
        seen[k] = True
        visible[person] = result.instance_labels == detection + 1
        amodal[person] = result.amodal_masks[detection]
    return PersonView(confidence, seen, visible, amodal)


class NetworkView:
    """The real perception network on every rendered frame (evaluation).

    Args:
        segmenter: a ``seeknet_core.perception.inference.Segmenter``; run it with a low
            ``score_threshold`` so that weak detections (the candidates below lambda) exist.
    """

    def __init__(self, segmenter) -> None:
        self.segmenter = segmenter
        self.last = None  # (frame, result, matches) of the latest call

    def __call__(self, frame) -> PersonView:
        result, matches = self.segmenter.camera_frame(frame)
        self.last = (frame, result, matches)
        return person_view(frame, result, matches)


class EmbodiedRecognitionEnv:
    """A world of ``n_robots`` robots; arrays have a leading robot axis.

    Args:
        config: environment settings.
        view: the view model (:class:`GroundTruthView` or :class:`NetworkView`).
        seed: seeds the stream of episode seeds and families.
        make_spec: optional ``seed -> WorldSpec`` replacing the scenario families (tests, tiny
            worlds); it must place ``config.n_robots`` robots.
    """

    def __init__(
        self,
        config: EnvConfig,
        view: ViewModel,
        seed: int = 0,
        make_spec: Callable[[int], WorldSpec] | None = None,
    ) -> None:
        self.config = config
        self.view = view
        self.rng = np.random.default_rng(seed)
        self.families = tuple(config.families)
        self._make_spec = make_spec
        self.family = self.families[0]
        self.partitioned = False  # this world got a doorway partition (EnvConfig)
        self._allow_partition = True
        self.world = World(self._spec, config.sim_config(), seed=None)
        n = config.n_robots
        if len(self.world.robots) != n:
            raise ConfigError(f"n_robots: the world has {len(self.world.robots)} robots, not {n}")
        self.history = ObservationHistory(config.policy, n, config.sim_config().lidar.range_max)
        self.targets = np.full((n, config.policy.targets_per_robot), -1, dtype=np.int64)

    def _spec(self, seed: int) -> WorldSpec:
        if self._make_spec is not None:
            return self._make_spec(seed)
        spec = build_scenario(self.family, seed, n_robots=self.config.n_robots)
        self.partitioned = False
        if self._allow_partition and self.config.partition_probability > 0.0:
            rng = np.random.default_rng([seed, self.family, PARTITION_STREAM])
            if rng.random() < self.config.partition_probability:
                partitioned = add_doorway_partition(spec, rng)
                if partitioned is not None:
                    spec, self.partitioned = partitioned, True
        return spec

    # ------------------------------------------------------------------ episode

    def reset(self, seed: int | None = None, family: int | None = None) -> dict[str, np.ndarray]:
        """Start a new world (family drawn from ``families`` unless given); returns obs."""
        if seed is None:
            seed = int(self.rng.integers(2**31 - 1))
        self.family = int(family if family is not None else self.rng.choice(self.families))
        self._allow_partition = True
        self._build(seed)
        if self.partitioned and not self._reachable():  # the doorway led outside the building
            self._allow_partition = False
            self._build(seed)
        self.steps = 0
        self.done = False
        self.history.reset()
        self.targets[:] = -1
        self._pursuit_steps = np.zeros_like(self.targets)
        self.given_up: list[set[int]] = [set() for _ in range(self.config.n_robots)]
        self.views = self._observe_people()
        self._update_targets()
        self._best = self._target_confidence(self.targets[:, 0])
        self._command = np.zeros((self.config.n_robots, 2))
        self._push_sensors()
        self._distance = self.progress_distance()
        return self._observations()

    def _build(self, seed: int) -> None:
        """The world of ``seed`` and its known-map planners."""
        self.world.reset(seed)
        self.seed = seed
        self.grid = GridMap.from_world(self.world)
        goals = [np.asarray(r.goal) for r in self.world.robots]
        self.fields = [PathField(self.grid, goal, self.config.planner) for goal in goals]

    def _reachable(self) -> bool:
        """Every robot's goal can be reached from its start on the known map."""
        for field, robot in zip(self.fields, self.world.robots, strict=True):
            row, col = (int(v) for v in self.grid.cell(np.asarray(robot.start)))
            if not np.isfinite(
                field.length[max(row - 1, 0) : row + 2, max(col - 1, 0) : col + 2]
            ).any():
                return False
        return True

    def goal_distance(self) -> np.ndarray:
        """``(R,)`` metres from each robot to its goal in a straight line (arrival)."""
        return np.array(
            [np.hypot(*(np.asarray(r.goal) - r.pose[:2])) for r in self.world.robots], dtype=float
        )

    def path_distance(self) -> np.ndarray:
        """``(R,)`` shortest-path length on the known map from each robot to its goal, m."""
        return np.array(
            [float(f.distance(r.pose[:2])) for f, r in zip(self.fields, self.world.robots,
                                                           strict=True)]
        )  # fmt: skip

    def progress_distance(self) -> np.ndarray:
        """``(R,)`` the distance r_g's progress is measured on (``EnvConfig.progress``)."""
        return self.path_distance() if self.config.progress == "geodesic" else self.goal_distance()

    def step(self, velocities: np.ndarray):
        """Apply ``(R, 2)`` (v m/s, w rad/s) commands for one ``dt``.

        Returns:
            ``(obs, reward (R,), terminated (R,), truncated (R,), infos)``; ``infos[i]`` has
            ``arrived``, ``collided``, ``target`` (person index or -1) and
            ``target_confidence`` (of the person pursued before the step). After a step with
            ``done`` set, call :meth:`reset`.
        """
        cfg = self.config
        velocities = np.asarray(velocities, dtype=np.float64).reshape(cfg.n_robots, 2)
        if cfg.shield:
            velocities = self.shielded(velocities)
        events = self.world.step(velocities)
        self.steps += 1
        collided = np.zeros(cfg.n_robots, dtype=bool)
        for event in events:
            collided[self.world.robot_index(event.robot_id)] = True
        previous_targets = self.targets[:, 0].copy()
        reference = self._target_confidence(previous_targets)
        if cfg.rewards.confidence_reference == "best":
            reference = np.maximum(reference, self._best)
        self.views = self._observe_people()
        confidence = self._target_confidence(previous_targets)
        self._update_targets()
        same = self.targets[:, 0] == previous_targets
        self._best = np.where(
            same, np.maximum(self._best, confidence), self._target_confidence(self.targets[:, 0])
        )
        distance = self.progress_distance()
        arrived = self.goal_distance() < cfg.rewards.arrival_radius
        reward = total_reward(
            self._distance,
            distance,
            collided,
            velocities[:, 1],
            reference,
            confidence,
            previous_targets >= 0,
            cfg.rewards,
            arrived=arrived,
        )
        terminated = arrived | collided
        self.done = bool(terminated.any() or self.steps >= cfg.max_steps)
        truncated = np.full(cfg.n_robots, self.done) & ~terminated
        self._command = np.array([r.velocity for r in self.world.robots])
        self._push_sensors()
        self._distance = distance
        infos = [
            {
                "arrived": bool(arrived[i]),
                "collided": bool(collided[i]),
                "target": int(self.targets[i, 0]),
                "target_confidence": float(confidence[i]),
            }
            for i in range(cfg.n_robots)
        ]
        return self._observations(), reward.astype(np.float32), terminated, truncated, infos

    def shielded(self, velocities: np.ndarray) -> np.ndarray:
        """The node's safety layer on the commands: no forward motion into a close return.

        Uses ``safety.obstacle_ahead`` with ``config.safety`` on the scan the robots observed
        (the latest one), as ``seeknet_policy`` does on the robot; turning stays allowed.
        """
        from sim_bridge.lidar import scan_angles

        angle_min, _, increment = scan_angles(self.world.config.lidar)
        scans = self.world.scan_all()
        out = velocities.copy()
        for i, (v, _) in enumerate(out):
            if obstacle_ahead(scans[i], angle_min, increment, float(v), self.config.safety):
                out[i, 0] = 0.0
        return out

    # ------------------------------------------------------------------ perception and targets

    def _observe_people(self) -> list[PersonView]:
        return [self.view(self.world.camera(i)) for i in range(self.config.n_robots)]

    def _target_confidence(self, targets: np.ndarray) -> np.ndarray:
        return np.array(
            [self.views[i].confidence[t] if t >= 0 else 0.0 for i, t in enumerate(targets)]
        )

    def candidates(self) -> np.ndarray:
        """``(R, P)`` bool: people in each robot's view, within range, confidence < lambda."""
        cfg = self.config.targets
        people_xy = self.people_xy()
        candidates = np.zeros((self.config.n_robots, len(people_xy)), dtype=bool)
        for i, robot in enumerate(self.world.robots):
            view = self.views[i]
            near = np.hypot(*(people_xy - robot.pose[:2]).T) <= cfg.max_range
            candidates[i] = view.in_view & near & (view.confidence < cfg.confidence_threshold)
        return candidates

    def people_xy(self) -> np.ndarray:
        """``(P, 2)`` person positions in the map, metres."""
        return np.array([p.position for p in self.world.people], dtype=float).reshape(-1, 2)

    def _update_targets(self) -> None:
        """Keep pursuits that still qualify; fill free slots by the Hungarian method."""
        cfg = self.config.targets
        candidates = self.candidates()
        timeout = round(cfg.pursuit_timeout / self.world.config.dt)
        people_xy = self.people_xy()
        keep = np.zeros_like(self.targets, dtype=bool)
        for i, robot in enumerate(self.world.robots):
            for slot, person in enumerate(self.targets[i]):
                if person < 0:
                    continue
                near = np.hypot(*(people_xy[person] - robot.pose[:2])) <= cfg.max_range
                weak = self.views[i].confidence[person] < cfg.confidence_threshold
                fresh = self._pursuit_steps[i, slot] < timeout
                keep[i, slot] = near and weak and fresh
                if near and weak and not fresh:
                    self.given_up[i].add(int(person))
        self._pursuit_steps = np.where(keep, self._pursuit_steps + 1, 0)
        self.targets[~keep] = -1
        for i, given_up in enumerate(self.given_up):
            candidates[i, list(given_up)] = False
        free = np.flatnonzero((~keep).any(axis=1))
        if free.size == 0 or not candidates[free].any():
            return
        eligible = candidates[free].copy()
        eligible[:, self.targets[keep]] = False  # nobody chases a person another robot keeps
        confidence = np.stack([self.views[i].confidence for i in free])
        robot_xy = np.array([self.world.robots[i].pose[:2] for i in free])
        assigned = assign_targets(
            robot_xy,
            people_xy,
            confidence,
            cfg,
            self.config.policy.targets_per_robot,
            eligible=eligible,
        )
        for row, i in enumerate(free):
            new = [p for p in assigned[row] if p >= 0]
            open_slots = np.flatnonzero(~keep[i])
            self.targets[i, open_slots[: len(new)]] = new

    # ------------------------------------------------------------------ observations

    def _push_sensors(self) -> None:
        scans = self.world.scan_all()
        for i in range(self.config.n_robots):
            self._push_sensor(i, scans[i])

    def _push_sensor(self, robot: int, scan: np.ndarray) -> None:
        view = self.views[robot]
        ids = [self.world.people[p].id for p in np.flatnonzero(view.in_view)]
        self.history.push_masks(robot, view.visible_masks, view.amodal_masks, ids)
        self.history.push_scan(robot, scan)

    def target_ids(self, robot: int) -> np.ndarray:
        """Person ids (not indices) of a robot's target slots, -1 for empty."""
        return np.array([self.world.people[t].id if t >= 0 else -1 for t in self.targets[robot]])

    def _observations(self) -> dict[str, np.ndarray]:
        per_robot = []
        for i, robot in enumerate(self.world.robots):
            goal = np.asarray(robot.goal)
            targets = self.target_ids(i)
            state = policy_state(
                self.config.policy, self._command[i], robot.pose, goal, self.fields[i]
            )
            obs = self.history.observation(i, targets, state)
            per_robot.append(obs)
        return {key: np.stack([o[key] for o in per_robot]) for key in per_robot[0]}
