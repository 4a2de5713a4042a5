"""People's floor positions and velocities from the tracks, for the policy node.

In the simulator the controllers are handed every person's true position and velocity
(``ControlContext.people_xy`` / ``people_velocity``): ShortestPath keeps its distance from
people and the recovery dodges walkers with them. On a robot the policy node only has the
camera's tracks, the scan and odometry, so :class:`PeopleEstimator` estimates them:

- **Where**: the bearing of each confirmed, currently matched track comes from its amodal box
  centre column through the pinhole intrinsics; the depth from the box height, ``Z = f *
  person_height / h`` (the tracker's ego-motion model, ``tracking.tracker``), replaced by the
  LiDAR range along that bearing plus the person's radius where the two agree within
  ``lidar_agreement`` (the scan hits the person; a nearer return is an occluder, a farther one
  a gap past them). Camera and LiDAR sit on the robot's rotation axis, looking along its
  heading (the simulator's robot; ``LidarConfig``, ``CameraConfig``).
- **How fast**: an alpha-beta filter per track id on the odometry-frame position, so the
  robot's own motion does not show up as the person's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from seeknet_core.config import ConfigError, help_field
from seeknet_core.policy.baselines import PERSON_HEIGHT
from seeknet_core.policy.planning import PERSON_RADIUS
from seeknet_core.records import TRACK_CONFIRMED


@dataclass(frozen=True)
class PeopleConfig:
    """How the policy node places tracked people on the floor."""

    person_height: float = help_field(
        PERSON_HEIGHT, "assumed person height, metres, for the depth from the box height"
    )
    person_radius: float = help_field(
        PERSON_RADIUS, "metres from the surface the LiDAR sees to the person's centre"
    )
    lidar_agreement: float = help_field(
        0.1,
        "use the LiDAR range when within this fraction of the box-height depth, [0, 1] (0.1:"
        " median 0.05 m, 90th percentile 0.41 m from the truth on families 1-4, true boxes)",
    )
    alpha: float = help_field(0.4, "alpha-beta filter: position gain, (0, 1]")
    beta: float = help_field(0.1, "alpha-beta filter: velocity gain, [0, 2)")
    walking_speed: float = help_field(
        0.3, "estimated speeds below this, m/s, are reported as standing (zero velocity)"
    )
    forget_after: float = help_field(
        1.0, "seconds without a detection after which a person's estimate is dropped"
    )

    def __post_init__(self) -> None:
        if self.person_height <= 0.0 or self.person_radius < 0.0:
            raise ConfigError("people: person_height must be > 0 and person_radius >= 0")
        if not 0.0 <= self.lidar_agreement <= 1.0:
            raise ConfigError("people.lidar_agreement: must be in [0, 1]")
        if not (0.0 < self.alpha <= 1.0 and 0.0 <= self.beta < 2.0):
            raise ConfigError("people: alpha must be in (0, 1] and beta in [0, 2)")
        if self.walking_speed < 0.0:
            raise ConfigError("people.walking_speed: must be >= 0 m/s")
        if self.forget_after <= 0.0:
            raise ConfigError("people.forget_after: must be > 0 seconds")


@dataclass
class _Person:
    xy: np.ndarray  # odometry frame, metres
    velocity: np.ndarray  # m/s
    seen: float  # time of the last detection, seconds
    updates: int = 1  # detections so far


def place_boxes(
    boxes: np.ndarray,
    K: np.ndarray,
    image_size: tuple[int, int],
    config: PeopleConfig,
    scan: tuple[np.ndarray, float, float] | None = None,
) -> np.ndarray:
    """Robot-frame floor positions of people seen as amodal boxes.

    A box cut by the image's top or bottom edge is shorter than the person, so its depth is
    only an upper bound: such a person is placed by the LiDAR alone (a return nearer than the
    bound), or not at all. A box cut by the left or right edge has its centre, so its bearing,
    off: that person is not placed.

    Args:
        boxes: ``(N, 4)`` amodal boxes ``(x_min, y_min, x_max, y_max)``, pixels.
        K: ``(3, 3)`` camera intrinsics.
        image_size: ``(height, width)``, pixels.
        config: person height and radius, LiDAR agreement.
        scan: ``(ranges (B,), angle_min, angle_increment)``, metres and radians, or None.

    Returns:
        ``(N, 2)`` (forward, left) of each person's centre, metres; NaN where unplaced.
    """
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    fx, cx = float(K[0, 0]), float(K[0, 2])
    height = np.maximum(boxes[:, 3] - boxes[:, 1], 1.0)
    bearing = np.arctan2(cx - 0.5 * (boxes[:, 0] + boxes[:, 2]), fx)  # left positive
    distance = fx * config.person_height / height / np.cos(bearing)  # along the ray
    rows, columns = image_size
    clipped = (boxes[:, 1] <= 0.5) | (boxes[:, 3] >= rows - 0.5)
    sideways = (boxes[:, 0] <= 0.5) | (boxes[:, 2] >= columns - 0.5)
    lidar = np.full(len(boxes), np.inf)
    if scan is not None:
        ranges, angle_min, increment = scan
        beam = np.rint((bearing - angle_min) / increment).astype(np.int64)
        inside = (beam >= 0) & (beam < len(ranges))
        lidar[inside] = np.asarray(ranges, np.float64)[beam[inside]] + config.person_radius
    margin = config.lidar_agreement * distance
    agree = np.isfinite(lidar) & np.where(
        clipped, lidar <= distance + margin, np.abs(lidar - distance) <= margin
    )
    distance = np.where(agree, lidar, np.where(clipped, np.nan, distance))
    distance[sideways] = np.nan
    return np.stack([distance * np.cos(bearing), distance * np.sin(bearing)], axis=1)


class PeopleEstimator:
    """Per-track floor positions and velocities in the odometry frame (module docstring)."""

    def __init__(self, config: PeopleConfig | None = None) -> None:
        self.config = config or PeopleConfig()
        self._people: dict[int, _Person] = {}

    def update(
        self,
        tracks: np.ndarray,
        K: np.ndarray,
        image_size: tuple[int, int],
        pose: np.ndarray,
        now: float,
        scan: tuple[np.ndarray, float, float] | None = None,
    ) -> None:
        """Take one camera frame's tracks (``TRACK_DTYPE``).

        Args:
            tracks: the frame's tracks; only confirmed ones matched in this frame are placed.
            K: ``(3, 3)`` camera intrinsics.
            image_size: ``(height, width)`` of the camera image, pixels.
            pose: robot ``(x, y, yaw)`` in the odometry frame at the frame's time.
            now: the frame's time, seconds.
            scan: the latest scan ``(ranges, angle_min, angle_increment)``, or None.
        """
        seen = tracks[(tracks["state"] == TRACK_CONFIRMED) & (tracks["detection_index"] >= 0)]
        boxes = np.stack([seen[k] for k in ("x_min", "y_min", "x_max", "y_max")], axis=1)
        local = place_boxes(boxes, K, image_size, self.config, scan)
        x, y, yaw = (float(v) for v in pose)
        c, s = math.cos(yaw), math.sin(yaw)
        world = local @ np.array([[c, s], [-s, c]]) + (x, y)
        alpha, beta = self.config.alpha, self.config.beta
        for track_id, xy in zip(seen["track_id"].tolist(), world, strict=True):
            if np.isnan(xy).any():
                continue
            person = self._people.get(track_id)
            if person is None or now - person.seen > self.config.forget_after:
                self._people[track_id] = _Person(xy, np.zeros(2), now)
                continue
            dt = now - person.seen
            if dt <= 0.0:
                continue
            if person.updates == 1:  # the filter starts from the first two positions
                person.velocity = (xy - person.xy) / dt
                person.xy = xy
            else:
                predicted = person.xy + person.velocity * dt
                residual = xy - predicted
                person.xy = predicted + alpha * residual
                person.velocity = person.velocity + (beta / dt) * residual
            person.seen = now
            person.updates += 1
        for track_id in [
            k for k, p in self._people.items() if now - p.seen > self.config.forget_after
        ]:
            del self._people[track_id]

    def people(self, now: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(P,)`` track ids, ``(P, 2)`` positions predicted to ``now`` and ``(P, 2)``
        velocities, odometry frame."""
        if not self._people:
            return np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 2))
        ids = np.fromiter(self._people.keys(), np.int64, len(self._people))
        people = list(self._people.values())
        velocity = np.array([p.velocity for p in people])
        velocity[np.hypot(*velocity.T) < self.config.walking_speed] = 0.0
        xy = np.array([p.xy for p in people]) + velocity * np.array(
            [[max(0.0, now - p.seen)] for p in people]
        )
        return ids, xy, velocity
