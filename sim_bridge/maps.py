"""ROS map_server occupancy maps (YAML + PGM) as wall segments.

The YAML keys are those of nav2_map_server: ``image``, ``resolution`` (m/pixel), ``origin``
(x, y, yaw of the lower-left pixel), ``negate``, ``occupied_thresh``, ``free_thresh`` and
``mode`` (``trinary`` default, ``scale``, ``raw``). A pixel is occupied when its occupancy
``p = (255 - value) / 255`` (``value / 255`` when ``negate``) exceeds ``occupied_thresh``; in
``raw`` mode the value is the occupancy percentage itself. Unknown pixels are not walls.

The boundary between occupied and other pixels becomes wall segments: every pixel edge with an
occupied pixel on exactly one side, merged into maximal straight runs along rows and columns,
so a 30 m wall of a 0.03 m map is one segment, not a thousand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from seeknet_core.config import ConfigError, load_yaml
from sim_bridge.entities import Wall


@dataclass(frozen=True)
class OccupancyMap:
    """An occupancy grid: ``occupied[row, col]``, row 0 at the top of the image (max y).

    Attributes:
        occupied: (H, W) bool.
        resolution: metres per pixel.
        origin: (x, y, yaw) of the lower-left corner of the lower-left pixel, metres/radians.
    """

    occupied: np.ndarray
    resolution: float
    origin: tuple[float, float, float]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the map in metres (axis-aligned, ignoring yaw)."""
        height, width = self.occupied.shape
        x, y, _ = self.origin
        return (x, y, x + width * self.resolution, y + height * self.resolution)


def load_map(yaml_path: str | Path) -> OccupancyMap:
    """Read a map_server YAML file and its image.

    Raises:
        ConfigError: naming the file and the field that is missing or wrong.
    """
    yaml_path = Path(yaml_path)
    data = load_yaml(yaml_path)
    for key in ("image", "resolution", "origin"):
        if key not in data:
            raise ConfigError(f"{yaml_path}: {key}: missing (a map_server map needs it)")
    resolution = data["resolution"]
    if isinstance(resolution, bool) or not isinstance(resolution, (int, float)) or resolution <= 0:
        raise ConfigError(
            f"{yaml_path}: resolution: expected a positive number, got {resolution!r}"
        )
    origin = data["origin"]
    if (
        not isinstance(origin, list)
        or len(origin) != 3
        or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in origin)
    ):
        raise ConfigError(f"{yaml_path}: origin: expected [x, y, yaw], got {origin!r}")
    mode = data.get("mode", "trinary")
    if mode not in ("trinary", "scale", "raw"):
        raise ConfigError(f"{yaml_path}: mode: expected trinary, scale or raw, got {mode!r}")
    occupied_thresh = float(data.get("occupied_thresh", 0.65))
    if not 0.0 <= occupied_thresh <= 1.0:
        raise ConfigError(f"{yaml_path}: occupied_thresh: expected 0..1, got {occupied_thresh}")
    image_path = Path(data["image"])
    if not image_path.is_absolute():
        image_path = yaml_path.parent / image_path
    try:
        with Image.open(image_path) as image:
            pixels = np.asarray(image.convert("L"), dtype=np.float64)
    except (FileNotFoundError, UnidentifiedImageError, OSError) as exc:
        raise ConfigError(f"{yaml_path}: image: cannot read {image_path}: {exc}") from exc
    if mode == "raw":
        occupied = pixels > occupied_thresh * 100.0
    else:
        occupancy = pixels / 255.0 if data.get("negate", 0) else (255.0 - pixels) / 255.0
        occupied = occupancy > occupied_thresh
    return OccupancyMap(
        occupied, float(resolution), (float(origin[0]), float(origin[1]), float(origin[2]))
    )


def map_segments(grid: OccupancyMap) -> np.ndarray:
    """Boundary segments of the occupied pixels, merged into straight runs.

    Returns:
        (S, 2, 2) float64 segments (start, end) in map coordinates, metres.
    """
    occ = np.pad(grid.occupied, 1)
    height = grid.occupied.shape[0]
    res = grid.resolution
    # Horizontal edges: between padded rows k and k + 1, i.e. at the top of image row k.
    horizontal = occ[:-1, 1:-1] != occ[1:, 1:-1]  # (H + 1, W)
    rows, first, last = _runs(horizontal)
    y = (height - rows) * res
    h_segments = np.stack(
        [np.stack([first * res, y], axis=1), np.stack([(last + 1) * res, y], axis=1)], axis=1
    )
    # Vertical edges: between padded columns k and k + 1, i.e. at the left of image column k.
    vertical = occ[1:-1, :-1] != occ[1:-1, 1:]  # (H, W + 1)
    cols, first, last = _runs(vertical.T)
    x = cols * res
    v_segments = np.stack(
        [
            np.stack([x, (height - first) * res], axis=1),
            np.stack([x, (height - last - 1) * res], axis=1),
        ],
        axis=1,
    )
    segments = np.concatenate([h_segments, v_segments]).astype(float)
    x0, y0, yaw = grid.origin
    c, s = math.cos(yaw), math.sin(yaw)
    rotated = segments @ np.array([[c, s], [-s, c]])
    return rotated + np.array([x0, y0])


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Maximal runs of True along each row of ``mask``: (row, first column, last column)."""
    padded = np.pad(mask, ((0, 0), (1, 1))).astype(np.int8)
    change = np.diff(padded, axis=1)
    start_rows, start_cols = np.nonzero(change == 1)
    _, end_cols = np.nonzero(change == -1)  # row-major order pairs each start with its end
    return start_rows, start_cols, end_cols - 1


def map_walls(grid: OccupancyMap, height: float = 2.5) -> list[Wall]:
    """The boundary segments as ``Wall`` records ``height`` metres tall."""
    return [
        Wall((float(a[0]), float(a[1])), (float(b[0]), float(b[1])), height)
        for a, b in map_segments(grid)
    ]
