"""The tracking node ``seeknet_tracking``: detections and masks in, stable person tracks out.

Subscribes (relative names, so namespaces work):

- ``seeknet/detections`` (sensor_msgs/PointCloud2 table of ``DETECTION_DTYPE``),
- ``seeknet/instances`` (sensor_msgs/Image mono16, detection index + 1 per visible pixel),
- ``seeknet/amodal_masks`` (sensor_msgs/Image mono8, ``N * H`` rows; only when
  ``tracker.mask_source`` is ``amodal``),
- ``camera/image_raw`` (sensor_msgs/Image rgb8/bgr8, for the appearance cue; only when
  ``use_image`` is true),
- ``odom`` (nav_msgs/Odometry, optional: the pose stamped nearest to each frame, within
  ``odom_tolerance``, corrects the predictions for the robot's motion).

The per-frame inputs subscribe reliable when every publisher of their topic offers reliable,
best effort otherwise (``seeknet_ros.qos.MatchedSubscription``).

The per-frame inputs are matched by their header stamp (the source camera image's stamp, exact
match) in a buffer of ``queue_size`` stamps. A frame is tracked once all its required parts are
in. Inputs older than the last tracked frame, or pushed out of the buffer, are dropped and
counted (``dropped``); malformed messages are logged, counted and dropped. When the stamps
jump back (a bag replayed again, a restarted simulator, one frame stamped far ahead) every
input is older than the last tracked frame: after ``stamps.RESTART_AFTER`` of them in a row
(inputs repeating the last stamp do not count) the node starts over from the new stamps, with
a fresh tracker whose ids continue.

Publishes, each with the source image's stamp and frame:

- ``seeknet/tracks`` (sensor_msgs/PointCloud2 table of ``TRACK_DTYPE``, every live track),
- ``seeknet/track_labels`` (sensor_msgs/Image mono16, confirmed track id per visible pixel),
- ``seeknet/track_markers`` (visualization_msgs/MarkerArray: each track's amodal box drawn in
  the camera frame at the depth its height implies, and its id, for RViz/Foxglove).

Parameters: ``queue_size``, ``use_image``, ``odom_tolerance``, ``marker_lifetime`` and every
field of ``seeknet_core.tracking.TrackerConfig`` under ``tracker.`` (see config/tracking.yaml).
"""

from __future__ import annotations

import sys
import time
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np
import rclpy
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Image, PointCloud2
from visualization_msgs.msg import MarkerArray

from seeknet_core.config import ConfigError, help_field
from seeknet_core.errors import UserError
from seeknet_core.records import DETECTION_DTYPE
from seeknet_core.tracking import Tracker, TrackerConfig
from seeknet_core.tracking.synthetic import render_people
from seeknet_ros.conversions import (
    array_to_image,
    image_to_array,
    image_to_labels,
    image_to_masks,
    labels_to_image,
    make_header,
    masks_to_image,
    pose_to_array,
    records_to_table,
    stamp_to_seconds,
    table_to_records,
    tracks_to_markers,
)
from seeknet_ros.params import declare_config, guard_config_changes, read_config
from seeknet_ros.qos import MatchedSubscription
from seeknet_ros.spinning import stopping_on_signal
from seeknet_ros.stamps import Arrival, StampOrder


@dataclass(frozen=True)
class TrackingNodeConfig:
    """Settings of the tracking node; the tracker's own are under ``tracker``."""

    queue_size: int = help_field(
        15, "frames (stamps) waiting for their other inputs, at most (1 s of a 15 Hz camera)"
    )
    use_image: bool = help_field(True, "wait for camera/image_raw and use it for appearance")
    odom_tolerance: float = help_field(
        0.2, "seconds between a frame and the nearest odom message for it to be used"
    )
    marker_lifetime: float = help_field(0.5, "seconds a published marker stays without update")
    tracker: TrackerConfig = help_field(TrackerConfig(), "the tracker")

    def __post_init__(self) -> None:
        if self.queue_size < 1:
            raise ValueError(f"queue_size must be >= 1, got {self.queue_size}")
        if self.odom_tolerance < 0.0:
            raise ValueError(f"odom_tolerance must be >= 0, got {self.odom_tolerance}")
        if self.marker_lifetime < 0.0:
            raise ValueError(f"marker_lifetime must be >= 0, got {self.marker_lifetime}")


class TrackingNode(Node):
    """Tracks people across frames (see the module docstring for topics and parameters)."""

    def __init__(self, **kwargs) -> None:
        super().__init__("seeknet_tracking", **kwargs)
        declare_config(self, TrackingNodeConfig)
        self.config = read_config(self, TrackingNodeConfig)
        guard_config_changes(
            self, TrackingNodeConfig, lambda: False, "read at start: restart the node to change it"
        )
        self.tracker = Tracker(self.config.tracker)
        self.dropped: Counter[str] = Counter()
        self.frames_tracked = 0
        self.restarts = 0  # times the input stamps jumped back and tracking started over
        self._pending: dict[tuple[int, int], dict[str, object]] = {}
        self._order = StampOrder()  # against the last tracked frame's (sec, nanosec)
        self._odometry: deque[tuple[float, tuple[float, float, float]]] = deque(maxlen=100)
        self._required = {"detections", "instances"}
        if self.config.tracker.mask_source == "amodal":
            self._required.add("amodal_masks")
        if self.config.use_image:
            self._required.add("image")

        reliable = QoSProfile(depth=10)
        self.tracks_pub = self.create_publisher(PointCloud2, "seeknet/tracks", reliable)
        self.labels_pub = self.create_publisher(Image, "seeknet/track_labels", reliable)
        self.markers_pub = self.create_publisher(MarkerArray, "seeknet/track_markers", reliable)
        topics = {
            "detections": (PointCloud2, "seeknet/detections"),
            "instances": (Image, "seeknet/instances"),
            "amodal_masks": (Image, "seeknet/amodal_masks"),
            "image": (Image, "camera/image_raw"),
        }
        self._inputs = [
            MatchedSubscription(self, msg_type, topic, self._input(part))
            for part, (msg_type, topic) in topics.items()
            if part in self._required
        ]
        self.create_subscription(Odometry, "odom", self._on_odom, reliable)
        self._compile_tracker()
        self.get_logger().info(
            f"tracking {sorted(self._required)} by stamp; queue {self.config.queue_size}"
        )

    def _compile_tracker(self) -> None:
        """Build the tracker's compiled kernels now, not at the first camera frame (on a fresh
        install that takes seconds, which would stall tracking)."""
        seconds = compile_tracker(self.config.tracker, self._required)
        self.get_logger().info(f"tracker compiled in {seconds:.1f} s")

    def _input(self, part: str):
        def callback(msg) -> None:
            self._on_part(part, msg)

        return callback

    def _on_odom(self, msg: Odometry) -> None:
        try:
            x, y, yaw = pose_to_array(msg.pose.pose)
        except ValueError as exc:
            self._drop("malformed", f"an odom message ({exc})")
            return
        self._odometry.append(
            (stamp_to_seconds(msg.header.stamp), (float(x), float(y), float(yaw)))
        )

    def _odometry_at(self, seconds: float) -> tuple[float, float, float] | None:
        """The odometry pose stamped nearest to ``seconds``, if within ``odom_tolerance``."""
        if not self._odometry:
            return None
        stamp, pose = min(self._odometry, key=lambda item: abs(item[0] - seconds))
        return pose if abs(stamp - seconds) <= self.config.odom_tolerance else None

    def _on_part(self, part: str, msg) -> None:
        stamp = (int(msg.header.stamp.sec), int(msg.header.stamp.nanosec))
        arrival = self._order.arrived(stamp)
        if arrival is Arrival.LATE:
            self._drop("stale", f"{part} at {stamp_to_seconds(msg.header.stamp):.3f} s")
            return
        if arrival is Arrival.JUMPED_BACK:
            self._restart(stamp)
        entry = self._pending.setdefault(stamp, {})
        if part in entry:
            self._drop("duplicate", f"second {part} for one stamp")
        entry[part] = msg
        while len(self._pending) > self.config.queue_size:
            self._discard(
                self._pending.pop(min(self._pending)), "a frame whose inputs never all arrived"
            )
        if self._required <= entry.keys():
            self._track(stamp, entry)

    def _restart(self, stamp: tuple[int, int]) -> None:
        """Start over from ``stamp`` after the stamps jumped back: a fresh tracker (ids
        continue), and no frames or odometry of the old time line."""
        last = self._order.last
        seconds = (last[0] - stamp[0]) + (last[1] - stamp[1]) * 1e-9
        self.get_logger().warning(
            f"input stamps went back {seconds:.3f} s: tracking starts over from them"
        )
        self.restarts += 1
        self.tracker.reset(keep_ids=True)
        self._pending.clear()
        self._odometry.clear()
        self._order.reset()

    def _discard(self, entry: dict[str, object], what: str) -> None:
        """Give up on an incomplete frame: a camera image alone is a frame the segmenter
        skipped (it keeps the newest frame only), counted without a warning."""
        if entry.keys() <= {"image"}:
            self.dropped["not_segmented"] += 1
        else:
            self._drop("unmatched", what)

    def _drop(self, reason: str, what: str) -> None:
        self.dropped[reason] += 1
        self.get_logger().warn(
            f"dropped {what} ({reason}; {sum(self.dropped.values())} dropped so far)",
            throttle_duration_sec=5.0,
        )

    def _track(self, stamp: tuple[int, int], entry: dict[str, object]) -> None:
        for older in [s for s in self._pending if s < stamp]:
            self._discard(
                self._pending.pop(older), "an older frame superseded by a newer complete one"
            )
        del self._pending[stamp]
        self._order.used(stamp)
        header = entry["detections"].header
        try:
            detections, labels, masks, image = _decode(entry)
            odometry = self._odometry_at(stamp_to_seconds(header.stamp))
            jumps = self.tracker.odometry_jumps
            output = self.tracker.update(detections, labels, masks, image, odometry)
        except (ValueError, UserError) as exc:
            self.dropped["malformed"] += 1
            self.get_logger().error(f"dropped a malformed frame: {exc}")
            return
        if self.tracker.odometry_jumps > jumps:
            self.get_logger().warning(
                f"odometry jumped to {odometry} (a reset odometry frame?): this frame is not "
                "corrected for the robot's motion"
            )
        self.frames_tracked += 1
        self.tracks_pub.publish(records_to_table(output.tracks, header))
        self.labels_pub.publish(labels_to_image(output.labels, header))
        camera = self.config.tracker
        principal = (
            camera.principal_x if camera.principal_x is not None else 0.5 * labels.shape[1],
            camera.principal_y if camera.principal_y is not None else 0.5 * labels.shape[0],
        )
        self.markers_pub.publish(
            tracks_to_markers(
                output.tracks,
                header,
                camera.focal_px,
                principal,
                camera.person_height,
                self.config.marker_lifetime,
            )
        )


def compile_tracker(
    config: TrackerConfig | None = None,
    parts: frozenset[str] | set[str] = frozenset(
        {"detections", "instances", "amodal_masks", "image"}
    ),
) -> float:
    """Run a throw-away tracker over a few synthetic frames, decoded from messages as live ones
    are, so that its compiled kernels (numba, cached beside the sources) are built; seconds
    taken. ``parts``: the inputs the tracker gets (the node's required topics). ``make``'s
    bootstrap runs it once with every part, so a fresh install's first node start loads the
    cache instead of compiling."""
    started = time.monotonic()
    header = make_header(0.0, "camera_optical")
    tracker = Tracker(config or TrackerConfig())
    colours = np.array([[200, 40, 40], [40, 60, 200], [50, 170, 60]], np.uint8)
    for step in range(4):
        people = 3 if step < 3 else 2  # the last person leaves: a lost track
        boxes = np.array(
            [
                [40.0 + 4 * step, 60.0, 80.0 + 4 * step, 170.0],
                [150.0, 50.0, 190.0, 180.0],
                [230.0, 70.0, 265.0, 160.0],
            ]
        )
        frame = render_people(boxes[:people], colours[:people], np.arange(people) + 4.0,
                              scores=np.full(people, 0.9))  # fmt: skip
        messages = {
            "detections": records_to_table(frame.detections, header),
            "instances": labels_to_image(frame.labels, header),
            "amodal_masks": masks_to_image(frame.amodal_masks, header),
            "image": array_to_image(frame.image, header, "rgb8"),
        }
        entry = {part: msg for part, msg in messages.items() if part in parts}
        tracker.update(*_decode(entry), (0.1 * step, 0.0, 0.0))
    return time.monotonic() - started


def _decode(entry: dict[str, object]):
    """A frame's messages as ``Tracker.update``'s first four arguments (detections, labels,
    amodal masks or None, image or None); raises ValueError or UserError on a malformed one."""
    labels = image_to_labels(entry["instances"])
    masks = None
    if "amodal_masks" in entry:
        masks = image_to_masks(entry["amodal_masks"], labels.shape[0])
    image = image_to_array(entry["image"]) if "image" in entry else None
    return table_to_records(entry["detections"], DETECTION_DTYPE), labels, masks, image


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node = None
    try:
        with stopping_on_signal():  # a signal can land while the node still starts
            node = TrackingNode()
            rclpy.spin(node)
    except ConfigError as exc:
        print(f"seeknet_tracking: bad parameter: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
