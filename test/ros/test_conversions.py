"""Message <-> numpy conversions, tested on plain message objects (no graph, no rclpy.init)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion, Twist
from sensor_msgs.msg import Image, LaserScan, PointField
from visualization_msgs.msg import Marker

from seeknet_core.records import (
    DETECTION_DTYPE,
    GT_PERSON_DTYPE,
    TRACK_CONFIRMED,
    TRACK_DTYPE,
    TRACK_TENTATIVE,
)
from seeknet_ros import conversions as cv


@pytest.fixture
def header():
    return cv.make_header(12.5, "robot_0/camera_optical")


@pytest.fixture
def rng():
    return np.random.default_rng(7)


# ---- stamps -------------------------------------------------------------------------------


@pytest.mark.parametrize("seconds", [0.0, 1.5, 1e-9, 1234567.000000001, -0.25])
def test_stamp_round_trip(seconds):
    stamp = cv.seconds_to_stamp(seconds)
    assert 0 <= stamp.nanosec < 1_000_000_000
    assert cv.stamp_to_seconds(stamp) == pytest.approx(seconds, abs=1e-9)


def test_stamp_fields_and_bad_values():
    assert cv.seconds_to_stamp(3.000000002) == Time(sec=3, nanosec=2)
    assert cv.seconds_to_stamp(-0.25) == Time(sec=-1, nanosec=750_000_000)
    with pytest.raises(ValueError, match="finite"):
        cv.seconds_to_stamp(float("nan"))
    with pytest.raises(ValueError, match="int32"):
        cv.seconds_to_stamp(3e9)


# ---- images -------------------------------------------------------------------------------


def test_rgb8_round_trip_is_zero_copy(header, rng):
    rgb = rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)
    msg = cv.array_to_image(rgb, header)
    assert (msg.encoding, msg.height, msg.width, msg.step) == ("rgb8", 24, 32, 96)
    assert msg.header.frame_id == "robot_0/camera_optical"
    decoded = cv.image_to_array(msg)
    np.testing.assert_array_equal(decoded, rgb)
    assert np.shares_memory(decoded, np.frombuffer(msg.data, np.uint8))


def test_bgr8_is_decoded_as_rgb(header):
    rgb = np.zeros((2, 3, 3), np.uint8)
    rgb[..., 0] = 200  # pure red
    msg = cv.array_to_image(rgb, header, "bgr8")
    wire = np.frombuffer(msg.data, np.uint8).reshape(2, 3, 3)
    assert np.all(wire[..., 2] == 200) and np.all(wire[..., 0] == 0)  # red is last on the wire
    np.testing.assert_array_equal(cv.image_to_array(msg), rgb)


def test_foreign_bgr8_with_padded_step():
    # A driver's bgr8 image, 5 x 4 pixels, rows padded from 12 to 16 bytes.
    bgr = np.arange(5 * 4 * 3, dtype=np.uint8).reshape(5, 4, 3)
    padded = np.full((5, 16), 0xEE, np.uint8)
    padded[:, :12] = bgr.reshape(5, 12)
    msg = Image(height=5, width=4, encoding="bgr8", step=16, data=padded.tobytes())
    decoded = cv.image_to_array(msg)
    assert decoded.shape == (5, 4, 3)
    np.testing.assert_array_equal(decoded, bgr[..., ::-1])
    assert not np.any(decoded == 0xEE)


@pytest.mark.parametrize("bigendian", [0, 1])
def test_mono16_padded_and_endianness(bigendian):
    values = np.array([[1, 256, 65535], [513, 0, 4660]], np.uint16)
    wire_dtype = ">u2" if bigendian else "<u2"
    rows = np.zeros((2, 8), np.uint8)  # 6 bytes of pixels + 2 bytes of padding per row
    rows[:, :6] = values.astype(wire_dtype).view(np.uint8).reshape(2, 6)
    msg = Image(height=2, width=3, encoding="mono16", is_bigendian=bigendian, step=8)
    msg.data = rows.tobytes()
    decoded = cv.image_to_array(msg)
    assert decoded.dtype == np.uint16
    np.testing.assert_array_equal(decoded, values)


def test_mono8_round_trip(header, rng):
    gray = rng.integers(0, 256, (7, 9), dtype=np.uint8)
    msg = cv.array_to_image(gray, header)
    assert msg.encoding == "mono8"
    np.testing.assert_array_equal(cv.image_to_array(msg), gray)


def test_labels_round_trip(header):
    labels = np.zeros((6, 8), np.uint16)
    labels[1:3, 2:5] = 1
    labels[4, :] = 300  # person id 299
    msg = cv.labels_to_image(labels, header)
    assert (msg.encoding, msg.step, msg.is_bigendian) == ("mono16", 16, 0)
    np.testing.assert_array_equal(cv.image_to_labels(msg), labels)
    with pytest.raises(ValueError, match="uint16"):
        cv.labels_to_image(labels.astype(np.int32), header)
    with pytest.raises(ValueError, match="mono16"):
        cv.image_to_labels(cv.array_to_image(labels.astype(np.uint8), header))


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"encoding": "yuv422"}, "unsupported image encoding 'yuv422'"),
        ({"step": 10}, "step 10 is smaller"),
        ({"data": bytes(5)}, r"expected step \* height"),
        ({"height": 0, "data": b""}, "empty image"),
        ({"width": 0, "step": 0, "data": b""}, "empty image"),
    ],
)
def test_malformed_images_raise(fields, match):
    good = {"height": 2, "width": 4, "encoding": "rgb8", "step": 12, "data": bytes(24)}
    msg = Image(**{**good, **fields})
    with pytest.raises(ValueError, match=match):
        cv.image_to_array(msg)


def test_array_to_image_rejects_wrong_arrays(header):
    with pytest.raises(ValueError, match="cannot infer"):
        cv.array_to_image(np.zeros((4, 4, 3), np.float32), header)
    with pytest.raises(ValueError, match="mono16 needs"):
        cv.array_to_image(np.zeros((4, 4), np.uint8), header, "mono16")
    with pytest.raises(ValueError, match="empty"):
        cv.array_to_image(np.zeros((0, 4, 3), np.uint8), header)


# ---- amodal mask stack --------------------------------------------------------------------


def test_mask_stack_round_trip(header, rng):
    masks = rng.random((3, 10, 12)) > 0.6
    msg = cv.masks_to_image(masks, header)
    assert (msg.encoding, msg.height, msg.width) == ("mono8", 30, 12)
    wire = np.frombuffer(msg.data, np.uint8).reshape(30, 12)
    assert set(np.unique(wire)) <= {0, 255}
    np.testing.assert_array_equal(wire[10:20] == 255, masks[1])  # mask 1 sits in rows 10..19
    np.testing.assert_array_equal(cv.image_to_masks(msg, 10), masks)


def test_empty_mask_stack(header):
    msg = cv.masks_to_image(np.zeros((0, 10, 12), bool), header)
    assert (msg.height, msg.width, len(msg.data)) == (0, 12, 0)
    assert cv.image_to_masks(msg, 10).shape == (0, 10, 12)


def test_mask_stack_errors(header):
    msg = cv.masks_to_image(np.ones((2, 10, 12), bool), header)
    with pytest.raises(ValueError, match="not a multiple"):
        cv.image_to_masks(msg, 7)
    with pytest.raises(ValueError, match="must be mono8"):
        cv.image_to_masks(cv.labels_to_image(np.zeros((20, 12), np.uint16), header), 10)
    with pytest.raises(ValueError, match=r"\(N, H, W\)"):
        cv.masks_to_image(np.ones((10, 12), bool), header)


# ---- laser scans --------------------------------------------------------------------------


def test_scan_round_trip(header):
    ranges = np.linspace(0.5, 5.5, 512, dtype=np.float32)
    ranges[10] = np.inf
    increment = math.pi / 511
    msg = cv.array_to_scan(ranges, header, -math.pi / 2, increment, 0.05, 6.0, scan_time=0.1)
    assert msg.angle_max == pytest.approx(math.pi / 2, abs=1e-6)
    decoded = cv.scan_to_array(msg)
    assert decoded.dtype == np.float32
    np.testing.assert_array_equal(decoded, ranges)


def test_scan_clip_policy(header):
    ranges = np.array([np.inf, -np.inf, np.nan, 0.01, 3.0, 9.0], np.float32)
    msg = cv.array_to_scan(ranges, header, 0.0, 0.1, 0.05, 6.0)
    np.testing.assert_array_equal(cv.scan_to_array(msg)[:2], ranges[:2])  # kept by default
    np.testing.assert_array_equal(
        cv.scan_to_array(msg, clip=True), np.array([6.0, 0.05, 6.0, 0.05, 3.0, 6.0], np.float32)
    )


def test_scan_count_mismatch_raises():
    msg = LaserScan(angle_min=-1.0, angle_max=1.0, angle_increment=0.5, range_max=6.0)
    msg.ranges = [1.0] * 4  # the angles describe 5 beams
    with pytest.raises(ValueError, match=r"has 4 ranges .* describe 5"):
        cv.scan_to_array(msg)
    msg.angle_increment = 0.0
    with pytest.raises(ValueError, match="angle_increment is 0"):
        cv.scan_to_array(msg)
    msg.angle_increment = float("nan")
    with pytest.raises(ValueError, match="finite"):
        cv.scan_to_array(msg)


def test_single_beam_scan(header):
    msg = cv.array_to_scan(np.array([2.5], np.float32), header, 0.0, 0.0, 0.05, 6.0)
    np.testing.assert_array_equal(cv.scan_to_array(msg), [2.5])
    with pytest.raises(ValueError, match="nonzero for several beams"):
        cv.array_to_scan(np.ones(3, np.float32), header, 0.0, 0.0, 0.05, 6.0)


# ---- tables -------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", [GT_PERSON_DTYPE, DETECTION_DTYPE, TRACK_DTYPE])
def test_table_round_trip(header, rng, dtype):
    records = np.zeros(5, dtype)
    for name in dtype.names:
        kind = dtype.fields[name][0].kind
        if kind == "f":
            records[name] = rng.normal(size=5)
        elif kind == "u":
            records[name] = rng.integers(0, 2**32 - 1, 5)
        else:
            records[name] = rng.integers(-(2**31), 2**31 - 1, 5)
    msg = cv.records_to_table(records, header)
    assert (msg.height, msg.width, msg.point_step) == (1, 5, dtype.itemsize)
    assert [f.name for f in msg.fields] == list(dtype.names)
    decoded = cv.table_to_records(msg, dtype)
    np.testing.assert_array_equal(decoded, records)
    assert np.shares_memory(decoded, np.frombuffer(msg.data, np.uint8))  # zero-copy


def test_table_datatypes_follow_records():
    msg = cv.records_to_table(np.zeros(1, TRACK_DTYPE), cv.make_header(0.0, "map"))
    types = {f.name: f.datatype for f in msg.fields}
    assert types["track_id"] == PointField.UINT32 == 6
    assert types["score"] == PointField.FLOAT32 == 7
    assert types["detection_index"] == PointField.INT32 == 5


def test_empty_table(header):
    msg = cv.records_to_table(np.zeros(0, GT_PERSON_DTYPE), header)
    assert msg.width == 0
    decoded = cv.table_to_records(msg, GT_PERSON_DTYPE)
    assert decoded.shape == (0,) and decoded.dtype == GT_PERSON_DTYPE


def test_big_endian_table_is_decoded():
    records = np.zeros(3, DETECTION_DTYPE)
    records["score"] = [0.1, 0.5, 0.9]
    records["index"] = [0, 1, 70000]
    msg = cv.records_to_table(records, cv.make_header(0.0, "cam"))
    msg.is_bigendian = True
    msg.data = records.astype(DETECTION_DTYPE.newbyteorder(">")).tobytes()
    np.testing.assert_array_equal(cv.table_to_records(msg, DETECTION_DTYPE), records)


def test_table_with_wrong_fields_is_rejected(header):
    msg = cv.records_to_table(np.zeros(2, DETECTION_DTYPE), header)
    with pytest.raises(ValueError, match="table fields do not match"):
        cv.table_to_records(msg, GT_PERSON_DTYPE)
    msg.fields[6].datatype = PointField.FLOAT32  # index declared as float
    with pytest.raises(ValueError, match="index@24:7x1"):
        cv.table_to_records(msg, DETECTION_DTYPE)


def test_table_with_wrong_sizes_is_rejected(header):
    msg = cv.records_to_table(np.zeros(2, DETECTION_DTYPE), header)
    msg.data = msg.data[:-4]
    with pytest.raises(ValueError, match="data holds"):
        cv.table_to_records(msg, DETECTION_DTYPE)
    msg = cv.records_to_table(np.zeros(2, DETECTION_DTYPE), header)
    msg.row_step = 3
    with pytest.raises(ValueError, match="row_step"):
        cv.table_to_records(msg, DETECTION_DTYPE)
    with pytest.raises(ValueError, match="structured dtype"):
        cv.records_to_table(np.zeros(3, np.float32), header)


# ---- twist, poses, odometry, camera info --------------------------------------------------


def test_twist_round_trip():
    twist = cv.action_to_twist([0.7, -0.3])
    assert (twist.linear.x, twist.angular.z, twist.linear.y) == (0.7, -0.3, 0.0)
    np.testing.assert_array_equal(cv.twist_to_action(twist), [0.7, -0.3])


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_twist_raises(bad):
    twist = Twist()
    twist.angular.z = bad
    with pytest.raises(ValueError, match="finite"):
        cv.twist_to_action(twist)


@pytest.mark.parametrize("yaw", [0.0, 0.5, -2.0, math.pi - 1e-6, -math.pi + 1e-6])
def test_pose_round_trip(yaw):
    msg = cv.array_to_pose([1.5, -2.0, yaw])
    q = msg.orientation
    assert q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w == pytest.approx(1.0)
    np.testing.assert_allclose(cv.pose_to_array(msg), [1.5, -2.0, yaw], atol=1e-9)


def test_quaternion_to_yaw_normalises_and_rejects_zero():
    assert cv.quaternion_to_yaw(Quaternion(z=2.0, w=2.0)) == pytest.approx(math.pi / 2)
    with pytest.raises(ValueError, match="non-zero"):
        cv.quaternion_to_yaw(Quaternion(x=0.0, y=0.0, z=0.0, w=0.0))


def test_odometry_round_trip():
    header = cv.make_header(3.0, "robot_1/odom")
    msg = cv.pose_velocity_to_odometry([1.0, 2.0, 0.3], [0.5, -0.2], header, "robot_1/base_link")
    assert (msg.header.frame_id, msg.child_frame_id) == ("robot_1/odom", "robot_1/base_link")
    pose, velocity = cv.odometry_to_pose_velocity(msg)
    np.testing.assert_allclose(pose, [1.0, 2.0, 0.3])
    np.testing.assert_allclose(velocity, [0.5, -0.2])


@pytest.mark.parametrize(
    "field, value", [("x", math.nan), ("y", math.inf), ("v", math.nan), ("w", -math.inf)]
)
def test_odometry_with_a_non_finite_pose_or_velocity_is_refused(field, value):
    header = cv.make_header(3.0, "odom")
    msg = cv.pose_velocity_to_odometry([1.0, 2.0, 0.3], [0.5, -0.2], header, "base_link")
    if field in ("x", "y"):
        setattr(msg.pose.pose.position, field, value)
    elif field == "v":
        msg.twist.twist.linear.x = value
    else:
        msg.twist.twist.angular.z = value
    with pytest.raises(ValueError, match="finite"):
        cv.odometry_to_pose_velocity(msg)


def test_camera_info_round_trip(header):
    K = np.array([[228.5, 0.0, 160.0], [0.0, 228.5, 120.0], [0.0, 0.0, 1.0]])
    msg = cv.camera_info_from_K(K, 320, 240, header)
    assert (msg.width, msg.height, msg.distortion_model) == (320, 240, "plumb_bob")
    np.testing.assert_array_equal(np.asarray(msg.p).reshape(3, 4)[:, :3], K)
    np.testing.assert_array_equal(cv.camera_info_to_K(msg), K)
    with pytest.raises(ValueError, match="fx, fy > 0"):
        cv.camera_info_from_K(np.zeros((3, 3)), 320, 240, header)
    with pytest.raises(ValueError, match="no valid intrinsics"):
        cv.camera_info_to_K(type(msg)())


# ---- track markers ------------------------------------------------------------------------


def test_tracks_to_markers_back_projects_each_box_at_its_depth(header):
    tracks = np.zeros(2, dtype=TRACK_DTYPE)
    tracks["track_id"] = [4, 9]
    # Track 4: 100 px tall, centred 40 px right of the principal point; track 9 tentative.
    tracks["x_min"], tracks["x_max"] = [180.0, 10.0], [220.0, 30.0]
    tracks["y_min"], tracks["y_max"] = [70.0, 100.0], [170.0, 150.0]
    tracks["state"] = [TRACK_CONFIRMED, TRACK_TENTATIVE]
    tracks["pursuit"] = [0.25, 0.0]
    msg = cv.tracks_to_markers(tracks, header, 200.0, (160.0, 120.0), 1.7, 0.25)
    assert msg.markers[0].action == Marker.DELETEALL
    boxes = {m.id: m for m in msg.markers if m.ns == "tracks"}
    texts = {m.id: m for m in msg.markers if m.ns == "track_ids"}
    assert sorted(boxes) == sorted(texts) == [4, 9]
    box = boxes[4]
    assert box.type == Marker.LINE_STRIP and len(box.points) == 5
    depth = 200.0 * 1.7 / 100.0  # Z = f * person_height / h = 3.4 m
    corners = [(p.x, p.y, p.z) for p in box.points]
    assert corners[0] == pytest.approx((20.0 * depth / 200.0, -50.0 * depth / 200.0, depth))
    assert corners[2] == pytest.approx((60.0 * depth / 200.0, 50.0 * depth / 200.0, depth))
    assert corners[4] == corners[0]  # the rectangle is closed
    assert texts[4].text == "4 p=0.25" and texts[4].type == Marker.TEXT_VIEW_FACING
    assert (box.lifetime.sec, box.lifetime.nanosec) == (0, 250_000_000)
    assert box.color.g > box.color.r  # confirmed: green
    assert boxes[9].color.r > boxes[9].color.b  # tentative: amber
    assert all(m.header == header for m in msg.markers)


def test_tracks_to_markers_rejects_a_bad_camera(header):
    with pytest.raises(ValueError, match="focal_px"):
        cv.tracks_to_markers(np.zeros(0, dtype=TRACK_DTYPE), header, 0.0, (1.0, 1.0), 1.7, 0.5)
    empty = cv.tracks_to_markers(np.zeros(0, dtype=TRACK_DTYPE), header, 200.0, (1, 1), 1.7, 0)
    assert [m.action for m in empty.markers] == [Marker.DELETEALL]
