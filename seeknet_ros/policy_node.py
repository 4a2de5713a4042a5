"""The policy node ``seeknet_policy``: scan, tracks and their masks in, a safe cmd_vel out.

A lifecycle node (ros2/demos ``lifecycle_py`` pattern): parameters are declared in
``__init__``, the policy checkpoint is loaded in ``on_configure`` (a missing or mismatched
checkpoint fails the transition with a clear log), subscriptions and the watchdog timer start in
``on_activate``. There is no lifecycle manager here, so ``main()`` configures and activates the
node itself unless ``autostart`` is false. All logic is in
``seeknet_core.policy.runtime.PolicyRuntime``; this module converts messages in and out.

Subscribes (relative names):

- ``scan`` (sensor_msgs/LaserScan);
- ``odom`` (nav_msgs/Odometry): pose in the odometry frame, velocity (v, w);
- ``goal_pose`` (geometry_msgs/PoseStamped): the goal, in the odometry frame (see below);
  subscribed twice, transient-local (reliable, depth 1: a goal published once by a
  transient-local publisher before activation still arrives) and volatile (reliable, depth 10:
  volatile publishers do not match a transient-local subscription); a goal that arrives on both
  is simply set twice;
- ``seeknet/tracks`` (sensor_msgs/PointCloud2 table of ``TRACK_DTYPE``; ``detection_index``
  is the row of the frame's amodal mask),
- ``seeknet/track_labels`` (sensor_msgs/Image mono16, confirmed track id per visible pixel),
- ``seeknet/amodal_masks`` (sensor_msgs/Image mono8, height ``N * H``, detection order)
  (these four reliable when every publisher of the topic offers reliable, best effort
  otherwise: ``seeknet_ros.qos.MatchedSubscription``);
- ``camera/camera_info`` (sensor_msgs/CameraInfo, optional): with the intrinsics the tracked
  people are placed on the floor (``seeknet_core.policy.people``) for the controllers:
  ShortestPath keeps its distance from them and the recovery dodges walkers; without them
  the controllers know no people;
- ``map`` (nav_msgs/OccupancyGrid, optional; reliable, transient-local depth 1, in the
  odometry frame, any origin pose): the known map. With it the policy's goal input is the
  subgoal 2.5 m down the shortest path on it, as in training, and ``shortest_path`` plans on
  it; without it (logged once) the subgoal lies on the straight line to the goal and
  ``shortest_path`` plans on a map of the current scan.

There is no tf here, so the goal and the map must come in the odometry's frame: each is held
until the first odometry names that frame, then used if its ``header.frame_id`` is that frame
(or empty), and otherwise logged as an error, counted (``wrong_frame``) and dropped.

The three per-frame inputs are matched by header stamp (exact, as the tracker does); a frame is
used once all three have arrived; older unmatched parts, and parts of frames older than the last
one used, are dropped; ``stamps.RESTART_AFTER`` of those in a row (parts repeating the last
frame's stamp do not count) mean that the stamps jumped back, and the node starts over from
them (``seeknet_ros.stamps``). A frame's age (for ``safety.stale_after``) counts
from its stamp.

Publishes ``cmd_vel`` (geometry_msgs/Twist: linear.x = v, angular.z = w) as soon as a frame is
complete (one command per camera frame, no wait for a timer tick). A watchdog timer at ``rate``
Hz computes the command when no frame did since its previous tick: that keeps the baselines
(which need no frames) driving and stops the robot when perception dies. Safety
first (``seeknet_core.policy.safety``): any required input older than ``safety.stale_after``
-> zero; a LiDAR return within ``safety.safety_radius`` in the corridor ahead -> no forward
motion; velocities clamped to ``safety.v_limits`` / ``safety.w_limits``; a NaN anywhere ->
zero and a logged error. Within ``arrival_radius`` of the goal the robot stands ("arrived").
Malformed messages are logged and dropped; the node keeps running. Deactivated, or stopped by
SIGINT/SIGTERM (through its shutdown transition, ``run_lifecycle_node``), it publishes a zero
command last, so a base without a cmd_vel timeout does not drive on.

Parameters: the fields of ``PolicyNodeConfig`` (``checkpoint``, ``controller`` = policy /
passive / random / shortest_path / greedy, ``confidence_threshold`` (lambda), ``rate``,
``range_max``, ``arrival_radius``, ``deterministic``, ``seed``, ``safety.*``, ``recovery.*``,
``people.*``, ``autostart``); see config/policy.yaml.
"""

from __future__ import annotations

import sys
from collections import OrderedDict

from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image, LaserScan, PointCloud2

from seeknet_core.config import ConfigError
from seeknet_core.errors import UserError
from seeknet_core.policy.runtime import PolicyNodeConfig, PolicyRuntime
from seeknet_core.policy.safety import SafetyVerdict
from seeknet_core.records import TRACK_DTYPE
from seeknet_ros.conversions import (
    action_to_twist,
    camera_info_to_K,
    image_to_labels,
    image_to_masks,
    occupancy_to_grid,
    odometry_to_pose_velocity,
    pose_to_array,
    scan_to_array,
    stamp_to_seconds,
    table_to_records,
)
from seeknet_ros.lifecycle import ManagedNode, run_lifecycle_node
from seeknet_ros.params import declare_config, guard_config_changes, read_config
from seeknet_ros.qos import MatchedSubscription
from seeknet_ros.stamps import Arrival, StampOrder

FRAME_PARTS = ("tracks", "labels", "masks")
FRAME_BUFFER = 10  # stamps kept while waiting for the other parts of a frame


class PolicyNode(ManagedNode):
    """Lifecycle node running the embodied-recognition policy; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__("seeknet_policy", **kwargs)
        declare_config(self, PolicyNodeConfig)
        guard_config_changes(self, PolicyNodeConfig, self.is_unconfigured, self.RECONFIGURE)
        self.runtime: PolicyRuntime | None = None
        self.counts = {"commands": 0, "watchdog_commands": 0, "malformed": 0, "dropped_frames": 0,
                       "restarts": 0, "wrong_frame": 0}  # fmt: skip
        self.last_reason = ""
        self._frames: OrderedDict[float, dict] = OrderedDict()
        self._order = StampOrder()  # against the stamp of the last frame used, seconds
        self._odom_frame: str | None = None  # frame_id of the latest odometry
        self._held: dict[str, PoseStamped | OccupancyGrid] = {}  # until the odom frame is known
        self._inputs: list = []
        self._matched_inputs: list[MatchedSubscription] = []
        self._timer = None
        self._publisher = None
        self._warned_no_map = False

    # ------------------------------------------------------------------ lifecycle

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            config = read_config(self, PolicyNodeConfig)
            self.runtime = PolicyRuntime(config)
        except (ConfigError, UserError, ValueError) as exc:
            self.get_logger().error(f"configure failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        self._publisher = self.create_publisher(Twist, "cmd_vel", 10)
        self.get_logger().info(
            f"controller {config.controller}, policy {self.runtime.checkpoint}, "
            f"{config.rate:g} Hz, lambda {config.confidence_threshold:g}"
        )
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        latched = QoSProfile(
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        self._inputs = [
            self.create_subscription(Odometry, "odom", self._on_odom, 10),
            self.create_subscription(PoseStamped, "goal_pose", self._on_goal, latched),
            self.create_subscription(PoseStamped, "goal_pose", self._on_goal, 10),
            self.create_subscription(OccupancyGrid, "map", self._on_map, latched),
            self.create_subscription(CameraInfo, "camera/camera_info", self._on_camera_info, 10),
        ]
        self._matched_inputs = [
            MatchedSubscription(self, msg_type, topic, callback)
            for msg_type, topic, callback in (
                (LaserScan, "scan", self._on_scan),
                (PointCloud2, "seeknet/tracks", self._on_tracks),
                (Image, "seeknet/track_labels", self._on_labels),
                (Image, "seeknet/amodal_masks", self._on_masks),
            )
        ]
        self._timer = self.create_timer(1.0 / self.runtime.config.rate, self._on_watchdog)
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop()
        if self._publisher is not None:
            self._publisher.publish(Twist())  # leave the robot standing
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop()
        if self._publisher is not None:
            self.destroy_publisher(self._publisher)
            self._publisher = None
        self.runtime = None
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop()
        if self._publisher is not None:
            self._publisher.publish(Twist())  # a base without a cmd_vel timeout would drive on
        return TransitionCallbackReturn.SUCCESS

    def _stop(self) -> None:
        for subscription in self._inputs:
            self.destroy_subscription(subscription)
        self._inputs = []
        for matched in self._matched_inputs:
            matched.destroy()
        self._matched_inputs = []
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        self._frames.clear()
        self._order.reset()
        self._odom_frame = None
        self._held.clear()

    # ------------------------------------------------------------------ inputs

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _drop(self, what: str, exc: Exception) -> None:
        self.counts["malformed"] += 1
        self.get_logger().warning(
            f"dropped {what} ({self.counts['malformed']} so far): {exc}",
            throttle_duration_sec=5.0,
        )

    def _on_scan(self, msg: LaserScan) -> None:
        try:
            ranges = scan_to_array(msg)
            self.runtime.on_scan(ranges, msg.angle_min, msg.angle_increment, self._now())
        except (ValueError, UserError) as exc:
            self._drop("scan", exc)

    def _on_odom(self, msg: Odometry) -> None:
        try:
            pose, velocity = odometry_to_pose_velocity(msg)
        except ValueError as exc:
            self._drop("odom", exc)
            return
        self.runtime.on_odom(pose, velocity, self._now())
        first = self._odom_frame is None
        self._odom_frame = msg.header.frame_id
        if first:
            held, self._held = self._held, {}
            for what, message in held.items():
                {"goal": self._on_goal, "map": self._on_map}[what](message)

    def _not_for_now(self, what: str, msg: PoseStamped | OccupancyGrid) -> bool:
        """Whether ``msg`` must wait for the odometry's frame (held) or is in another frame
        (dropped: without tf it cannot be transformed)."""
        if self._odom_frame is None:
            self._held[what] = msg
            return True
        frame = msg.header.frame_id
        if not frame or not self._odom_frame or frame == self._odom_frame:
            return False
        self.counts["wrong_frame"] += 1
        self.get_logger().error(
            f"dropped the {what} in frame '{frame}': odometry is in '{self._odom_frame}', and "
            f"without tf the {what} must come in that frame",
            throttle_duration_sec=5.0,
        )
        return True

    def _on_goal(self, msg: PoseStamped) -> None:
        if self._not_for_now("goal", msg):
            return
        try:
            self.runtime.on_goal(pose_to_array(msg.pose)[:2], self._now())
        except (ValueError, UserError) as exc:
            self._drop("goal", exc)

    def _on_map(self, msg: OccupancyGrid) -> None:
        if self._not_for_now("map", msg):
            return
        try:
            grid, origin = occupancy_to_grid(msg)
            self.runtime.on_map(grid, origin, self._now())
        except (ValueError, UserError) as exc:
            self._drop("map", exc)
            return
        rows, cols = grid.heights.shape
        self.get_logger().info(
            f"map {cols} x {rows} cells at {grid.resolution:g} m: planning the subgoal on it"
        )

    def _on_camera_info(self, msg: CameraInfo) -> None:
        first = self.runtime.K is None
        try:
            self.runtime.on_camera_info(camera_info_to_K(msg))
        except (ValueError, UserError) as exc:
            self._drop("camera_info", exc)
            return
        if first:
            self.get_logger().info("camera_info received: placing tracked people on the floor")

    def _on_tracks(self, msg: PointCloud2) -> None:
        try:
            self._add_part(msg.header.stamp, "tracks", table_to_records(msg, TRACK_DTYPE))
        except ValueError as exc:
            self._drop("tracks", exc)

    def _on_labels(self, msg: Image) -> None:
        try:
            self._add_part(msg.header.stamp, "labels", image_to_labels(msg))
        except ValueError as exc:
            self._drop("track labels", exc)

    def _on_masks(self, msg: Image) -> None:
        self._add_part(msg.header.stamp, "masks", msg)  # decoded with the labels' height

    def _add_part(self, stamp, name: str, value) -> None:
        key = stamp_to_seconds(stamp)
        arrival = self._order.arrived(key)
        if arrival is Arrival.LATE:
            self.counts["dropped_frames"] += 1  # a late part of a frame already used or skipped
            return
        if arrival is Arrival.JUMPED_BACK:
            self.get_logger().warning(
                f"frame stamps went back {self._order.last - key:.3f} s: starting over from them"
            )
            self.counts["restarts"] += 1
            self._frames.clear()
            self._order.reset()
        frame = self._frames.setdefault(key, {})
        frame[name] = value
        if all(part in frame for part in FRAME_PARTS):
            for older in [k for k in self._frames if k < key]:
                del self._frames[older]
                self.counts["dropped_frames"] += 1
            del self._frames[key]
            self._order.used(key)
            self._use_frame(frame, key)
        while len(self._frames) > FRAME_BUFFER:
            self._frames.popitem(last=False)
            self.counts["dropped_frames"] += 1

    def _use_frame(self, frame: dict, stamp: float) -> None:
        labels = frame["labels"]
        try:
            masks = image_to_masks(frame["masks"], labels.shape[0])
            # The frame's age counts from its camera stamp, not from when this node got to it:
            # a node running late must not see old tracks as fresh (a future stamp: now).
            self.runtime.on_frame(frame["tracks"], labels, masks, min(stamp, self._now()))
        except (ValueError, UserError) as exc:
            self._drop("tracked frame", exc)
            return
        self._command()

    # ------------------------------------------------------------------ output

    def _on_watchdog(self) -> None:
        try:
            verdict = self.runtime.watchdog(self._now())
        except Exception as exc:  # a controller failure: see _failed
            verdict = self._failed(exc)
        if verdict is not None:
            self.counts["watchdog_commands"] += 1
            self._publish(verdict)

    def _command(self) -> None:
        try:
            verdict = self.runtime.step(self._now())
        except Exception as exc:  # a controller failure: see _failed
            verdict = self._failed(exc)
        self._publish(verdict)

    def _failed(self, exc: Exception) -> SafetyVerdict:
        """Zero velocity when computing a command raised: a node that died here would leave
        its last command standing on the wire for the base to keep executing."""
        self.get_logger().error(
            f"computing the command failed ({type(exc).__name__}: {exc})",
            throttle_duration_sec=2.0,
        )
        return SafetyVerdict(0.0, 0.0, "controller error")

    def _note_map(self) -> None:
        if not self.runtime.has_map and not self._warned_no_map and self.runtime.goal is not None:
            self._warned_no_map = True
            self.get_logger().info(
                "no map received: the policy's subgoal lies on the straight line to the goal"
            )

    def _publish(self, verdict: SafetyVerdict) -> None:
        self._note_map()
        if verdict.is_error:
            self.get_logger().error(
                f"{verdict.reason} (in the inputs, the command or the controller): "
                "publishing zero velocity",
                throttle_duration_sec=2.0,
            )
        elif verdict.reason == "arrived" != self.last_reason:
            self.get_logger().info("arrived: standing at the goal until a new one comes")
        elif verdict.reason != self.last_reason and verdict.reason not in ("ok", "clamped"):
            self.get_logger().warning(f"safety: {verdict.reason}", throttle_duration_sec=2.0)
        self.last_reason = verdict.reason
        self._publisher.publish(action_to_twist([verdict.v, verdict.w]))
        self.counts["commands"] += 1


def main(args: list[str] | None = None) -> int:
    return run_lifecycle_node(PolicyNode, args)


if __name__ == "__main__":
    sys.exit(main())
