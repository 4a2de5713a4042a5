"""Record layouts shared by the core and the ROS tables (numpy structured dtypes).

Each dtype is the exact field list of one ``sensor_msgs/PointCloud2`` "table" topic (one point
per record, ``height = 1``): the README lists them for third-party decoders. Only 4-byte types
are used so that every field is aligned and PointCloud2 datatypes map one to one
(float32 -> FLOAT32 = 7, uint32 -> UINT32 = 6, int32 -> INT32 = 5).
Boxes are in pixels of the source camera image: (x_min, y_min, x_max, y_max), x right, y down.
"""

from __future__ import annotations

import numpy as np

# seeknet/detections: one row per detected person, in the segmentation node's output order.
DETECTION_DTYPE = np.dtype(
    [
        ("x_min", "<f4"),
        ("y_min", "<f4"),
        ("x_max", "<f4"),
        ("y_max", "<f4"),
        ("score", "<f4"),  # person confidence in [0, 1]
        ("visible_fraction", "<f4"),  # estimated visible / amodal area in [0, 1]
        ("index", "<u4"),  # label image value - 1, and slot in the amodal mask stack
    ]
)

# Track states, as stored in TRACK_DTYPE["state"].
TRACK_TENTATIVE, TRACK_CONFIRMED, TRACK_LOST = 0, 1, 2

# seeknet/tracks: one row per live track (removed tracks are not published).
TRACK_DTYPE = np.dtype(
    [
        ("track_id", "<u4"),
        ("x_min", "<f4"),
        ("y_min", "<f4"),
        ("x_max", "<f4"),
        ("y_max", "<f4"),
        ("score", "<f4"),  # latest detection confidence of the track
        ("visible_fraction", "<f4"),
        ("pursuit", "<f4"),  # how much the policy should seek this person, in [0, 1]
        ("state", "<u4"),  # TRACK_TENTATIVE / TRACK_CONFIRMED / TRACK_LOST
        ("age", "<u4"),  # frames since the track was born
        ("frames_since_seen", "<u4"),
        ("detection_index", "<i4"),  # row of this frame's detections it matched, -1 if none
    ]
)

# ground_truth/people: one row per person in the world, seen or not, for the camera's frame.
GT_PERSON_DTYPE = np.dtype(
    [
        ("person_id", "<u4"),  # stable id; instance label images carry person_id + 1
        ("x_min", "<f4"),  # amodal box (full figure, as if nothing occluded it)
        ("y_min", "<f4"),
        ("x_max", "<f4"),
        ("y_max", "<f4"),
        ("visible_x_min", "<f4"),  # visible (modal) box; all zero when not visible
        ("visible_y_min", "<f4"),
        ("visible_x_max", "<f4"),
        ("visible_y_max", "<f4"),
        ("visible_fraction", "<f4"),  # visible pixels / amodal pixels in [0, 1]
        ("distance", "<f4"),  # metres from the camera
        ("bearing", "<f4"),  # radians, counter-clockwise from the optical axis (left positive)
        ("map_x", "<f4"),  # person position in the map frame, metres
        ("map_y", "<f4"),
    ]
)

# collisions (per robot namespace): one row per contact the simulator detected this step.
COLLISION_KINDS = ("wall", "obstacle", "person", "robot")
COLLISION_DTYPE = np.dtype(
    [
        ("robot_id", "<u4"),  # Robot.id of the robot that touched something
        ("kind", "<u4"),  # index into COLLISION_KINDS: 0 wall, 1 obstacle, 2 person, 3 robot
        ("other_id", "<i4"),  # wall/obstacle index in the world, or Person.id / Robot.id
        ("x", "<f4"),  # robot position (map, metres) where the contact was detected
        ("y", "<f4"),
    ]
)


def empty(dtype: np.dtype, n: int = 0) -> np.ndarray:
    """A zeroed record array of ``n`` rows."""
    return np.zeros(n, dtype=dtype)
