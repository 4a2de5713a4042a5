"""Every ROS message <-> numpy conversion of SeekNet, as pure functions.

Nothing here needs a running graph: each function takes or returns plain message objects and
numpy arrays, so nodes stay thin and the conversions are tested on their own. Decoders raise
``ValueError`` with a message that names what is wrong (step, size, encoding, fields), so a node
can log the message, drop the input and keep running.

Decoding is zero-copy where the wire layout allows it: the returned array is a view of the
message's ``data`` buffer (``np.frombuffer``) and shares its memory. Encoding writes the buffer
in one ``tobytes()`` copy; Python lists of pixels or ranges are never built.

Conventions (REP-103): metres, radians, seconds; x forward, y left, z up; yaw counter-clockwise
about z. Velocity commands are unicycle actions ``[v, w]`` = ``[linear.x, angular.z]``.
"""

from __future__ import annotations

import array
import math
import sys
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, Quaternion, Twist
from nav_msgs.msg import OccupancyGrid, Odometry
from sensor_msgs.msg import CameraInfo, Image, LaserScan, PointCloud2, PointField
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from seeknet_core.policy.planning import GridMap
from seeknet_core.records import TRACK_CONFIRMED, TRACK_LOST

# encoding -> (element dtype, channels). Colour arrays are always RGB in memory; the encoding
# only decides the byte order on the wire.
IMAGE_ENCODINGS: dict[str, tuple[np.dtype, int]] = {
    "rgb8": (np.dtype(np.uint8), 3),
    "bgr8": (np.dtype(np.uint8), 3),
    "mono8": (np.dtype(np.uint8), 1),
    "mono16": (np.dtype(np.uint16), 1),
}

# numpy element type -> sensor_msgs/PointField datatype constant (PointField.msg).
POINT_FIELD_DATATYPES: dict[np.dtype, int] = {
    np.dtype("i1"): PointField.INT8,
    np.dtype("u1"): PointField.UINT8,
    np.dtype("<i2"): PointField.INT16,
    np.dtype("<u2"): PointField.UINT16,
    np.dtype("<i4"): PointField.INT32,
    np.dtype("<u4"): PointField.UINT32,
    np.dtype("<f4"): PointField.FLOAT32,
    np.dtype("<f8"): PointField.FLOAT64,
}

_NATIVE_BIG_ENDIAN = sys.byteorder == "big"
_INT32_MAX = 2**31 - 1


# --------------------------------------------------------------------------------------------
# Stamps and headers


def seconds_to_stamp(seconds: float) -> Time:
    """A ``builtin_interfaces/Time`` from seconds (rounded to the nearest nanosecond).

    Raises:
        ValueError: ``seconds`` is not finite or does not fit the int32 ``sec`` field.
    """
    if not math.isfinite(seconds):
        raise ValueError(f"stamp must be a finite number of seconds, got {seconds}")
    sec, nanosec = divmod(round(seconds * 1e9), 1_000_000_000)
    if not -(2**31) <= sec <= _INT32_MAX:
        raise ValueError(f"stamp {seconds} s does not fit builtin_interfaces/Time (int32 sec)")
    return Time(sec=int(sec), nanosec=int(nanosec))


def stamp_to_seconds(stamp: Time) -> float:
    """Seconds of a ``builtin_interfaces/Time`` (``sec + nanosec * 1e-9``)."""
    return stamp.sec + stamp.nanosec * 1e-9


def make_header(seconds: float, frame_id: str) -> Header:
    """A ``std_msgs/Header`` stamped at ``seconds`` in ``frame_id``."""
    return Header(stamp=seconds_to_stamp(seconds), frame_id=frame_id)


# --------------------------------------------------------------------------------------------
# Images


def _encoding_layout(encoding: str) -> tuple[np.dtype, int]:
    if encoding not in IMAGE_ENCODINGS:
        supported = ", ".join(IMAGE_ENCODINGS)
        raise ValueError(f"unsupported image encoding {encoding!r} (supported: {supported})")
    return IMAGE_ENCODINGS[encoding]


def _unpack_image(msg: Image, allow_empty: bool) -> np.ndarray:
    dtype, channels = _encoding_layout(msg.encoding)
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if (height == 0 or width == 0) and not allow_empty:
        raise ValueError(f"empty image ({height} x {width} pixels, encoding {msg.encoding})")
    row_bytes = width * channels * dtype.itemsize
    if step < row_bytes:
        raise ValueError(
            f"image step {step} is smaller than width * channels * bytes = {row_bytes} "
            f"({width} x {channels} x {dtype.itemsize} for {msg.encoding})"
        )
    if len(msg.data) != step * height:
        raise ValueError(
            f"image data holds {len(msg.data)} bytes, expected step * height = "
            f"{step} * {height} = {step * height}"
        )
    rows = np.frombuffer(msg.data, np.uint8).reshape(height, step)[:, :row_bytes]
    if dtype.itemsize > 1:
        wire = dtype.newbyteorder(">" if msg.is_bigendian else "<")
        pixels = rows.view(wire)
        if bool(msg.is_bigendian) != _NATIVE_BIG_ENDIAN:
            pixels = pixels.astype(dtype)  # the one case that must copy: swap to native order
    else:
        pixels = rows
    if channels > 1:
        pixels = pixels.reshape(height, width, channels)
        if msg.encoding == "bgr8":
            pixels = pixels[..., ::-1]
    return pixels


def image_to_array(msg: Image) -> np.ndarray:
    """Decode a ``sensor_msgs/Image`` into a numpy array, without copying where possible.

    Rows padded beyond ``width * channels * bytes`` (``step`` larger than needed) are cropped by
    a strided view; ``mono16`` follows ``is_bigendian`` and comes back in native byte order.
    The result is a read-through view of ``msg.data`` that is not C-contiguous for padded rows
    and for ``bgr8`` (negative channel stride): pass it through ``np.ascontiguousarray`` before
    handing it to OpenCV, and copy it before changing it.

    Args:
        msg: an image with encoding ``rgb8``, ``bgr8``, ``mono8`` or ``mono16``.

    Returns:
        ``(H, W, 3) uint8`` in RGB channel order for ``rgb8`` and ``bgr8`` (a bgr8 image is
        reversed by a view), ``(H, W) uint8`` for ``mono8``, ``(H, W) uint16`` for ``mono16``.

    Raises:
        ValueError: unsupported encoding, empty image, ``step`` too small, or a data size that
            is not ``step * height``.
    """
    return _unpack_image(msg, allow_empty=False)


def _infer_encoding(pixels: np.ndarray) -> str:
    if pixels.ndim == 3 and pixels.shape[2] == 3 and pixels.dtype == np.uint8:
        return "rgb8"
    if pixels.ndim == 2 and pixels.dtype == np.uint8:
        return "mono8"
    if pixels.ndim == 2 and pixels.dtype == np.uint16:
        return "mono16"
    raise ValueError(
        f"cannot infer an image encoding for an array of shape {pixels.shape} and dtype "
        f"{pixels.dtype}: expected (H, W, 3) uint8, (H, W) uint8 or (H, W) uint16"
    )


def _pack_image(pixels: np.ndarray, header: Header, encoding: str) -> Image:
    dtype, channels = _encoding_layout(encoding)
    expected_ndim = 3 if channels > 1 else 2
    if (
        pixels.ndim != expected_ndim
        or (channels > 1 and pixels.shape[2] != channels)
        or pixels.dtype != dtype
    ):
        shape = "(H, W, 3)" if channels > 1 else "(H, W)"
        raise ValueError(
            f"encoding {encoding} needs a {shape} {dtype} array, got shape {pixels.shape} "
            f"and dtype {pixels.dtype}"
        )
    if encoding == "bgr8":
        pixels = pixels[..., ::-1]
    wire = np.ascontiguousarray(pixels, dtype=dtype.newbyteorder("<"))
    height, width = pixels.shape[:2]
    return Image(
        header=header,
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=width * channels * dtype.itemsize,
        data=wire.tobytes(),
    )


def array_to_image(pixels: np.ndarray, header: Header, encoding: str | None = None) -> Image:
    """Encode an array as a ``sensor_msgs/Image`` (little-endian, unpadded rows).

    Args:
        pixels: ``(H, W, 3) uint8`` RGB for ``rgb8``/``bgr8`` (``bgr8`` reverses the channels on
            the wire), ``(H, W) uint8`` for ``mono8``, ``(H, W) uint16`` for ``mono16``.
        header: stamp and frame of the image.
        encoding: one of ``IMAGE_ENCODINGS``; inferred from shape and dtype when ``None``
            (rgb8, mono8 or mono16).

    Raises:
        ValueError: an empty array, or shape/dtype not matching the encoding.
    """
    pixels = np.asarray(pixels)
    encoding = encoding or _infer_encoding(pixels)
    if pixels.size == 0:
        raise ValueError(f"empty image: array of shape {pixels.shape}")
    return _pack_image(pixels, header, encoding)


def labels_to_image(labels: np.ndarray, header: Header) -> Image:
    """An instance label image ``(H, W) uint16`` (id + 1 per pixel, 0 = none) as ``mono16``."""
    labels = np.asarray(labels)
    if labels.ndim != 2 or labels.dtype != np.uint16:
        raise ValueError(
            f"labels must be an (H, W) uint16 array, got shape {labels.shape} and dtype "
            f"{labels.dtype}"
        )
    return array_to_image(labels, header, "mono16")


def image_to_labels(msg: Image) -> np.ndarray:
    """Decode a ``mono16`` label image to ``(H, W) uint16`` (raises ValueError otherwise)."""
    if msg.encoding != "mono16":
        raise ValueError(f"a label image must be mono16, got encoding {msg.encoding!r}")
    return image_to_array(msg)


def masks_to_image(masks: np.ndarray, header: Header) -> Image:
    """Encode an amodal mask stack as one ``mono8`` image of height ``N * H``.

    Mask ``i`` occupies rows ``i * H`` to ``(i + 1) * H`` with 255 inside and 0 outside, in
    detection-index order (docs/DESIGN.md). ``N = 0`` gives an image of height 0 and width W.

    Args:
        masks: ``(N, H, W)`` boolean (or any numeric dtype, nonzero = inside).
        header: the header of the camera image the masks belong to.
    """
    masks = np.asarray(masks)
    if masks.ndim != 3 or masks.shape[1] == 0 or masks.shape[2] == 0:
        raise ValueError(f"masks must be an (N, H, W) array with H, W > 0, got {masks.shape}")
    count, height, width = masks.shape
    stacked = np.where(masks.reshape(count * height, width), np.uint8(255), np.uint8(0))
    return _pack_image(stacked, header, "mono8")


def image_to_masks(msg: Image, mask_height: int) -> np.ndarray:
    """Decode an amodal mask stack (see ``masks_to_image``) into ``(N, H, W)`` bool.

    Args:
        msg: a ``mono8`` image of height ``N * mask_height``.
        mask_height: ``H``, the height of the camera image the masks belong to, pixels.

    Raises:
        ValueError: wrong encoding, or a height that is not a multiple of ``mask_height``.
    """
    if msg.encoding != "mono8":
        raise ValueError(f"an amodal mask stack must be mono8, got encoding {msg.encoding!r}")
    if mask_height <= 0:
        raise ValueError(f"mask_height must be positive, got {mask_height}")
    if msg.height % mask_height != 0:
        raise ValueError(
            f"mask stack height {msg.height} is not a multiple of the mask height {mask_height}"
        )
    stacked = _unpack_image(msg, allow_empty=True)
    return (stacked != 0).reshape(msg.height // mask_height, mask_height, msg.width)


# --------------------------------------------------------------------------------------------
# Laser scans


def scan_to_array(msg: LaserScan, clip: bool = False) -> np.ndarray:
    """The ranges of a ``sensor_msgs/LaserScan`` as ``(N,) float32`` metres.

    The beam count must agree with the angles: ``N = round((angle_max - angle_min) /
    angle_increment) + 1`` (``angle_max`` is the angle of the last beam).

    Non-finite values follow REP-117: ``+inf`` = no return within ``range_max``, ``-inf`` = an
    object closer than ``range_min``, ``NaN`` = an invalid reading. With ``clip=False`` they are
    returned unchanged (a zero-copy view). With ``clip=True`` (a copy, for learned policies that
    need finite inputs) ``+inf`` and ``NaN`` become ``range_max`` (no information is treated
    like free space up to the sensor's reach, as CrowdMove's simulator reports misses),
    ``-inf`` becomes ``range_min``, and every value is clipped to ``[range_min, range_max]``.

    Raises:
        ValueError: a non-finite angle increment (zero is allowed for a single beam), or a beam
            count that does not match the angles.
    """
    increment = float(msg.angle_increment)
    if not math.isfinite(increment):
        raise ValueError(f"scan angle_increment must be finite, got {increment}")
    if increment == 0.0:  # a single beam: angle_min == angle_max
        if msg.angle_max != msg.angle_min:
            raise ValueError("scan angle_increment is 0 but angle_min != angle_max")
        span = 0.0
    else:
        span = (float(msg.angle_max) - float(msg.angle_min)) / increment
    if not math.isfinite(span) or span < -0.5:
        raise ValueError(
            f"scan angles min={msg.angle_min}, max={msg.angle_max}, increment={increment} "
            "are inconsistent"
        )
    expected = round(span) + 1
    ranges = np.frombuffer(msg.ranges, np.float32)
    if ranges.shape[0] != expected:
        raise ValueError(
            f"scan has {ranges.shape[0]} ranges but angle_min={msg.angle_min:.6f}, "
            f"angle_max={msg.angle_max:.6f}, angle_increment={increment:.6f} describe {expected}"
        )
    if not clip:
        return ranges
    range_min, range_max = float(msg.range_min), float(msg.range_max)
    cleaned = np.where(np.isnan(ranges), np.float32(range_max), ranges)
    return np.clip(cleaned, range_min, range_max).astype(np.float32, copy=False)


def array_to_scan(
    ranges: np.ndarray,
    header: Header,
    angle_min: float,
    angle_increment: float,
    range_min: float,
    range_max: float,
    scan_time: float = 0.0,
    time_increment: float = 0.0,
) -> LaserScan:
    """Encode ``(N,)`` ranges (metres, beam ``i`` at ``angle_min + i * angle_increment``).

    ``angle_max`` is set to the angle of the last beam. Values are written as they are
    (``inf`` for no return, REP-117).
    """
    ranges = np.asarray(ranges, dtype=np.float32)
    if ranges.ndim != 1 or ranges.shape[0] == 0:
        raise ValueError(f"ranges must be a non-empty (N,) array, got shape {ranges.shape}")
    if not math.isfinite(angle_increment) or (angle_increment == 0.0 and ranges.shape[0] > 1):
        raise ValueError(
            f"angle_increment must be finite, and nonzero for several beams, got {angle_increment}"
        )
    return LaserScan(
        header=header,
        angle_min=float(angle_min),
        angle_max=float(angle_min + (ranges.shape[0] - 1) * angle_increment),
        angle_increment=float(angle_increment),
        time_increment=float(time_increment),
        scan_time=float(scan_time),
        range_min=float(range_min),
        range_max=float(range_max),
        ranges=array.array("f", ranges.tobytes()),
    )


# --------------------------------------------------------------------------------------------
# Tables: sensor_msgs/PointCloud2 with one point per record


def _table_fields(dtype: np.dtype) -> list[tuple[str, int, int, int]]:
    if dtype.names is None:
        raise ValueError(f"a table needs a structured dtype, got {dtype}")
    fields = []
    for name in dtype.names:
        field_dtype, offset = dtype.fields[name][:2]
        if field_dtype.subdtype is not None:
            raise ValueError(f"table field {name!r} is an array ({field_dtype}); use scalars")
        datatype = POINT_FIELD_DATATYPES.get(field_dtype.newbyteorder("<"))
        if datatype is None:
            raise ValueError(
                f"table field {name!r} has type {field_dtype}, which PointField cannot carry"
            )
        fields.append((name, int(offset), datatype, 1))
    return fields


def _describe_fields(fields: Sequence[tuple[str, int, int, int]]) -> str:
    return ", ".join(f"{n}@{o}:{d}x{c}" for n, o, d, c in fields)


def records_to_table(records: np.ndarray, header: Header) -> PointCloud2:
    """Encode a 1-D structured array as a ``sensor_msgs/PointCloud2`` table.

    ``height = 1``, ``width`` = number of rows, one ``PointField`` per dtype field (name, byte
    offset, datatype FLOAT32 = 7 / UINT32 = 6 / INT32 = 5 ..., count 1), little-endian,
    ``point_step = dtype.itemsize``. Decode with ``table_to_records(msg, dtype)``.
    """
    records = np.asarray(records)
    if records.ndim != 1:
        raise ValueError(f"records must be a 1-D structured array, got shape {records.shape}")
    fields = _table_fields(records.dtype)
    wire = np.ascontiguousarray(records, dtype=records.dtype.newbyteorder("<"))
    return PointCloud2(
        header=header,
        height=1,
        width=records.shape[0],
        fields=[PointField(name=n, offset=o, datatype=d, count=c) for n, o, d, c in fields],
        is_bigendian=False,
        point_step=records.dtype.itemsize,
        row_step=records.dtype.itemsize * records.shape[0],
        data=wire.tobytes(),
        is_dense=True,
    )


def table_to_records(msg: PointCloud2, dtype: np.dtype) -> np.ndarray:
    """Decode a PointCloud2 table into a 1-D array of ``dtype`` (zero-copy when little-endian).

    Args:
        msg: a table written by ``records_to_table`` or any encoder with the same layout.
        dtype: the expected record dtype, e.g. ``seeknet_core.records.GT_PERSON_DTYPE``.

    Raises:
        ValueError: fields (names, offsets, datatypes, counts, order) differ from ``dtype``, or
            height, point_step, row_step or the data size are inconsistent.
    """
    dtype = np.dtype(dtype)
    expected = _table_fields(dtype)
    got = [(f.name, int(f.offset), int(f.datatype), int(f.count)) for f in msg.fields]
    if got != expected:
        raise ValueError(
            f"table fields do not match the expected record layout: expected "
            f"[{_describe_fields(expected)}], got [{_describe_fields(got)}] "
            "(name@offset:datatype x count)"
        )
    height, width = int(msg.height), int(msg.width)
    if width > 0 and height != 1:
        raise ValueError(f"a table must have height 1, got height {height}")
    if int(msg.point_step) != dtype.itemsize:
        raise ValueError(f"table point_step {msg.point_step} != record size {dtype.itemsize}")
    if int(msg.row_step) != dtype.itemsize * width:
        raise ValueError(
            f"table row_step {msg.row_step} != point_step * width = {dtype.itemsize * width}"
        )
    if len(msg.data) != dtype.itemsize * width * height:
        raise ValueError(
            f"table data holds {len(msg.data)} bytes, expected {dtype.itemsize * width} "
            f"({width} records of {dtype.itemsize} bytes)"
        )
    if width == 0:
        return np.zeros(0, dtype=dtype)
    records = np.frombuffer(msg.data, dtype.newbyteorder(">" if msg.is_bigendian else "<"))
    if bool(msg.is_bigendian) != _NATIVE_BIG_ENDIAN:
        records = records.astype(dtype)
    return records


# --------------------------------------------------------------------------------------------
# Velocity commands


def action_to_twist(action: Sequence[float] | np.ndarray) -> Twist:
    """A unicycle action ``[v, w]`` (m/s, rad/s) as a Twist (``linear.x``, ``angular.z``)."""
    values = np.asarray(action, dtype=np.float64).reshape(-1)
    if values.shape != (2,):
        raise ValueError(f"an action is [v, w], got {values.shape[0]} values")
    twist = Twist()
    twist.linear.x = float(values[0])
    twist.angular.z = float(values[1])
    return twist


def twist_to_action(msg: Twist) -> np.ndarray:
    """``(2,) float64 [v, w]`` from a Twist; other components are ignored (unicycle).

    Raises:
        ValueError: ``linear.x`` or ``angular.z`` is NaN or infinite.
    """
    action = np.array([msg.linear.x, msg.angular.z], dtype=np.float64)
    if not np.all(np.isfinite(action)):
        raise ValueError(
            f"velocity command must be finite, got linear.x={msg.linear.x}, "
            f"angular.z={msg.angular.z}"
        )
    return action


# --------------------------------------------------------------------------------------------
# Poses and odometry (planar: x, y, yaw)


def yaw_to_quaternion(yaw: float) -> Quaternion:
    """The quaternion of a rotation by ``yaw`` radians about +z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


def quaternion_to_yaw(q: Quaternion) -> float:
    """Yaw (rotation about +z, radians in (-pi, pi]) of a quaternion, normalising it first.

    Raises:
        ValueError: a non-finite or zero-norm quaternion.
    """
    values = np.array([q.x, q.y, q.z, q.w], dtype=np.float64)
    norm = float(np.linalg.norm(values))
    if not math.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"quaternion must be finite and non-zero, got {values.tolist()}")
    x, y, z, w = values / norm
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def array_to_pose(pose: Sequence[float] | np.ndarray) -> Pose:
    """A ``geometry_msgs/Pose`` on the floor (z = 0) from ``[x, y, yaw]`` (metres, radians)."""
    x, y, yaw = (float(v) for v in np.asarray(pose, dtype=np.float64).reshape(3))
    msg = Pose()
    msg.position.x, msg.position.y = x, y
    msg.orientation = yaw_to_quaternion(yaw)
    return msg


def pose_to_array(msg: Pose) -> np.ndarray:
    """``(3,) float64 [x, y, yaw]`` of a Pose (z, roll and pitch dropped).

    Raises:
        ValueError: a non-finite x or y, or a non-finite or zero-norm quaternion.
    """
    x, y = float(msg.position.x), float(msg.position.y)
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"pose position must be finite, got x={x}, y={y}")
    return np.array([x, y, quaternion_to_yaw(msg.orientation)])


def pose_velocity_to_odometry(
    pose: Sequence[float] | np.ndarray,
    velocity: Sequence[float] | np.ndarray,
    header: Header,
    child_frame_id: str,
) -> Odometry:
    """A ``nav_msgs/Odometry``: pose ``[x, y, yaw]`` in ``header.frame_id`` and velocity
    ``[v, w]`` in ``child_frame_id`` (``twist.linear.x``, ``twist.angular.z``).

    Covariances are left at zero (the simulator's odometry is exact).
    """
    v, w = (float(value) for value in np.asarray(velocity, dtype=np.float64).reshape(2))
    msg = Odometry(header=header, child_frame_id=child_frame_id)
    msg.pose.pose = array_to_pose(pose)
    msg.twist.twist.linear.x = v
    msg.twist.twist.angular.z = w
    return msg


def odometry_to_pose_velocity(msg: Odometry) -> tuple[np.ndarray, np.ndarray]:
    """``([x, y, yaw], [v, w])`` of an Odometry message, both float64.

    Raises:
        ValueError: a non-finite pose (see :func:`pose_to_array`) or velocity.
    """
    twist = msg.twist.twist
    velocity = np.array([twist.linear.x, twist.angular.z], dtype=np.float64)
    if not np.all(np.isfinite(velocity)):
        raise ValueError(f"odometry velocity must be finite, got {velocity.tolist()}")
    return pose_to_array(msg.pose.pose), velocity


# --------------------------------------------------------------------------------------------
# Camera intrinsics


def camera_info_from_K(K: np.ndarray, width: int, height: int, header: Header) -> CameraInfo:
    """``sensor_msgs/CameraInfo`` of an ideal pinhole camera (no distortion, ``R = I``).

    Args:
        K: ``(3, 3)`` intrinsics in pixels ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``.
        width, height: image size, pixels.
        header: the header of the images it describes (frame: the optical frame).
    """
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"K must be a finite (3, 3) matrix with fx, fy > 0, got {K.tolist()}")
    projection = np.zeros((3, 4))
    projection[:, :3] = K
    return CameraInfo(
        header=header,
        height=int(height),
        width=int(width),
        distortion_model="plumb_bob",
        d=[0.0] * 5,
        k=K.reshape(9),
        r=np.eye(3).reshape(9),
        p=projection.reshape(12),
    )


def camera_info_to_K(msg: CameraInfo) -> np.ndarray:
    """``(3, 3)`` intrinsics of a CameraInfo (raises ValueError for an uncalibrated one)."""
    K = np.asarray(msg.k, dtype=np.float64).reshape(3, 3)
    if not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"camera_info has no valid intrinsics (K = {K.reshape(9).tolist()})")
    return K


# --------------------------------------------------------------------------------------------
# Track markers

# RGBA per track state: confirmed green, lost grey, tentative amber.
TRACK_STATE_COLOURS: dict[int, tuple[float, float, float, float]] = {
    TRACK_CONFIRMED: (0.1, 0.85, 0.2, 1.0),
    TRACK_LOST: (0.6, 0.6, 0.6, 0.8),
}
TENTATIVE_COLOUR = (1.0, 0.7, 0.0, 0.8)


def tracks_to_markers(
    tracks: np.ndarray,
    header: Header,
    focal_px: float,
    principal: tuple[float, float],
    person_height: float,
    lifetime: float,
) -> MarkerArray:
    """Markers for RViz/Foxglove: a rectangle and an id label per track, in the camera frame.

    A box ``(u0, v0, u1, v1)`` is placed at the depth ``Z = f * person_height / h`` its pixel
    height implies and back-projected through the pinhole model (optical frame: x right,
    y down, z forward), so the rectangles stand where the people are. The first marker
    deletes every marker of the previous frame.

    Args:
        tracks: ``TRACK_DTYPE`` rows.
        header: the source image's header (stamp and optical frame).
        focal_px: focal length, pixels.
        principal: ``(px, py)`` principal point, pixels.
        person_height: assumed person height, metres.
        lifetime: seconds each marker lives without an update.

    Returns:
        ``DELETEALL``, then per track a ``LINE_STRIP`` (ns ``tracks``) and a
        ``TEXT_VIEW_FACING`` "id p=pursuit" (ns ``track_ids``), both with id = track id.
    """
    if focal_px <= 0.0 or person_height <= 0.0 or lifetime < 0.0:
        raise ValueError(
            f"need focal_px > 0, person_height > 0 and lifetime >= 0, got {focal_px}, "
            f"{person_height}, {lifetime}"
        )
    px, py = principal
    seconds = int(lifetime)
    life = Duration(sec=seconds, nanosec=round((lifetime - seconds) * 1e9))
    markers = [Marker(header=header, action=Marker.DELETEALL)]
    for row in tracks:
        height = max(float(row["y_max"] - row["y_min"]), 1.0)
        depth = focal_px * person_height / height
        x0, x1 = ((float(row[k]) - px) * depth / focal_px for k in ("x_min", "x_max"))
        y0, y1 = ((float(row[k]) - py) * depth / focal_px for k in ("y_min", "y_max"))
        colour = ColorRGBA()
        colour.r, colour.g, colour.b, colour.a = TRACK_STATE_COLOURS.get(
            int(row["state"]), TENTATIVE_COLOUR
        )
        box = Marker(header=header, ns="tracks", id=int(row["track_id"]), type=Marker.LINE_STRIP)
        box.action = Marker.ADD
        box.pose.orientation.w = 1.0
        box.scale.x = 0.03
        box.color = colour
        box.lifetime = life
        box.points = [
            Point(x=x, y=y, z=depth) for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0))
        ]
        text = Marker(
            header=header, ns="track_ids", id=int(row["track_id"]), type=Marker.TEXT_VIEW_FACING
        )
        text.action = Marker.ADD
        text.pose.position = Point(x=0.5 * (x0 + x1), y=y0 - 0.1, z=depth)
        text.pose.orientation.w = 1.0
        text.scale.z = 0.25
        text.color = colour
        text.lifetime = life
        text.text = f"{int(row['track_id'])} p={float(row['pursuit']):.2f}"
        markers += [box, text]
    return MarkerArray(markers=markers)


def grid_to_occupancy(grid: GridMap, origin: np.ndarray, header: Header) -> OccupancyGrid:
    """A ``nav_msgs/OccupancyGrid`` of ``grid`` whose cell (0, 0) corner lies at ``origin``
    (x, y, yaw) in ``header.frame_id``."""
    msg = OccupancyGrid(header=header)
    rows, cols = grid.heights.shape
    msg.info.map_load_time = header.stamp
    msg.info.resolution = float(grid.resolution)
    msg.info.width, msg.info.height = cols, rows
    msg.info.origin = array_to_pose(origin)
    msg.data = array.array("b", grid.to_occupancy().tobytes())  # the fast path of int8[]
    return msg


def occupancy_to_grid(msg: OccupancyGrid) -> tuple[GridMap, np.ndarray]:
    """A ``nav_msgs/OccupancyGrid`` as a ``GridMap`` in its own frame and the ``(3,)`` pose
    (x, y, yaw) of that frame (its ``info.origin``) in the message's frame.

    Raises:
        UserError: the data does not hold ``width * height`` cells or the resolution is not
            positive.
    """
    info = msg.info
    data = np.asarray(msg.data, dtype=np.int8)  # array.array: the buffer, no list
    grid = GridMap.from_occupancy(data, info.width, info.height, info.resolution)
    return grid, pose_to_array(info.origin)
