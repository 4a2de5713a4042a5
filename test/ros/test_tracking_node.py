"""The tracking node in-process: synthetic detections, labels and images in, tracks out."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import rclpy
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Header
from visualization_msgs.msg import Marker, MarkerArray

from seeknet_core.config import ConfigError
from seeknet_core.records import TRACK_CONFIRMED, TRACK_DTYPE
from seeknet_core.tracking import TrackerConfig
from seeknet_core.tracking.synthetic import render_people
from seeknet_ros import conversions
from seeknet_ros.stamps import RESTART_AFTER
from seeknet_ros.tracking_node import TrackingNode, TrackingNodeConfig


class Probe:
    """Publishes the segmentation node's outputs and records the tracking node's."""

    def __init__(self, context) -> None:
        self.node = rclpy.create_node("tracking_test_probe", context=context)
        sensor = qos_profile_sensor_data
        self.detections = self.node.create_publisher(PointCloud2, "seeknet/detections", sensor)
        self.instances = self.node.create_publisher(Image, "seeknet/instances", sensor)
        self.masks = self.node.create_publisher(Image, "seeknet/amodal_masks", sensor)
        self.image = self.node.create_publisher(Image, "camera/image_raw", sensor)
        self.tracks, self.labels, self.markers = [], [], []
        reliable = QoSProfile(depth=50)
        self.node.create_subscription(PointCloud2, "seeknet/tracks", self.tracks.append, reliable)
        self.node.create_subscription(Image, "seeknet/track_labels", self.labels.append, reliable)
        self.node.create_subscription(
            MarkerArray, "seeknet/track_markers", self.markers.append, reliable
        )

    def connected(self, masks: bool = False, image: bool = True) -> bool:
        publishers = [self.detections, self.instances]
        publishers += ([self.masks] if masks else []) + ([self.image] if image else [])
        return all(p.get_subscription_count() > 0 for p in publishers)

    def send(self, frame, seconds: float, parts=("detections", "instances", "masks", "image")):
        header = conversions.make_header(seconds, "robot_0/camera_optical")
        if "detections" in parts:
            self.detections.publish(conversions.records_to_table(frame.detections, header))
        if "instances" in parts:
            self.instances.publish(conversions.labels_to_image(frame.labels, header))
        if "masks" in parts:
            self.masks.publish(conversions.masks_to_image(frame.amodal_masks, header))
        if "image" in parts:
            self.image.publish(conversions.array_to_image(frame.image, header, "rgb8"))


def walking(f: int):
    boxes = [[60 + 4 * f, 60, 100 + 4 * f, 180], [250, 70, 280, 160]]
    return render_people(boxes, np.array([[200, 30, 30], [30, 40, 200]]), np.array([3.0, 5.0]))


def make_node(ros_context, **overrides) -> TrackingNode:
    parameters = [Parameter(name, value=value) for name, value in overrides.items()]
    return TrackingNode(context=ros_context, parameter_overrides=parameters)


def test_tracks_labels_and_markers_with_the_source_stamp(ros_context, executor, spin):
    node = make_node(ros_context, **{"tracker.mask_source": "amodal"})
    probe = Probe(ros_context)
    executor.add_node(node)
    executor.add_node(probe.node)
    assert spin(executor, lambda: probe.connected(masks=True))
    for f in range(6):
        probe.send(walking(f), 10.0 + 0.1 * f)
        assert spin(executor, lambda f=f: len(probe.tracks) == f + 1)
    assert spin(executor, lambda: len(probe.labels) == 6 and len(probe.markers) == 6)
    tracks = conversions.table_to_records(probe.tracks[-1], TRACK_DTYPE)
    assert sorted(tracks["track_id"]) == [1, 2]
    assert np.all(tracks["state"] == TRACK_CONFIRMED)
    header = probe.tracks[-1].header
    assert conversions.stamp_to_seconds(header.stamp) == 10.5
    assert header.frame_id == "robot_0/camera_optical"
    assert probe.labels[-1].header.stamp == header.stamp
    frame = walking(5)
    labels = conversions.image_to_labels(probe.labels[-1])
    by_detection = {int(r["detection_index"]): int(r["track_id"]) for r in tracks}
    for row, track_id in by_detection.items():
        assert np.all(labels[frame.labels == row + 1] == track_id)
    assert np.all(labels[frame.labels == 0] == 0)
    markers = probe.markers[-1].markers
    assert markers[0].action == Marker.DELETEALL
    boxes = [m for m in markers if m.ns == "tracks"]
    assert sorted(m.id for m in boxes) == [1, 2] and all(len(m.points) == 5 for m in boxes)
    assert all(m.header.stamp == header.stamp for m in markers)
    assert node.frames_tracked == 6 and sum(node.dropped.values()) == 0


def test_matches_by_exact_stamp_and_drops_stale_and_malformed(ros_context, executor, spin):
    node = make_node(ros_context, queue_size=3)
    probe = Probe(ros_context)
    executor.add_node(node)
    executor.add_node(probe.node)
    assert spin(executor, probe.connected)
    # Parts of one frame under two different stamps never combine.
    probe.send(walking(0), 1.0, parts=("detections",))
    probe.send(walking(0), 1.05, parts=("instances", "image"))
    assert not spin(executor, lambda: len(probe.tracks) > 0, timeout=0.5)
    probe.send(walking(0), 1.5, parts=("image",))  # a camera frame the segmenter skipped
    probe.send(walking(1), 2.0)
    assert spin(executor, lambda: len(probe.tracks) == 1)
    assert node.dropped["unmatched"] == 2  # the two half frames before 2.0 s
    assert node.dropped["not_segmented"] == 1  # expected: counted, no warning
    # An older frame after a newer one is stale: dropped and counted, nothing published.
    probe.send(walking(2), 1.6)
    assert spin(executor, lambda: node.dropped["stale"] == 3)
    # A malformed frame (mask-less label image of the wrong type) is dropped; the node goes on.
    header = conversions.make_header(3.0, "robot_0/camera_optical")
    frame = walking(3)
    probe.detections.publish(conversions.records_to_table(frame.detections, header))
    probe.instances.publish(conversions.array_to_image(frame.labels.astype(np.uint8), header))
    probe.image.publish(conversions.array_to_image(frame.image, header, "rgb8"))
    assert spin(executor, lambda: node.dropped["malformed"] == 1)
    wrong = np.zeros(2, dtype=TRACK_DTYPE)  # a table of the wrong record type
    probe.send(frame, 3.5, parts=("instances", "image"))
    probe.detections.publish(
        conversions.records_to_table(wrong, Header(stamp=conversions.seconds_to_stamp(3.5)))
    )
    assert spin(executor, lambda: node.dropped["malformed"] == 2)
    probe.send(walking(4), 4.0)
    assert spin(executor, lambda: len(probe.tracks) == 2)
    assert len(conversions.table_to_records(probe.tracks[-1], TRACK_DTYPE)) == 2
    assert node.frames_tracked == 2


def test_odometry_nearest_in_stamp_keeps_the_id_through_a_turn(ros_context, executor, spin):
    node = make_node(ros_context, use_image=False)
    probe = Probe(ros_context)
    odom = probe.node.create_publisher(Odometry, "odom", QoSProfile(depth=50))
    executor.add_node(node)
    executor.add_node(probe.node)
    assert spin(executor, lambda: probe.connected(image=False) and odom.get_subscription_count())
    focal, yaw = TrackerConfig().focal_px, 0.0
    for f in range(12):
        yaw += 0.16 if f >= 6 else 0.0  # 1.6 rad/s to the left: the person slides right
        seconds = 20.0 + 0.1 * f
        # An odom message 30 ms before the frame, and a wrong one 150 ms after it.
        for dt, heading in ((-0.03, yaw), (0.15, yaw + (0.5 if f % 2 else -0.5))):
            header = conversions.make_header(seconds + dt, "robot_0/odom")
            odom.publish(
                conversions.pose_velocity_to_odometry(
                    [0.0, 0.0, heading], [0.0, 0.0], header, "robot_0/base_link"
                )
            )
        assert spin(executor, lambda f=f: len(node._odometry) == 2 * (f + 1))
        cx = 160.0 - focal * math.tan(0.5 - yaw)
        frame = render_people([[cx - 21, 60, cx + 21, 180]], np.array([[200, 30, 30]]), np.ones(1))
        probe.send(frame, seconds, parts=("detections", "instances"))
        assert spin(executor, lambda f=f: len(probe.tracks) == f + 1)
    ids = [set(conversions.table_to_records(m, TRACK_DTYPE)["track_id"]) for m in probe.tracks]
    assert all(s == {1} for s in ids)


def test_bad_odometry_a_hostile_index_and_a_time_jump_do_not_stop_tracking(
    ros_context, executor, spin
):
    node = make_node(ros_context)
    probe = Probe(ros_context)
    odom = probe.node.create_publisher(Odometry, "odom", QoSProfile(depth=50))
    executor.add_node(node)
    executor.add_node(probe.node)
    assert spin(executor, lambda: probe.connected() and odom.get_subscription_count())

    def send_odom(seconds: float, x: float = 0.0, quaternion_w: float = 1.0) -> None:
        header = conversions.make_header(seconds, "robot_0/odom")
        msg = conversions.pose_velocity_to_odometry([x, 0.0, 0.0], [0.0, 0.0], header, "base")
        msg.pose.pose.orientation.w = quaternion_w
        odom.publish(msg)

    for f in range(3):
        send_odom(1.0 + 0.1 * f)
        probe.send(walking(f), 1.0 + 0.1 * f)
        assert spin(executor, lambda f=f: len(probe.tracks) == f + 1)
    # Odometry with a NaN position or a zero quaternion: dropped, counted, nothing corrupted.
    send_odom(1.3, x=math.nan)
    send_odom(1.3, quaternion_w=0.0)
    assert spin(executor, lambda: node.dropped["malformed"] == 2)
    # A detection index no uint16 label image can hold (a byte-swapped table): one dropped frame.
    hostile = walking(3)
    hostile.detections["index"][1] = 2**32 - 1
    probe.send(hostile, 1.3)
    assert spin(executor, lambda: node.dropped["malformed"] == 3)
    probe.send(walking(4), 1.4)
    assert spin(executor, lambda: len(probe.tracks) == 4)
    tracks = conversions.table_to_records(probe.tracks[-1], TRACK_DTYPE)
    assert sorted(tracks["track_id"]) == [1, 2]
    assert np.all(np.isfinite(tracks["x_min"]))
    # A paused camera re-sending its last frame: stale, but no jump back.
    for k in range(12):
        probe.send(walking(4), 1.4)
        assert spin(executor, lambda k=k: node.dropped["stale"] == 3 * (k + 1))
    assert node.restarts == 0
    stale_before = node.dropped["stale"]
    # One frame stamped far ahead; the stream then goes on at its own stamps. Its inputs are
    # stale until the node decides that the stamps jumped back and starts over from them.
    probe.send(walking(5), 1e6)
    assert spin(executor, lambda: len(probe.tracks) == 5)
    f = 6
    while node.restarts == 0 and f < 30:
        probe.send(walking(f), 1.0 + 0.1 * f)
        spin(executor, lambda: False, timeout=0.05)
        f += 1
    assert node.restarts == 1
    assert node.dropped["stale"] - stale_before == RESTART_AFTER - 1
    for g in range(f, f + 3):
        probe.send(walking(g), 1.0 + 0.1 * g)
    assert spin(executor, lambda: len(probe.tracks) >= 7)
    assert conversions.stamp_to_seconds(probe.tracks[-1].header.stamp) < 10.0
    ids = conversions.table_to_records(probe.tracks[-1], TRACK_DTYPE)["track_id"]
    assert len(ids) and min(ids) > 2  # a fresh tracker, but no id given twice


def test_a_parameter_change_at_run_time_is_refused(ros_context):
    node = make_node(ros_context)  # the tracker is built from the parameters at start
    try:
        refused = node.set_parameters([Parameter("tracker.high_score", value=0.3)])[0]
        assert not refused.successful and "restart the node" in refused.reason
        assert node.get_parameter("tracker.high_score").value == node.config.tracker.high_score
    finally:
        node.destroy_node()


def test_bad_parameter_is_a_config_error(ros_context):
    with pytest.raises(ConfigError, match="motion_cost"):
        make_node(ros_context, **{"tracker.motion_cost": "euclid"})


def test_parameter_file_gives_the_default_config(ros_context):
    params = Path(__file__).resolve().parents[2] / "config" / "tracking.yaml"
    node = TrackingNode(context=ros_context, cli_args=["--ros-args", "--params-file", str(params)])
    try:
        assert node.config == TrackingNodeConfig()
    finally:
        node.destroy_node()
