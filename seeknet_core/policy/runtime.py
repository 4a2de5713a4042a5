"""The policy node's core, ROS-free: inputs in, a safe (v, w) out for each camera frame.

``seeknet_ros.policy_node`` converts messages and calls :class:`PolicyRuntime`:

- ``on_scan(ranges, angle_min, angle_increment, now)``, ``on_odom(pose, velocity, now)``,
  ``on_goal(goal_xy, now)`` store the latest values; ``on_map(grid, origin, now)`` the known
  map (optional): with it, the policy's goal input is the subgoal down the shortest path on it
  (``planning.policy_state``, as in training) and ShortestPath plans on it; without it, the
  subgoal lies on the straight line to the goal (``has_map`` says which);
- ``on_camera_info(K)`` the camera intrinsics (optional): with them each frame's tracks
  are also placed on the floor (``people.PeopleEstimator``: positions and velocities in the
  odometry frame), and the controllers get those people as the simulator hands them theirs
  (ShortestPath keeps its distance, the recovery dodges walkers); without them the
  controllers know no people;
- ``on_frame(tracks, track_labels, amodal_masks, now)`` takes one camera frame's tracks
  (``TRACK_DTYPE``), the track-id label image and the detections' amodal masks: it picks the
  target (a confirmed, currently matched track with score below lambda: the one with the
  highest pursuit score; the current target is kept while it qualifies) and pushes that
  frame's per-track masks into the observation history;
- ``step(now)`` runs the controller (the learned policy or a baseline) and the safety layer;
  the node calls it as soon as a frame is complete;
- ``watchdog(now)``, called by the node's timer at ``rate`` Hz, steps only when no command was
  computed since its previous call (perception is late or dead, or a baseline that needs no
  frames is driving), so the robot still stops ``safety.stale_after`` after the last frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from seeknet_core.config import ConfigError, help_field
from seeknet_core.errors import UserError
from seeknet_core.policy.baselines import (
    ControlContext,
    GreedyView,
    GridMap,
    LearnedPolicy,
    Passive,
    ProgressRecovery,
    RandomPath,
    RecoveryConfig,
    ShortestPath,
)
from seeknet_core.policy.network import load_policy
from seeknet_core.policy.observation import ObservationHistory, crop_to_field_of_view
from seeknet_core.policy.people import PeopleConfig, PeopleEstimator
from seeknet_core.policy.planning import PathField, PlannerConfig, policy_state
from seeknet_core.policy.safety import SafetyConfig, SafetyVerdict, safe_command
from seeknet_core.policy.targets import candidate_targets
from seeknet_core.policy.train import DEFAULT_POLICY, load_surrogate
from seeknet_core.records import TRACK_CONFIRMED
from sim_bridge.config import LidarConfig

TRAINED_FOV = LidarConfig().fov  # the simulator LiDAR's field: the policy's scan input


@dataclass(frozen=True)
class PolicyNodeConfig:
    """Parameters of the ``seeknet_policy`` node."""

    checkpoint: str = help_field("", "policy checkpoint (.pt with its .json card); '' = default")
    controller: Literal["policy", "passive", "random", "shortest_path", "greedy"] = help_field(
        "policy",
        "what drives: the learned policy or a baseline (shortest_path and greedy plan on the"
        " map, or on a local map built from the current scan; greedy looks at the target"
        " placed from its track, so it needs camera_info)",
    )
    confidence_threshold: float = help_field(
        0.5, "lambda: tracks with a detection confidence below this are pursued, [0, 1]"
    )
    rate: float = help_field(
        10.0,
        "watchdog rate, Hz: a command is computed on each complete camera frame, and by the"
        " timer in a 1/rate s period without one (training used 0.1 s steps)",
    )
    range_max: float = help_field(6.0, "LiDAR range that normalises the scan input, metres")
    arrival_radius: float = help_field(
        0.5,
        "within this straight distance of the goal the robot stands (the evaluation's arrival,"
        " RewardConfig.arrival_radius), metres; 0 = never stop at the goal",
    )
    deterministic: bool = help_field(
        False,
        "take the most likely action instead of sampling from the policy (sampling is the"
        " default: it reached the goal more often, docs/policy.md)",
    )
    seed: int = help_field(0, "seed of the learned policy's sampling and the random baseline")
    safety: SafetyConfig = help_field(
        SafetyConfig(), "safety layer: stale inputs, obstacle ahead, limits"
    )
    recovery: RecoveryConfig = help_field(
        RecoveryConfig(),
        "progress checker of the learned policy: stuck -> ShortestPath drives for a while"
        " (needs the map; recovery.window 0 turns it off)",
    )
    people: PeopleConfig = help_field(
        PeopleConfig(),
        "how tracked people are placed on the floor for the controllers (needs camera_info)",
    )
    autostart: bool = help_field(
        True, "configure and activate at start-up (there is no lifecycle manager here)"
    )

    def __post_init__(self) -> None:
        if not 0.0 <= self.confidence_threshold <= 1.0:
            raise ConfigError("confidence_threshold: must be in [0, 1]")
        if self.rate <= 0.0:
            raise ConfigError(f"rate: must be > 0 Hz, got {self.rate}")
        if self.range_max <= 0.0:
            raise ConfigError(f"range_max: must be > 0 metres, got {self.range_max}")
        if self.arrival_radius < 0.0:
            raise ConfigError(f"arrival_radius: must be >= 0 metres, got {self.arrival_radius}")


class PolicyRuntime:
    """State and logic of the policy node (see the module docstring).

    Raises:
        UserError: a missing or mismatched checkpoint (for the learned policy).
    """

    def __init__(self, config: PolicyNodeConfig) -> None:
        self.config = config
        path = config.checkpoint or str(DEFAULT_POLICY)
        policy, self.policy_config, _ = load_policy(path)
        self.checkpoint = path
        safety = config.safety  # the planners keep to the node's own safety layer
        controllers = {
            "policy": lambda: ProgressRecovery(
                LearnedPolicy(policy, self.policy_config, config.deterministic),
                config.recovery,
                safety=safety,
            ),
            "passive": Passive,
            "random": lambda: RandomPath(self.policy_config),
            "shortest_path": lambda: ShortestPath(safety=safety),
            "greedy": lambda: GreedyView(self.policy_config, load_surrogate(""), safety=safety),
        }
        self.controller = controllers[config.controller]()
        self.controller.reset(1, config.seed)
        self.history = ObservationHistory(self.policy_config, 1, config.range_max)
        needs_tracks = config.controller in ("policy", "greedy")
        self.required = ("scan", "odom", "tracks") if needs_tracks else ("scan", "odom")
        self.received: dict[str, float] = {}
        self.scan: tuple[np.ndarray, float, float] | None = None
        self.pose = np.zeros(3)
        self.velocity = np.zeros(2)
        self.goal: np.ndarray | None = None
        self.target = -1  # track id
        self.stepped = False  # a command was computed since the last watchdog() call
        self.grid: GridMap | None = None  # the known map, in its own frame
        self.map_origin = np.zeros(3)  # (x, y, yaw) of the map's frame in the odometry frame
        self._field: PathField | None = None  # shortest paths to the current goal on the map
        self.K: np.ndarray | None = None  # camera intrinsics, once camera_info has arrived
        self.people = PeopleEstimator(config.people)

    # ------------------------------------------------------------------ inputs

    def on_scan(self, ranges: np.ndarray, angle_min: float, angle_increment: float,
                now: float) -> None:  # fmt: skip
        """Latest LiDAR scan: ``(B,)`` metres, beam i at ``angle_min + i * angle_increment``."""
        ranges = np.asarray(ranges, dtype=np.float32)
        if not np.isnan(ranges).any():
            # The trained field only; raises UserError (too few beams) before the scan is kept.
            field = crop_to_field_of_view(ranges, angle_min, angle_increment, TRAINED_FOV)
            self.history.push_scan(0, field)
        self.scan = (ranges, float(angle_min), float(angle_increment))
        self.received["scan"] = now

    def on_odom(self, pose: np.ndarray, velocity: np.ndarray, now: float) -> None:
        """Latest odometry: pose (x, y, yaw) and velocity (v, w)."""
        self.pose = np.asarray(pose, dtype=np.float64)
        self.velocity = np.asarray(velocity, dtype=np.float64)
        self.received["odom"] = now

    def on_goal(self, goal_xy: np.ndarray, now: float) -> None:
        """The navigation goal (x, y) in the odometry frame, metres."""
        goal = np.asarray(goal_xy, dtype=np.float64).reshape(2)
        if not np.all(np.isfinite(goal)):
            raise UserError(f"goal must be finite, got {goal.tolist()}")
        if self.goal is None or not np.array_equal(goal, self.goal):
            self._field = None
            self.controller.reset(1, self.config.seed)  # a new goal: a new episode
        self.goal = goal
        self.received["goal"] = now

    def on_map(self, grid: GridMap, origin: np.ndarray, now: float) -> None:
        """The known map: ``grid`` in its own frame, whose pose in the odometry frame is
        ``origin`` (x, y metres, yaw radians); a new map replaces the old one."""
        origin = np.asarray(origin, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(origin)):
            raise UserError(f"map origin must be finite, got {origin.tolist()}")
        self.grid = grid
        self.map_origin = origin
        self._field = None
        self.received["map"] = now

    def on_camera_info(self, K: np.ndarray) -> None:
        """The camera's ``(3, 3)`` intrinsics.

        Raises:
            UserError: not a finite 3 x 3 matrix with positive focal lengths.
        """
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise UserError(f"camera intrinsics must be a finite 3x3 with fx, fy > 0, got {K}")
        self.K = K

    @property
    def has_map(self) -> bool:
        """Whether a known map has arrived (else the goal input is the straight line)."""
        return self.grid is not None

    def to_map(self, pose: np.ndarray) -> np.ndarray:
        """An odometry-frame (x, y[, yaw]) in the map's frame (identity without a map)."""
        pose = np.asarray(pose, dtype=np.float64)
        x0, y0, yaw0 = self.map_origin
        c, s = math.cos(yaw0), math.sin(yaw0)
        dx, dy = pose[0] - x0, pose[1] - y0
        xy = np.array([c * dx + s * dy, -s * dx + c * dy])
        if pose.size == 2:
            return xy
        return np.array([xy[0], xy[1], pose[2] - yaw0])

    def field(self) -> PathField | None:
        """Shortest paths to the goal on the known map (built once per map and goal)."""
        if self.grid is None or self.goal is None:
            return None
        if self._field is None:
            self._field = PathField(self.grid, self.to_map(self.goal), PlannerConfig())
        return self._field

    def state(self) -> np.ndarray:
        """The policy's ``(8,)`` state input (``planning.policy_state``), in the map frame."""
        return policy_state(self.policy_config, self.velocity, self.to_map(self.pose),
                            self.to_map(self.goal), self.field())  # fmt: skip

    def select_target(self, tracks: np.ndarray) -> int:
        """The track id to pursue (-1 for none); keeps the current one while it qualifies."""
        visible = (tracks["state"] == TRACK_CONFIRMED) & (tracks["detection_index"] >= 0)
        weak = np.zeros(len(tracks), dtype=bool)
        weak[candidate_targets(tracks["score"], self.config.confidence_threshold)] = True
        eligible = tracks[visible & weak]
        if len(eligible) == 0:
            return -1
        if self.target in eligible["track_id"]:
            return self.target
        return int(eligible["track_id"][int(np.argmax(eligible["pursuit"]))])

    def on_frame(self, tracks: np.ndarray, track_labels: np.ndarray, amodal_masks: np.ndarray,
                 now: float) -> None:  # fmt: skip
        """One camera frame's tracks, ``(H, W)`` uint16 track-id labels, ``(N, H, W)`` masks.

        ``now`` is the frame's time, seconds: the node passes its camera stamp, so the tracks'
        age (``safety.stale_after``) and the people's velocities count from when the image was
        taken, not from when the node got to it.

        Raises:
            UserError: a track's ``detection_index`` points past the mask stack, or the label
                image and the masks differ in size.
        """
        if amodal_masks.shape[0] and amodal_masks.shape[1:] != track_labels.shape:
            raise UserError(
                f"amodal masks {amodal_masks.shape[1:]} and track labels "
                f"{track_labels.shape} differ in size"
            )
        matched = tracks[tracks["detection_index"] >= 0]
        if len(matched) and int(matched["detection_index"].max()) >= amodal_masks.shape[0]:
            raise UserError(
                f"a track's detection_index {int(matched['detection_index'].max())} is past the "
                f"{amodal_masks.shape[0]} amodal masks"
            )
        self.target = self.select_target(tracks)
        if self.K is not None:
            self.people.update(tracks, self.K, track_labels.shape, self.pose, now, self.scan)
        visible, amodal = {}, {}
        if self.target >= 0:
            row = tracks[tracks["track_id"] == self.target][0]
            visible[self.target] = track_labels == self.target
            amodal[self.target] = amodal_masks[int(row["detection_index"])]
        self.history.push_masks(0, visible, amodal)
        self.received["tracks"] = now

    # ------------------------------------------------------------------ control

    def ages(self, now: float) -> dict[str, float]:
        """Seconds since each required input arrived (``inf`` = never)."""
        return {name: now - self.received.get(name, -math.inf) for name in self.required}

    def context(self, now: float) -> ControlContext:
        """What the baselines may know here: the pose, the goal, the tracked people (with
        camera_info) and the known map (all in its frame), or without one a local map from
        the scan (in the odometry frame)."""
        ranges, angle_min, increment = self.scan
        pose, goal, grid = self.to_map(self.pose), self.to_map(self.goal), self.grid
        field = self.field()
        if grid is None:
            angles = angle_min + increment * np.arange(ranges.size)
            grid = GridMap.from_scan(ranges, angles, self.pose)
        ids, people_xy, velocity = self.people.people(now)
        yaw0 = self.map_origin[2]
        c, s = math.cos(yaw0), math.sin(yaw0)
        people_xy = np.array([self.to_map(xy) for xy in people_xy]).reshape(-1, 2)
        velocity = velocity @ np.array([[c, -s], [s, c]])  # odometry frame -> map frame
        targets_xy = np.full((1, self.policy_config.targets_per_robot, 2), np.nan)
        targets_xy[0, 0] = people_xy[ids == self.target][0] if self.target in ids else np.nan
        return ControlContext(
            poses=pose[None], goals=goal[None], grid=grid,
            targets_xy=targets_xy, people_xy=people_xy,
            dt=1.0 / self.config.rate, scans=ranges[None].astype(np.float64),
            angle_min=angle_min, angle_increment=increment, people_velocity=velocity,
            path_fields=None if field is None else [field],
        )  # fmt: skip

    def watchdog(self, now: float) -> SafetyVerdict | None:
        """The timer's command: :meth:`step` if none was computed since the previous call.

        Returns ``None`` when a frame already produced a command in this period. Deciding by
        "since the previous tick" rather than by elapsed time keeps the decision exact on a
        quantised ``/clock``; once an input is older than ``safety.stale_after``, :meth:`step`
        gives zero velocity, so the robot stops when perception dies.
        """
        try:
            return None if self.stepped else self.step(now)
        finally:
            self.stepped = False

    def step(self, now: float) -> SafetyVerdict:
        """The command for the latest inputs, through the safety layer."""
        self.stepped = True
        if self.goal is None:
            return SafetyVerdict(0.0, 0.0, "no goal")
        ages = self.ages(now)
        stale = [name for name, age in ages.items() if not age <= self.config.safety.stale_after]
        if stale or self.scan is None:
            return safe_command(0.0, 0.0, ages, None, 0.0, 0.0, self.config.safety)
        if np.hypot(*(self.goal - self.pose[:2])) <= self.config.arrival_radius:
            return SafetyVerdict(0.0, 0.0, "arrived")  # until a new goal or a push away
        ranges, angle_min, increment = self.scan
        if np.isnan(ranges).any():
            return safe_command(0.0, 0.0, ages, ranges, angle_min, increment, self.config.safety)
        obs = self.history.observation(0, np.array([self.target]), self.state())
        if not all(np.isfinite(value).all() for value in obs.values()):
            return SafetyVerdict(0.0, 0.0, "non-finite")  # never into the network
        batch = {key: value[None] for key, value in obs.items()}
        v, w = (float(x) for x in self.controller.act(batch, self.context(now))[0])
        return safe_command(v, w, ages, ranges, angle_min, increment, self.config.safety)
