"""Marker observation models: what one visual screener sees of one person in one camera frame.

The paper screens people for visual markers of air-borne disease with "an ensemble of
off-the-shelf algorithms" and late fusion (section "Using SeekNet for Environmental Marker
Monitoring", Table II). It does not describe those algorithms, so this module models them: a
screener is a noisy, biased scorer of one marker whose evidence depends on how well it sees the
person. Its view quality is the product of three ramps, each in [0, 1]:

- area: visible pixels of the person inside the screener's region of the figure (the top
  ``region_top`` fraction of the amodal box: the face for a flush or mask screener, the upper
  body for a cough screener), 0 at or below ``min_pixels``, 1 at or above ``full_pixels``;
- resolution: the person's distance from the camera, 1 at or below ``full_distance``, 0 at or
  beyond ``max_distance``;
- bearing: the facing angle between the person's heading and the direction from the person to
  the camera (0 = looking straight into the camera, pi = back turned), 1 at or below
  ``full_facing``, 0 at or beyond ``max_facing``.

With quality ``q > 0`` a screener returns a log-odds score
``s = q * gain * (+1 if the marker is present else -1) + bias + noise_std * N(0, 1)``;
with ``q = 0`` it returns nothing (NaN). So a good view separates positives from negatives by
``2 * gain`` log-odds, a poor view leaves mostly bias and noise, and no view gives no evidence.
The default numbers are design choices for our 320x240 simulated camera, not the paper's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from seeknet_core.config import help_field

MarkerName = Literal["cough", "flush", "mask_worn"]
MARKERS: tuple[MarkerName, ...] = ("cough", "flush", "mask_worn")


@dataclass(frozen=True)
class ScreenerConfig:
    """One screener of the ensemble: which marker, when it can see it, and how noisy it is."""

    name: str = help_field("screener", "a unique name, used in tables and logs")
    marker: MarkerName = help_field("cough", "the marker it scores: cough, flush or mask_worn")
    region_top: float = help_field(
        1.0, "fraction of the amodal box height, from the top, whose visible pixels count (0, 1]"
    )
    min_pixels: float = help_field(50.0, "visible region pixels at or below which it sees nothing")
    full_pixels: float = help_field(500.0, "visible region pixels at which area quality is 1")
    full_distance: float = help_field(2.0, "distance up to which resolution quality is 1, metres")
    max_distance: float = help_field(6.0, "distance at or beyond which it sees nothing, metres")
    full_facing: float = help_field(
        math.radians(30.0), "facing angle up to which bearing quality is 1, radians"
    )
    max_facing: float = help_field(
        math.radians(90.0), "facing angle at or beyond which it sees nothing, radians"
    )
    gain: float = help_field(2.0, "score for a present marker at quality 1, log-odds (> 0)")
    bias: float = help_field(0.0, "constant offset of every score, log-odds (+ = over-reports)")
    noise_std: float = help_field(1.0, "per-frame Gaussian score noise, log-odds (std, >= 0)")

    def __post_init__(self) -> None:
        if self.marker not in MARKERS:
            raise ValueError(f"marker must be one of {list(MARKERS)}, got {self.marker!r}")
        if not 0.0 < self.region_top <= 1.0:
            raise ValueError(f"region_top must be in (0, 1], got {self.region_top}")
        if not 0.0 <= self.min_pixels < self.full_pixels:
            raise ValueError("min_pixels must be >= 0 and below full_pixels")
        if not 0.0 <= self.full_distance < self.max_distance:
            raise ValueError("full_distance must be >= 0 and below max_distance")
        if not 0.0 <= self.full_facing < self.max_facing <= math.pi:
            raise ValueError("need 0 <= full_facing < max_facing <= pi")
        if self.gain <= 0.0:
            raise ValueError(f"gain must be > 0, got {self.gain}")
        if self.noise_std < 0.0:
            raise ValueError(f"noise_std must be >= 0, got {self.noise_std}")


def _rising(value: np.ndarray, zero_at: float, one_at: float) -> np.ndarray:
    return np.clip((value - zero_at) / (one_at - zero_at), 0.0, 1.0)


def _falling(value: np.ndarray, one_at: float, zero_at: float) -> np.ndarray:
    return np.clip((zero_at - value) / (zero_at - one_at), 0.0, 1.0)


def view_quality(
    config: ScreenerConfig,
    region_pixels: np.ndarray,
    distance: np.ndarray,
    facing: np.ndarray,
) -> np.ndarray:
    """How well ``config``'s screener sees each person: area x resolution x bearing ramps.

    Args:
        config: the screener.
        region_pixels: (N,) visible pixels of each person inside the screener's region.
        distance: (N,) metres from the camera.
        facing: (N,) facing angle in radians, 0 = facing the camera; the sign is ignored.

    Returns:
        (N,) float64 quality in [0, 1]; 0 means the screener cannot score that person.
    """
    area = _rising(np.asarray(region_pixels, float), config.min_pixels, config.full_pixels)
    resolution = _falling(np.asarray(distance, float), config.full_distance, config.max_distance)
    bearing = _falling(np.abs(np.asarray(facing, float)), config.full_facing, config.max_facing)
    return area * resolution * bearing


def observe(
    config: ScreenerConfig,
    present: np.ndarray,
    quality: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """One frame of scores from one screener.

    Args:
        config: the screener.
        present: (N,) bool, the hidden ground-truth state of ``config.marker`` per person.
        quality: (N,) view quality from :func:`view_quality`.
        rng: noise source; one normal draw per person, drawn even where quality is 0 so that
            the stream does not depend on who is visible.

    Returns:
        (N,) float64 log-odds scores, NaN where ``quality == 0`` (no observation).
    """
    present = np.asarray(present, bool)
    quality = np.asarray(quality, float)
    if present.shape != quality.shape:
        raise ValueError(f"present {present.shape} and quality {quality.shape} differ in shape")
    noise = rng.standard_normal(present.shape)
    sign = np.where(present, 1.0, -1.0)
    score = quality * config.gain * sign + config.bias + config.noise_std * noise
    return np.where(quality > 0.0, score, np.nan)


def region_pixels(visible_mask: np.ndarray, amodal_box: np.ndarray, region_top: float) -> int:
    """Visible pixels of one person inside the top ``region_top`` of their amodal box.

    Args:
        visible_mask: (H, W) bool visible (modal) mask of the person.
        amodal_box: (4,) x_min, y_min, x_max, y_max in pixels (y down), the full figure.
        region_top: fraction of the box height from its top edge, in (0, 1].

    Returns:
        The number of visible pixels with row index in [y_min, y_min + region_top * height).
    """
    height = visible_mask.shape[0]
    y_min, y_max = float(amodal_box[1]), float(amodal_box[3])
    top = max(0, math.floor(y_min))
    bottom = min(height, math.ceil(y_min + region_top * (y_max - y_min)))
    if bottom <= top:
        return 0
    return int(np.count_nonzero(visible_mask[top:bottom]))


def facing_angle(
    person_xy: np.ndarray, person_heading: np.ndarray, camera_xy: np.ndarray
) -> np.ndarray:
    """Angle between each person's heading and the direction from the person to the camera.

    Args:
        person_xy: (N, 2) positions in the map frame, metres.
        person_heading: (N,) headings, radians counter-clockwise from +x.
        camera_xy: (2,) camera position in the map frame, metres.

    Returns:
        (N,) angles in [0, pi] radians: 0 when the person faces the camera, pi when their back
        is turned to it.
    """
    person_xy = np.asarray(person_xy, float).reshape(-1, 2)
    to_camera = np.asarray(camera_xy, float).reshape(1, 2) - person_xy
    direction = np.arctan2(to_camera[:, 1], to_camera[:, 0])
    difference = np.asarray(person_heading, float) - direction
    return np.abs(np.arctan2(np.sin(difference), np.cos(difference)))
