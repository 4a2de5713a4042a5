"""A forward-looking pinhole RGB camera: a 2.5D extruded-world render with amodal ground truth.

Like Stage's camera, the world is an extrusion of the floor plan: walls are vertical quads,
obstacles are prisms (boxes, cylinders) of their height, other robots short cylinders, people
articulated human figures (head, hair, torso, arms, legs). The renderer works in two passes:

1. Background by per-column ray casting, in one compiled (numba) kernel that loops over the
   columns. Every image column is a vertical plane through the optical centre; its ray is
   intersected with all wall and obstacle faces and all round obstacles and robots, and the
   hits are ordered near to far. On a level camera a prism standing on the floor covers one
   contiguous run of rows, from its top edge down to its foot, and a far prism can only show
   above the tops of the nearer ones (the voxel-terrain "running horizon"), so each column is
   a few disjoint row runs of shaded colour painted over the checker floor.
2. People, far to near. Each figure's 3D key points are projected with the pinhole model and its
   parts are filled with OpenCV into a small buffer the size of the figure's box (the amodal
   figure). A pixel of the figure is visible where no background span nearer than the person
   covers it; nearer people overwrite farther ones (painter's order over people).

A pitched camera is rendered as a level virtual camera that covers the pitched view and then
resampled with one precomputed ``cv2.remap`` (a pure rotation about the optical centre, so the
result is an exact pinhole image up to resampling).

Frames: the camera sits at the robot's (x, y) at ``mount_height``, looks along the robot heading
tilted down by ``pitch``; the image is the REP-103 ``camera_optical`` frame (z forward, x right,
y down). Pixel (u, v) has its centre at image coordinates (u, v); the principal point is the
image centre ((W - 1) / 2, (H - 1) / 2).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import cv2
import numba
import numpy as np
from llvmlite import ir
from numba.extending import intrinsic

from seeknet_core.config import ConfigError
from seeknet_core.errors import UserError
from seeknet_core.records import GT_PERSON_DTYPE
from sim_bridge.config import CameraConfig

# Rendering constants (not physical quantities a user tunes, so not in CameraConfig).
NEAR_CLIP = 0.05  # metres; hits and figure points closer than this to the optical centre are cut
FLOOR_TILE = 0.5  # metres; edge of one floor tile of the checker pattern
FLOOR_TONES = ((176, 168, 150), (132, 126, 114))  # RGB of the two floor tiles
BACKDROP = (64, 66, 72)  # RGB above walls (an unlit ceiling)
BASEBOARD_HEIGHT = 0.1  # metres; dark band at the foot of every wall
BASEBOARD_SHADE = 0.55  # baseboard colour = wall colour * this
WALL_PANEL = 1.2  # metres between the vertical seams of the wall panels
WALL_SEAM = 0.04  # metres; width of a seam
ROBOT_HEIGHT = 0.4  # metres; other robots are drawn as cylinders this tall
ROBOT_TOP = 0.08  # metres; dark sensor band at the top of a robot
ROBOT_TOP_COLOR = (40, 40, 44)
DISTRACTOR_TOP = 0.28  # metres; skin-toned "head" band at the top of a distractor
DISTRACTOR_TOP_COLOR = (214, 168, 136)  # a skin tone, so the top reads like a face
LIGHT_DIRECTION = (0.6, 0.8)  # horizontal direction the key light comes from (unit vector)
FOG = 0.3  # fraction of brightness lost at range_max (depth cue)
MAX_LAYERS = 16  # most background hits peeled per column (8 boxes in a row and a wall)

# Body proportions as fractions of stature, after Drillis & Contini (1966) as tabulated in
# D. A. Winter, "Biomechanics and Motor Control of Human Movement", 4th ed., Fig. 4.1.
SHOULDER_Z = 0.818
CHIN_Z = 0.870
HIP_Z = 0.530
HIP_WIDTH = 0.191
UPPER_ARM = 0.186
FOREARM_HAND = 0.254  # forearm 0.146 + hand 0.108
HEAD_HALF_HEIGHT = 0.065  # chin to crown is 0.130 of stature
# Our approximations (fractions of stature): head breadth and depth about 0.09 and 0.11,
# chest depth 0.13, limb widths, and the gait swing amplitudes (radians).
HEAD_HALF_WIDTH = 0.045
HEAD_HALF_DEPTH = 0.055
CHEST_HALF_DEPTH = 0.065
LEG_THICKNESS = 0.075
ARM_THICKNESS = 0.05
NECK_THICKNESS = 0.06
LEG_SWING = 0.35  # hip swing at the peak of the walking cycle
ARM_SWING = 0.30  # shoulder swing, opposite to the legs

# Figure parts: indices into the colour list of a person (see _person_colors).
PART_TROUSERS, PART_SHIRT, PART_SKIN, PART_HAIR, PART_SHOES = 1, 2, 3, 4, 5
SHOE_COLOR = (30, 28, 28)
_SHIFT = 4  # OpenCV sub-pixel bits for figure drawing
GT_BOX_FIELDS = (  # ground-truth columns filled from the masks, in this order
    "x_min",
    "y_min",
    "x_max",
    "y_max",
    "visible_x_min",
    "visible_y_min",
    "visible_x_max",
    "visible_y_max",
    "visible_fraction",
)
_SCALE = float(1 << _SHIFT)


@dataclass(frozen=True)
class CameraFrame:
    """One rendered camera frame with its ground truth.

    Attributes:
        rgb: (H, W, 3) uint8 image, RGB order.
        instance_labels: (H, W) uint16, ``person_id + 1`` on pixels where that person is
            visible, 0 elsewhere.
        people: (P,) ``GT_PERSON_DTYPE`` rows, one per person in the world in ``world.people``
            order, seen or not. Boxes are pixel edges (x_min, y_min, x_max, y_max), max
            exclusive: a one-pixel mask at column 5 gives x_min = 5, x_max = 6. People with no
            amodal pixel in the image (behind the camera, outside the field of view or beyond
            ``range_max``) have zero boxes and visible fraction 0.
        visible_masks: person id -> (H, W) bool, pixels where the person is visible; equal to
            ``instance_labels == id + 1``.
        amodal_masks: person id -> (H, W) bool, the whole figure as if nothing occluded it,
            clipped to the image. The masks of the people drawn are views into one array; the
            people with no amodal pixel in the image share one read-only all-false mask.
        K: (3, 3) float64 intrinsics of the ``camera_optical`` frame.
        pose: (5,) float64 camera pose in ``map``: x, y, z (metres), yaw (radians, CCW from
            +x), pitch (radians, positive = tilted down).
    """

    rgb: np.ndarray
    instance_labels: np.ndarray
    people: np.ndarray
    visible_masks: dict[int, np.ndarray]
    amodal_masks: dict[int, np.ndarray]
    K: np.ndarray
    pose: np.ndarray


@dataclass(frozen=True)
class _Remap:
    """Resampling of the level render into a pitched camera's image."""

    fixed: tuple[np.ndarray, np.ndarray]  # cv2 fixed-point maps, for the colour image
    map_x: np.ndarray  # (H, W) float32 level column of each output pixel
    map_y: np.ndarray  # (H, W) float32 level row of each output pixel
    level_to_image: np.ndarray  # (3, 3) homography level pixel -> output pixel


@dataclass(frozen=True)
class _Tables:
    """Per-configuration constants: level virtual camera, floor palette, remap tables."""

    focal: float
    K: np.ndarray
    level_width: int
    level_height: int
    level_cx: float
    level_cy: float
    column_x: np.ndarray  # (Wl,) (u - cx) / f of each level column
    tan_half_fov: float  # tangent of the level camera's half horizontal field of view
    floor_first_row: int  # first level row whose centre looks below the horizon
    floor_depth_over_tile: np.ndarray  # (Hl - floor_first_row,) float32 floor depth / tile
    backdrop: np.ndarray  # (floor_first_row,) uint32 packed backdrop colour of each row
    floor_dark: np.ndarray  # (Hl - floor_first_row,) uint32 packed darker floor tone per row
    floor_step: np.ndarray  # (Hl - floor_first_row,) uint32 lighter tone minus darker tone
    remap: _Remap | None  # pitched cameras only
    no_mask: np.ndarray  # (H, W) read-only all-false mask of people not in the image


# Packed colours are uint32 little-endian RGBA. The alpha byte is not shown; it orders layers:
# solid things carry 0xFF and floor/backdrop 0xFE, so a maximum keeps a solid pixel over floor.
ALPHA_SOLID, ALPHA_BACKGROUND = 0xFF, 0xFE
SHADE_LEVELS = 64  # brightness steps of the precomputed shaded colours of walls and obstacles


def _pack(rgb: np.ndarray, alpha: int = ALPHA_SOLID) -> np.ndarray:
    """(..., 3) float RGB in 0-255 -> (...) uint32 packed RGBA."""
    c = np.clip(rgb + 0.5, 0.0, 255.0).astype(np.uint32)
    return c[..., 0] | (c[..., 1] << 8) | (c[..., 2] << 16) | np.uint32(alpha << 24)


@functools.lru_cache(maxsize=8)
def _tables(config: CameraConfig) -> _Tables:
    """Precompute everything that depends only on the (frozen, hashable) configuration."""
    width, height, focal = config.width, config.height, config.focal_px
    cx, cy = 0.5 * (width - 1), 0.5 * (height - 1)
    K = np.array([[focal, 0.0, cx], [0.0, focal, cy], [0.0, 0.0, 1.0]])
    half_vfov = math.atan(0.5 * height / focal)
    if abs(config.pitch) + half_vfov >= math.radians(75.0):
        raise ConfigError(
            f"camera.pitch: |pitch| + half the vertical field of view "
            f"({math.degrees(half_vfov):.1f} deg) must stay below 75 deg, "
            f"got pitch {math.degrees(config.pitch):.1f} deg"
        )
    remap = None
    if config.pitch == 0.0:
        level_w, level_h, level_cx, level_cy = width, height, cx, cy
    else:
        # Rays of the pitched camera in the level camera's optical frame (rotation about x).
        us, vs = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
        x, y = (us - cx) / focal, (vs - cy) / focal
        c, s = math.cos(config.pitch), math.sin(config.pitch)
        y_level, z_level = c * y + s, -s * y + c
        u_level, v_level = x / z_level, y_level / z_level  # normalised level coordinates
        u_min, u_max = focal * u_level.min(), focal * u_level.max()
        v_min, v_max = focal * v_level.min(), focal * v_level.max()
        level_cx, level_cy = math.ceil(-u_min) + 1.0, math.ceil(-v_min) + 1.0
        level_w = math.ceil(level_cx + u_max) + 2
        level_h = math.ceil(level_cy + v_max) + 2
        map_x = (level_cx + focal * u_level).astype(np.float32)
        map_y = (level_cy + focal * v_level).astype(np.float32)
        # Inverse rotation, for the output box of a level region: K R^-1 K_level^-1.
        k_level = np.array([[focal, 0.0, level_cx], [0.0, focal, level_cy], [0.0, 0.0, 1.0]])
        rotation = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
        remap = _Remap(
            fixed=cv2.convertMaps(map_x, map_y, cv2.CV_16SC2),
            map_x=map_x,
            map_y=map_y,
            level_to_image=K @ rotation @ np.linalg.inv(k_level),
        )
    rows = np.arange(level_h, dtype=float)
    column_x = (np.arange(level_w, dtype=float) - level_cx) / focal
    floor_first_row = math.floor(level_cy) + 1
    floor_rows = rows[floor_first_row:]
    floor_depth = config.mount_height * focal / (floor_rows - level_cy)  # level-camera depth
    # Per-row palette: the two floor tones fade to their mean where a tile spans < ~3 pixels
    # (no aliasing shimmer near the horizon) and darken with distance (depth cue).
    tones = np.asarray(FLOOR_TONES, dtype=float)
    tile_px = focal * FLOOR_TILE / floor_depth
    contrast = np.clip((tile_px - 1.5) / 3.0, 0.0, 1.0)[:, None]
    fog = (1.0 - FOG * np.clip(floor_depth / config.range_max, 0.0, 1.0))[:, None]
    mean = tones.mean(axis=0)
    # Rounded per channel first, so light - dark is a per-channel difference >= 0 and
    # dark + parity * step (parity 0 or 1) is exact packed arithmetic.
    light = np.clip(np.rint((mean + contrast * (tones[0] - mean)) * fog * config.lighting), 0, 255)
    dark = np.clip(np.rint((mean + contrast * (tones[1] - mean)) * fog * config.lighting), 0, 255)
    backdrop = np.asarray(BACKDROP, dtype=float) * config.lighting
    backdrop_shade = np.linspace(1.0, 0.85, max(floor_first_row, 1))[:floor_first_row, None]
    tables = _Tables(
        focal=focal,
        K=K,
        level_width=level_w,
        level_height=level_h,
        level_cx=level_cx,
        level_cy=level_cy,
        column_x=column_x,
        tan_half_fov=float(np.abs(column_x).max()) + 1.0 / focal,
        floor_first_row=floor_first_row,
        floor_depth_over_tile=(floor_depth / FLOOR_TILE).astype(np.float32),
        backdrop=_pack(backdrop * backdrop_shade, ALPHA_BACKGROUND),
        floor_dark=_pack(dark, ALPHA_BACKGROUND),
        floor_step=_pack(light, 0) - _pack(dark, 0),
        remap=remap,
        no_mask=np.zeros((height, width), dtype=bool),
    )
    for array in (
        K,
        column_x,
        tables.floor_depth_over_tile,
        tables.backdrop,
        tables.floor_dark,
        tables.floor_step,
        tables.no_mask,
    ):
        array.flags.writeable = False
    return tables


class _Identity:
    """A cache key that is equal for the same objects in the same order (not for equal values).

    Walls and obstacles are static between resets (``World.reset`` builds new records), so the
    renderer flattens them once per set of objects. The key holds the objects, so their ids
    cannot be reused while it is cached.
    """

    __slots__ = ("_hash", "items")

    def __init__(self, items: list[Any]) -> None:
        self.items = tuple(items)
        self._hash = hash(tuple(map(id, self.items)))

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, _Identity)
            and len(other.items) == len(self.items)
            and all(a is b for a, b in zip(self.items, other.items, strict=True))
        )


@dataclass(frozen=True, eq=False)  # hashed by identity: cached per set of records
class _Occluders:
    """Background primitives: segments (walls, box faces) then circles (round obstacles, robots).

    The per-primitive (S + C) rows run over segments first, then circles.
    """

    seg_start: np.ndarray  # (S, 2) metres
    seg_dir: np.ndarray  # (S, 2) end - start, metres
    seg_cross: np.ndarray  # (S,) start x dir (2D cross product), square metres
    face_length: np.ndarray  # (S + C,) length of each segment (0 for circles), metres
    is_wall: np.ndarray  # (S + C,) bool: draw wall panel seams
    circle_center: np.ndarray  # (C, 2) metres
    circle_radius: np.ndarray  # (C,) metres
    radius: np.ndarray  # (S + C,) circle radius, inf for segments (no curvature shading)
    levels: np.ndarray  # (S + C, 3) top, start of the upper colour band, foot (0): metres
    shaded: np.ndarray  # (S + C, SHADE_LEVELS, 3) packed colours: 0, upper band, lower band
    lambert: np.ndarray  # (S + C,) |face normal . light| of flat faces (circles: per hit)
    bound_center: np.ndarray  # (S + C, 2) centre of a circle around each primitive, metres
    bound_radius: np.ndarray  # (S + C,) its radius (inf for robots: never culled), metres

    @property
    def n_segments(self) -> int:
        return len(self.seg_start)


def _light_factor(normal: np.ndarray) -> np.ndarray:
    return np.abs(normal[..., 0] * LIGHT_DIRECTION[0] + normal[..., 1] * LIGHT_DIRECTION[1])


def _shaded(upper: np.ndarray, lower: np.ndarray, lighting: float) -> np.ndarray:
    """(M, SHADE_LEVELS, 3) packed colours at every shade: 0 (the gap above a layer), then
    the (M, 3) RGB upper and lower bands; the layout of one column run (gap, upper, lower)."""
    level = np.linspace(0.0, lighting, SHADE_LEVELS)[None, :, None]
    shaded = np.zeros((len(upper), SHADE_LEVELS, 3), dtype=np.uint32)
    shaded[:, :, 1] = _pack(upper[:, None] * level)
    shaded[:, :, 2] = _pack(lower[:, None] * level)
    return shaded


@functools.lru_cache(maxsize=16)
def _static_occluders(n_walls: int, key: _Identity, lighting: float) -> _Occluders:
    """Flatten walls (one face each) and obstacles (4 faces, or a circle) into arrays."""
    walls, obstacles = key.items[:n_walls], key.items[n_walls:]
    boxes = [o for o in obstacles if o.shape != "round"]
    rounds = [o for o in obstacles if o.shape == "round"]
    starts = [w.start for w in walls]
    ends = [w.end for w in walls]
    for o in boxes:
        corners = o.corners()
        starts.extend(corners)
        ends.extend(np.roll(corners, -1, axis=0))
    seg_start = np.asarray(starts, dtype=float).reshape(-1, 2)
    seg_dir = np.asarray(ends, dtype=float).reshape(-1, 2) - seg_start
    seg_length = np.hypot(seg_dir[:, 0], seg_dir[:, 1])
    keep = seg_length > 0.0
    seg_start, seg_dir, seg_length = seg_start[keep], seg_dir[keep], seg_length[keep]
    seg_is_wall = (np.arange(len(keep)) < len(walls))[keep]
    seg_records = [*walls] + [o for o in boxes for _ in range(4)]
    seg_records = [r for r, k in zip(seg_records, keep, strict=True) if k]
    records = seg_records + rounds
    height = np.array([r.height for r in records], dtype=float)
    color = np.array([r.color for r in records], dtype=float).reshape(-1, 3)
    distractor = np.array([getattr(r, "distractor", False) for r in records], dtype=bool)
    upper, lower, split = color.copy(), color.copy(), np.zeros(len(records))
    # Walls: a dark baseboard below BASEBOARD_HEIGHT.
    wall_rows = np.flatnonzero(seg_is_wall)
    split[wall_rows] = np.minimum(BASEBOARD_HEIGHT, height[wall_rows])
    lower[wall_rows] *= BASEBOARD_SHADE
    # Distractors: body in the obstacle colour under a skin-toned head band.
    split[distractor] = np.maximum(height[distractor] - DISTRACTOR_TOP, 0.0)
    upper[distractor] = DISTRACTOR_TOP_COLOR
    normal = np.stack([-seg_dir[:, 1], seg_dir[:, 0]], axis=1) / seg_length[:, None]
    lambert = np.concatenate([_light_factor(normal), np.zeros(len(rounds))])
    circle_center = np.array([o.center for o in rounds], dtype=float).reshape(-1, 2)
    circle_radius = np.array([o.radius for o in rounds], dtype=float)
    occluders = _Occluders(
        seg_start=seg_start,
        seg_dir=seg_dir,
        seg_cross=seg_start[:, 0] * seg_dir[:, 1] - seg_start[:, 1] * seg_dir[:, 0],
        face_length=np.concatenate([seg_length, np.zeros(len(rounds))]),
        is_wall=np.concatenate([seg_is_wall, np.zeros(len(rounds), dtype=bool)]),
        circle_center=circle_center,
        circle_radius=circle_radius,
        radius=np.concatenate([np.full(len(seg_start), np.inf), circle_radius]),
        levels=np.stack([height, split, np.zeros(len(height))], axis=1),
        shaded=_shaded(upper, lower, lighting),
        lambert=lambert,
        bound_center=np.concatenate([seg_start + 0.5 * seg_dir, circle_center]),
        bound_radius=np.concatenate([0.5 * seg_length, circle_radius]),
    )
    for array in vars(occluders).values():
        array.flags.writeable = False
    return occluders


@functools.lru_cache(maxsize=16)
def _scene_occluders(static: _Occluders, robots: _Identity, lighting: float) -> _Occluders:
    """The static primitives followed by the given robots as cylinders (centres filled later)."""
    n = len(robots.items)
    robot_color = np.array([r.color for r in robots.items], dtype=float).reshape(-1, 3)
    robot_radius = np.array([r.radius for r in robots.items], dtype=float)
    occluders = _Occluders(
        seg_start=static.seg_start,
        seg_dir=static.seg_dir,
        seg_cross=static.seg_cross,
        face_length=np.concatenate([static.face_length, np.zeros(n)]),
        is_wall=np.concatenate([static.is_wall, np.zeros(n, dtype=bool)]),
        circle_center=np.concatenate([static.circle_center, np.zeros((n, 2))]),
        circle_radius=np.concatenate([static.circle_radius, robot_radius]),
        radius=np.concatenate([static.radius, robot_radius]),
        levels=np.concatenate(
            [static.levels, np.tile((ROBOT_HEIGHT, ROBOT_HEIGHT - ROBOT_TOP, 0.0), (n, 1))]
        ),
        shaded=np.concatenate(
            [static.shaded, _shaded(np.tile(ROBOT_TOP_COLOR, (n, 1)), robot_color, lighting)]
        ),
        lambert=np.concatenate([static.lambert, np.zeros(n)]),
        bound_center=np.concatenate([static.bound_center, np.zeros((n, 2))]),
        bound_radius=np.concatenate([static.bound_radius, np.full(n, np.inf)]),
    )
    for array in vars(occluders).values():
        array.flags.writeable = False
    return occluders


def _occluders(
    world: Any, robot_index: int, config: CameraConfig
) -> tuple[_Occluders, np.ndarray]:
    """Walls, obstacles and the other robots (cylinders), and the (C, 2) circle centres with
    the other robots' positions filled in (the kernel culls what is out of view or range)."""
    static = _static_occluders(
        len(world.walls), _Identity([*world.walls, *world.obstacles]), config.lighting
    )
    others = [r for k, r in enumerate(world.robots) if k != robot_index]
    scene = _scene_occluders(static, _Identity(others), config.lighting)
    circle_center = scene.circle_center.copy()
    for k, robot in enumerate(others, start=len(static.circle_radius)):
        circle_center[k] = robot.pose[:2]
    return scene, circle_center


@dataclass(frozen=True)
class _Background:
    """The background of one frame in the level camera."""

    image: np.ndarray  # (Hl, Wl) uint32 packed RGBA
    depth: np.ndarray  # (Wl, MAX_LAYERS) depth of the hits per column, near to far (inf: none)
    top_row: np.ndarray  # (Wl, MAX_LAYERS) int64 first image row each hit covers (its top edge)
    layers: int  # hits 0 .. layers - 1 show in some column; the rest are hidden everywhere


def _render_background(
    tables: _Tables,
    config: CameraConfig,
    occ: _Occluders,
    circle_center: np.ndarray,
    camera_xy: np.ndarray,
    yaw: float,
) -> _Background:
    """Ray-cast every column against the occluders and paint spans, floor and backdrop."""
    image, depth, top_row, layers = _background_kernel(
        tables.column_x,
        tables.floor_depth_over_tile,
        tables.backdrop,
        tables.floor_dark,
        tables.floor_step,
        occ.seg_start,
        occ.seg_dir,
        occ.seg_cross,
        circle_center,
        occ.circle_radius,
        occ.levels,
        occ.shaded,
        occ.lambert,
        occ.radius,
        occ.face_length,
        occ.is_wall,
        occ.bound_center,
        occ.bound_radius,
        tables.tan_half_fov,
        float(camera_xy[0]),
        float(camera_xy[1]),
        math.cos(yaw),
        math.sin(yaw),
        tables.focal,
        tables.level_cy,
        config.mount_height,
        config.range_max,
        tables.level_height,
        tables.floor_first_row,
    )
    return _Background(image=image, depth=depth, top_row=top_row, layers=layers)


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (IEEE fused multiply-add) on float64 in compiled code."""

    def codegen(context, builder, signature, args):
        double = ir.DoubleType()
        fma = builder.module.declare_intrinsic(
            "llvm.fma", [double], ir.FunctionType(double, [double, double, double])
        )
        return builder.call(fma, args)

    return numba.float64(numba.float64, numba.float64, numba.float64), codegen


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _background_kernel(
    column_x,
    floor_depth_over_tile,
    backdrop,
    floor_dark,
    floor_step,
    all_seg_start,
    all_seg_dir,
    all_seg_cross,
    all_circle_center,
    all_circle_radius,
    all_levels,
    all_shaded,
    all_lambert,
    all_radius,
    all_face_length,
    all_is_wall,
    bound_center,
    bound_radius,
    tan_half_fov,
    camera_x,
    camera_y,
    fx,
    fy,
    focal,
    cy,
    cam_h,
    range_max,
    height,
    floor_first_row,
):
    """Ray-cast the columns of the level camera and paint the background, one column at a time.

    Column rays r(u) = forward + x(u) * right, forward (fx, fy), right (fy, -fx): the ray
    parameter of a hit is its camera depth. A ray meets segment start + t * dir at depth
    (rel x dir) / (r x dir) and t = (rel x r) / (r x dir) (2D cross products, rel = start -
    camera), a circle at both roots of |camera + s * r - centre|^2 = radius^2: the far (inner
    back) wall fills the top of a cylinder lower than the camera, as the back face does for a
    box, so solids do not look hollow from above. Hits in (NEAR_CLIP, range_max) (segments:
    t in [0, 1]) are ordered near to far by their bits: a positive double orders like its bit
    pattern, so the primitive index goes into the lowest mantissa bits (a relative depth change
    below 1e-12) and one integer comparison orders depth, then index. A prism standing on the
    floor covers the rows from its top edge down to its foot, and a farther one shows only
    above the lowest top edge of the nearer ones (the running horizon).

    Returns the (H, W) uint32 packed image, the (W, MAX_LAYERS) depth (inf: no hit) and top
    row of the hits near to far, and the number of layers L that show in some column (the
    caller keeps the first L).
    """
    # Cull primitives whose bounding circle lies entirely beyond range or outside the view
    # wedge: more than its radius outside an edge line of the wedge, or behind the camera.
    # Robots have an infinite radius: never culled here. The kept ones, segments then circles,
    # in their order, are the primitives below.
    n_all_seg = all_seg_start.shape[0]
    keep = np.empty(bound_radius.shape[0], dtype=np.int64)
    n_seg = n_keep = 0
    edge_scale = math.sqrt(1.0 + tan_half_fov * tan_half_fov)
    for p in range(bound_radius.shape[0]):
        gap_x, gap_y = bound_center[p, 0] - camera_x, bound_center[p, 1] - camera_y
        ahead = gap_x * fx + gap_y * fy
        lateral = abs(gap_x * fy - gap_y * fx)
        edge_distance = (lateral - ahead * tan_half_fov) / edge_scale
        bound = bound_radius[p]
        if math.hypot(gap_x, gap_y) - bound < range_max and edge_distance < bound:
            if ahead > -bound:
                keep[n_keep] = p
                n_keep += 1
                n_seg += p < n_all_seg
    keep = keep[:n_keep]
    seg_start, seg_dir, seg_cross = (
        all_seg_start[keep[:n_seg]],
        all_seg_dir[keep[:n_seg]],
        all_seg_cross[keep[:n_seg]],
    )
    circles = keep[n_seg:] - n_all_seg
    circle_center, circle_radius = all_circle_center[circles], all_circle_radius[circles]
    levels, shaded, lambert = all_levels[keep], all_shaded[keep], all_lambert[keep]
    radius, face_length, is_wall = all_radius[keep], all_face_length[keep], all_is_wall[keep]

    width = column_x.shape[0]
    n_circ = circle_radius.shape[0]
    n_hits = n_seg + 2 * n_circ
    bits = 1
    while (1 << bits) < n_hits:
        bits += 1
    low = np.uint64((1 << bits) - 1)
    half_range = 0.5 * (range_max - NEAR_CLIP)
    mid_range = NEAR_CLIP + half_range
    lx, ly = LIGHT_DIRECTION
    light_x = lx * fy - ly * fx  # light . right
    light_forward = lx * fx + ly * fy  # light . forward
    light_camera = lx * camera_x + ly * camera_y
    fog = FOG / range_max
    # Per-primitive terms of the column rays: r x dir = a + x * b (and the same for rel x r),
    # r . (camera - centre) = a + x * b (each a fused multiply-add per column), rel x dir.
    seg_a = np.empty(n_seg)
    seg_b = np.empty(n_seg)
    t_a = np.empty(n_seg)
    t_b = np.empty(n_seg)
    s_num = np.empty(n_seg)
    for j in range(n_seg):
        dx, dy = seg_dir[j, 0], seg_dir[j, 1]
        seg_a[j] = dx * -fy + dy * fx
        seg_b[j] = dx * fx + dy * fy
        rx, ry = seg_start[j, 0] - camera_x, seg_start[j, 1] - camera_y
        t_a[j] = rx * fy + ry * -fx
        t_b[j] = rx * -fx + ry * -fy
        s_num[j] = seg_cross[j] - (dx * -camera_y + dy * camera_x)
    circ_a = np.empty(n_circ)
    circ_b = np.empty(n_circ)
    circ_c = np.empty(n_circ)
    circ_light = np.empty(n_circ)
    for k in range(n_circ):
        ox, oy = camera_x - circle_center[k, 0], camera_y - circle_center[k, 1]
        circ_a[k] = ox * fx + oy * fy
        circ_b[k] = ox * fy + oy * -fx
        circ_c[k] = (ox * ox + oy * oy) - circle_radius[k] ** 2
        circ_light[k] = (circle_center[k, 0] * -lx + circle_center[k, 1] * -ly) + light_camera

    keys = np.empty(n_hits, dtype=np.uint64)
    key_depth = np.empty(1)
    key_bits = key_depth.view(np.uint64)
    along_hit = np.empty(n_hits)
    depth = np.full((width, MAX_LAYERS), np.inf)
    index = np.zeros((width, MAX_LAYERS), dtype=np.int64)
    along = np.zeros((width, MAX_LAYERS))
    rows = np.empty((width, MAX_LAYERS, 3), dtype=np.int64)
    shown = np.zeros((width, MAX_LAYERS), dtype=np.bool_)
    counts = np.zeros(width, dtype=np.int64)
    missing_row = min(max(math.ceil(cy), 0), height)  # the rows of a layer with no hit
    for u in range(width):
        x = column_x[u]
        n = 0
        for j in range(n_seg):
            inv = 1.0 / _fma(x, seg_b[j], seg_a[j])
            s = s_num[j] * inv
            t = _fma(x, t_b[j], t_a[j]) * inv
            if abs(s - mid_range) < half_range and abs(t - 0.5) <= 0.5:
                key_depth[0] = s
                keys[n] = (key_bits[0] & ~low) | np.uint64(j)
                along_hit[j] = t
                n += 1
        if n_circ:
            inv_a = 1.0 / (1.0 + x * x)
            for k in range(n_circ):
                b = _fma(x, circ_b[k], circ_a[k]) * inv_a
                root = math.sqrt(b * b - circ_c[k] * inv_a)
                for s in (-b - root, root - b):
                    if abs(s - mid_range) < half_range:
                        key_depth[0] = s
                        keys[n] = (key_bits[0] & ~low) | np.uint64(n_seg + k)
                        n += 1
        # Insertion sort of the few hits of this column.
        for a in range(1, n):
            key = keys[a]
            b = a - 1
            while b >= 0 and keys[b] > key:
                keys[b + 1] = keys[b]
                b -= 1
            keys[b + 1] = key
        n = min(n, MAX_LAYERS)
        counts[u] = n
        for layer in range(n):
            key_bits[0] = keys[layer] & ~low
            primitive = np.int64(keys[layer] & low)
            depth[u, layer] = key_depth[0]
            index[u, layer] = primitive
            if primitive < n_seg:
                along[u, layer] = along_hit[primitive]
            inv_depth = focal / key_depth[0]
            for level in range(3):
                row = math.ceil((levels[primitive, level] - cam_h) * -inv_depth + cy)
                rows[u, layer, level] = min(max(row, 0), height)
        for layer in range(n, MAX_LAYERS):
            rows[u, layer, 0] = missing_row
            rows[u, layer, 1] = missing_row
            rows[u, layer, 2] = missing_row
    # Layers down to the deepest hit of any column (at most MAX_LAYERS): the running horizon,
    # and the layers that show.
    n_layers = 0
    for u in range(width):
        n_layers = max(n_layers, counts[u])
    layers = 0
    for u in range(width):
        horizon = height
        for layer in range(n_layers):
            if layer:
                rows[u, layer, 2] = min(rows[u, layer, 2], horizon)
            horizon = min(horizon, rows[u, layer, 0])
            if rows[u, layer, 2] > rows[u, layer, 0]:
                shown[u, layer] = True
                layers = max(layers, layer + 1)

    # Floor and backdrop: rows above the foot of the farthest wall-like layer (taller than the
    # camera) in every column show no floor.
    start = floor_first_row
    if layers:
        block = 0.0
        for u in range(width):
            nearest_tall = np.inf
            for layer in range(layers):
                if levels[index[u, layer], 0] > cam_h:
                    nearest_tall = min(nearest_tall, depth[u, layer])
            block = max(block, nearest_tall)
        if block < np.inf:
            start = min(max(floor_first_row, math.floor(cy + focal * cam_h / block)), height)
    image = np.empty((height, width), dtype=np.uint32)
    for v in range(floor_first_row):
        image[v, :] = backdrop[v]
    for v in range(floor_first_row, start):
        image[v, :] = 0
    # Checker tiles in map coordinates, in float32: ray (x, y) * floor depth / tile + camera /
    # tile, with an offset that keeps them positive so that truncation is floor (within 4 km).
    offset = 8192.0
    ray_x = np.empty(width, dtype=np.float32)
    ray_y = np.empty(width, dtype=np.float32)
    for u in range(width):
        ray_x[u] = fx + column_x[u] * fy
        ray_y[u] = fy + column_x[u] * -fx
    tile_x0 = np.float32(camera_x / FLOOR_TILE + offset)
    tile_y0 = np.float32(camera_y / FLOOR_TILE + offset)
    for v in range(start, height):
        row = v - floor_first_row
        scale = floor_depth_over_tile[row]
        dark, step = floor_dark[row], floor_step[row]
        for u in range(width):
            tile_x = np.uint32(np.float32(ray_x[u] * scale) + tile_x0)
            tile_y = np.uint32(np.float32(ray_y[u] * scale) + tile_y0)
            image[v, u] = dark + ((tile_x ^ tile_y) & np.uint32(1)) * step

    # Shading of each shown layer (key light: flat faces per face, cylinders per hit; wall
    # panel seams and slightly different panels; distance fog; quantised to SHADE_LEVELS), then
    # its two colour bands: the upper band from its top edge, the lower band from the split
    # row, down to its foot (clipped to the running horizon).
    for u in range(width):
        x = column_x[u]
        for layer in range(layers):
            if not shown[u, layer]:
                continue
            primitive = index[u, layer]
            hit_depth = min(depth[u, layer], range_max)
            shade = hit_depth * (x * light_x + light_forward)
            if primitive >= n_seg:
                shade += circ_light[primitive - n_seg]
            shade = abs(shade)
            shade /= radius[primitive]
            shade += lambert[primitive]
            shade *= 0.45 * (SHADE_LEVELS - 1)
            shade += 0.55 * (SHADE_LEVELS - 1)
            if is_wall[primitive]:
                panel = along[u, layer] * face_length[primitive]
                panel *= 1.0 / WALL_PANEL
                panel_index = math.floor(panel)
                if panel - panel_index < WALL_SEAM / WALL_PANEL:
                    shade *= 0.8
                else:
                    shade *= 1.0 - 0.03 * (panel_index % 3)
            shade *= 1.0 - fog * hit_depth
            shade += 0.5  # nearest level on truncation
            cell = min(max(int(shade), 0), SHADE_LEVELS - 1)
            top, stop = rows[u, layer, 0], rows[u, layer, 2]
            split = min(max(rows[u, layer, 1], top), stop)
            upper, lower = shaded[primitive, cell, 1], shaded[primitive, cell, 2]
            for v in range(top, split):
                image[v, u] = upper
            for v in range(split, stop):
                image[v, u] = lower
    top_row = np.empty((width, MAX_LAYERS), dtype=np.int64)
    for u in range(width):
        for layer in range(MAX_LAYERS):
            top_row[u, layer] = rows[u, layer, 0]
    return image, depth, top_row, layers


# Key points of a figure, in the order _figure_points returns them.
(
    _SHIRT_TL,
    _SHIRT_TR,
    _WAIST_R,
    _WAIST_L,
    _CROTCH_R,
    _CROTCH_L,
    _NECK_LOW,
    _NECK_HIGH,
    _HEAD,
    _HIP_L,
    _HIP_R,
    _FOOT_L,
    _FOOT_R,
    _SHOULDER_L,
    _SHOULDER_R,
    _ELBOW_L,
    _ELBOW_R,
    _HAND_L,
    _HAND_R,
    _TOE_L,
    _TOE_R,
) = range(21)
WAIST_Z = 0.56  # fraction of stature where the shirt ends and the trousers begin
CROTCH_Z = 0.47
FOOT_Z = 0.035  # ankle height, fraction of stature
TOE_LENGTH = 0.07  # ankle to toe, fraction of stature


def _templates() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Key-point offsets as (template, basis) rows: offset = sum_k scalar_k * row_k * basis_k.

    Horizontal rows (``basis``: 0 = the way the person faces, 1 = their left, 2 = across the
    line of sight) and vertical rows, each (21,) per key point; the scalars come from
    ``_figure_points``.
    """
    horizontal = np.zeros((9, 21))
    h = horizontal
    h[0, [_SHIRT_TL, _SHIRT_TR]] = (1.0, -1.0)  # x chest half-width, across
    h[1, [_WAIST_L, _CROTCH_L, _WAIST_R, _CROTCH_R]] = (1.0, 1.0, -1.0, -1.0)  # x hips, across
    h[2, [_HIP_L, _FOOT_L, _TOE_L, _HIP_R, _FOOT_R, _TOE_R]] = (
        1,
        1,
        1,
        -1,
        -1,
        -1,
    )  # x hip offset
    h[3, [_SHOULDER_L, _ELBOW_L, _HAND_L, _SHOULDER_R, _ELBOW_R, _HAND_R]] = (1, 1, 1, -1, -1, -1)
    reach = UPPER_ARM + FOREARM_HAND
    h[4, [_ELBOW_L, _HAND_L, _ELBOW_R, _HAND_R]] = (UPPER_ARM, reach, -UPPER_ARM, -reach)  # lift
    h[5, [_FOOT_L, _TOE_L, _FOOT_R, _TOE_R]] = (1.0, 1.0, -1.0, -1.0)  # x leg swing, forward
    h[6, [_TOE_L, _TOE_R]] = TOE_LENGTH  # x stature, forward
    h[7, [_ELBOW_L, _HAND_L, _ELBOW_R, _HAND_R]] = (-UPPER_ARM, -reach, UPPER_ARM, reach)  # swing
    basis = np.array([2, 2, 1, 1, 1, 0, 0, 0, 0])  # row 8 unused (zero): keeps shapes fixed
    vertical = np.zeros((3, 21))
    v = vertical
    v[0, [_SHIRT_TL, _SHIRT_TR]] = SHOULDER_Z  # x stature
    v[0, [_WAIST_L, _WAIST_R]] = WAIST_Z
    v[0, [_CROTCH_L, _CROTCH_R]] = CROTCH_Z
    v[0, _NECK_LOW], v[0, _NECK_HIGH] = SHOULDER_Z - 0.02, CHIN_Z + 0.02
    v[0, _HEAD] = CHIN_Z + HEAD_HALF_HEIGHT
    v[0, [_HIP_L, _HIP_R, _FOOT_L, _FOOT_R, _TOE_L, _TOE_R]] = HIP_Z
    v[0, [_SHOULDER_L, _SHOULDER_R, _ELBOW_L, _ELBOW_R, _HAND_L, _HAND_R]] = SHOULDER_Z - 0.025
    v[1, [_FOOT_L, _FOOT_R, _TOE_L, _TOE_R]] = -1.0  # x leg length * cos(swing)
    v[2, [_ELBOW_L, _ELBOW_R]] = -UPPER_ARM  # x stature * cos(lift) * cos(swing)
    v[2, [_HAND_L, _HAND_R]] = -reach
    for array in (horizontal, basis, vertical):
        array.flags.writeable = False
    return horizontal, basis, vertical


_HORIZONTAL_TEMPLATE, _TEMPLATE_BASIS, _VERTICAL_TEMPLATE = _templates()


def _figure_points(
    people: list[Any], camera_xy: np.ndarray, fx: float, fy: float
) -> dict[str, np.ndarray]:
    """Key points of all figures in the level camera, vectorised over people.

    Returns ``depth`` and ``lateral`` (N, 21) metres along the optical axis and to the right,
    ``height`` (N, 21) metres above the floor, and per person the centre's ``centre_depth``,
    ``centre_lateral``, ``distance``, ``stature``, ``head_half_width`` (metres), ``facing``
    (1 = faces the camera, -1 = back to it), ``map_xy`` (N, 2) and ``colors`` (N, 5, 3) RGB of
    trousers, shirt, skin, hair and shoes (part ids 1-5). (fx, fy) is the camera heading.
    """
    n = len(people)
    state = np.array(
        [
            (
                p.position[0],
                p.position[1],
                p.heading,
                p.walk_phase,
                look.height,
                look.shoulder_width,
                look.arm_pose,
                *look.trousers,
                *look.shirt,
                *look.skin,
                *look.hair,
                *SHOE_COLOR,
            )
            for p in people
            for look in (p.appearance,)
        ],
        dtype=float,
    ).reshape(n, 22)
    stature, shoulder = state[:, 4], state[:, 5]
    rel = state[:, :2] - camera_xy
    rel_x, rel_y = rel[:, 0], rel[:, 1]
    distance = np.hypot(rel_x, rel_y)
    # Angles: heading, arm lift, leg swing, arm swing (legs and arms in opposition).
    angles = np.empty((4, n))
    angles[0], angles[1] = state[:, 2], state[:, 6]
    np.multiply.outer((LEG_SWING, ARM_SWING), np.sin(state[:, 3]), out=angles[2:])
    cos, sin = np.cos(angles), np.sin(angles)
    # The three horizontal directions in map: facing, left, across the line of sight; their
    # camera depth (. forward) and lateral (. right) components; camera right is (fy, -fx).
    inv_distance = 1.0 / np.maximum(distance, 1e-9)
    directions = np.empty((n, 3, 2))
    directions[:, 0, 0], directions[:, 0, 1] = cos[0], sin[0]
    directions[:, 1, 0], directions[:, 1, 1] = -sin[0], cos[0]
    directions[:, 2, 0], directions[:, 2, 1] = rel_y * inv_distance, -rel_x * inv_distance
    to_camera = np.array([[fx, fy], [fy, -fx]])  # map direction -> [depth, lateral]
    camera_axes = directions @ to_camera  # (N, 3, [depth, lateral])
    # Silhouette half-widths of elliptic cross-sections (chest, hips, head) seen along the
    # line of sight: |across . left| of the width, |across . facing| of the depth.
    across = np.abs(directions[:, :2] @ directions[:, 2, :, None])[:, :, 0]  # (N, [facing, left])
    half_width = np.multiply.outer(stature, (0.0, 0.5 * HIP_WIDTH, HEAD_HALF_WIDTH))
    half_width[:, 0] = 0.5 * shoulder
    half_depth = np.multiply.outer(
        stature, (CHEST_HALF_DEPTH, 0.8 * CHEST_HALF_DEPTH, HEAD_HALF_DEPTH)
    )
    silhouette = np.hypot(half_width * across[:, 1:], half_depth * across[:, :1])  # (N, 3)
    leg = (HIP_Z - FOOT_Z) * stature
    scalars = np.empty((n, 9))
    scalars[:, :2] = silhouette[:, :2]
    scalars[:, 2] = (0.25 * HIP_WIDTH) * stature
    scalars[:, 3] = 0.5 * shoulder - (0.5 * ARM_THICKNESS) * stature
    scalars[:, 4] = stature * sin[1]
    scalars[:, 5] = leg * sin[2]
    scalars[:, 6] = stature
    scalars[:, 7] = stature * cos[1] * sin[3]
    scalars[:, 8] = 0.0
    centre = rel @ to_camera  # (N, [depth, lateral]) of the person's centre
    offsets = (scalars[:, None, :] * camera_axes[:, _TEMPLATE_BASIS, :].transpose(0, 2, 1)) @ (
        _HORIZONTAL_TEMPLATE
    )  # (N, [depth, lateral], 21)
    offsets += centre[:, :, None]
    vertical = np.empty((n, 3))
    vertical[:, 0] = stature
    vertical[:, 1] = leg * cos[2]
    vertical[:, 2] = stature * cos[1] * cos[3]
    return {
        "depth": offsets[:, 0],
        "lateral": offsets[:, 1],
        "height": vertical @ _VERTICAL_TEMPLATE,
        "centre_depth": centre[:, 0],
        "centre_lateral": centre[:, 1],
        "distance": distance,
        "stature": stature,
        "head_half_width": silhouette[:, 2],
        "facing": -(cos[0] * rel_x + sin[0] * rel_y) * inv_distance,
        "map_xy": state[:, :2],
        "colors": state[:, 7:].reshape(n, 5, 3),
    }


# Parts of a figure drawn as thick lines, by first joint: (second joint, end, is a leg).
_LIMB_JOINTS = (_SHOULDER_R, _SHOULDER_L, _HIP_R, _HIP_L)  # descending joint index
_LIMBS = {
    _HIP_L: (_FOOT_L, _TOE_L, True),
    _HIP_R: (_FOOT_R, _TOE_R, True),
    _SHOULDER_L: (_ELBOW_L, _HAND_L, False),
    _SHOULDER_R: (_ELBOW_R, _HAND_R, False),
}
_PELVIS = [_WAIST_L, _WAIST_R, _CROTCH_R, _CROTCH_L]
_CHEST = [_SHIRT_TL, _SHIRT_TR, _WAIST_R, _WAIST_L]


def _draw_figure(
    buffer: np.ndarray,
    points: list[list[int]],
    pelvis: np.ndarray,
    chest: np.ndarray,
    limbs: list[int],
    behind: list[bool],
    widths: list[int],
    facing_camera: bool,
) -> None:
    """Paint one figure's part ids (``PART_*``, 0 = not figure) into a zeroed uint8 buffer.

    ``points``: the 21 key points in buffer pixels with ``_SHIFT`` fraction bits; ``pelvis``,
    ``chest``: (4, 2) int32 of their quads; ``limbs``: the first joints of the four limbs far
    to near, ``behind``: whether each is farther than the torso (drawn before it); ``widths``:
    leg, shoe, arm, forearm and neck thickness and the head's two half-axes (pixels, the axes
    with ``_SHIFT`` fraction bits).
    """
    line, shift = cv2.LINE_8, _SHIFT
    leg_w, shoe_w, arm_w, forearm_w, neck_w = widths[:5]

    def draw_limb(a: int) -> None:
        b, c, is_leg = _LIMBS[a]
        if is_leg:
            cv2.line(buffer, points[a], points[b], PART_TROUSERS, leg_w, line, shift)
            cv2.line(buffer, points[b], points[c], PART_SHOES, shoe_w, line, shift)
        else:
            cv2.line(buffer, points[a], points[b], PART_SHIRT, arm_w, line, shift)
            cv2.line(buffer, points[b], points[c], PART_SKIN, forearm_w, line, shift)

    for a, far in zip(limbs, behind, strict=True):
        if far:
            draw_limb(a)
    cv2.fillConvexPoly(buffer, pelvis, PART_TROUSERS, line, shift)
    cv2.fillConvexPoly(buffer, chest, PART_SHIRT, line, shift)
    for a, far in zip(limbs, behind, strict=True):
        if not far:
            draw_limb(a)
    cv2.line(buffer, points[_NECK_LOW], points[_NECK_HIGH], PART_SKIN, neck_w, line, shift)
    head, axes = points[_HEAD], (widths[5], widths[6])
    if facing_camera:
        # Face towards the camera (or in profile): skin, with hair on the upper half.
        cv2.ellipse(buffer, head, axes, 0.0, 0.0, 360.0, PART_SKIN, -1, line, shift)
        cv2.ellipse(buffer, head, axes, 0.0, 180.0, 360.0, PART_HAIR, -1, line, shift)
    else:
        cv2.ellipse(buffer, head, axes, 0.0, 0.0, 360.0, PART_HAIR, -1, line, shift)


def render(
    world: Any,
    robot_index: int,
    config: CameraConfig,
    rng: np.random.Generator | None = None,
) -> CameraFrame:
    """Render the camera of robot ``robot_index`` and its per-person ground truth.

    Args:
        world: any object with ``walls``, ``obstacles``, ``people`` and ``robots`` lists of
            ``sim_bridge.entities`` records (a ``World`` or a hand-built scene).
        robot_index: index into ``world.robots`` of the robot carrying the camera; its own body
            is not drawn.
        config: resolution, field of view, mounting height and pitch, range, noise, lighting.
        rng: source of the Gaussian pixel noise; required when ``config.noise_std > 0``.

    Returns:
        The frame: image, instance labels, ground-truth table, visible and amodal masks,
        intrinsics and camera pose (see ``CameraFrame``).

    Raises:
        UserError: ``robot_index`` is out of range, noise is asked for without an ``rng``, or
            person ids are repeated or outside [0, 65534].
        ConfigError: the pitch leaves the supported range.
    """
    robots = world.robots
    if not 0 <= robot_index < len(robots):
        raise UserError(
            f"robot_index {robot_index} is out of range: the world has {len(robots)} robots"
        )
    if config.noise_std > 0.0 and rng is None:
        raise UserError("camera.noise_std > 0 needs a numpy Generator: pass rng to render()")
    ids = [person.id for person in world.people]
    if len(set(ids)) != len(ids):
        raise UserError(f"person ids must be unique (they key the masks), got {ids}")
    if ids and not 0 <= min(ids) <= max(ids) < 65535:
        raise UserError(f"person ids must be in [0, 65534] (labels are uint16 id + 1), got {ids}")
    tables = _tables(config)
    pose = np.asarray(robots[robot_index].pose, dtype=float)
    camera_xy = pose[:2].copy()
    yaw = float(pose[2])
    level_w, level_h = tables.level_width, tables.level_height
    occ, circle_center = _occluders(world, robot_index, config)
    background = _render_background(tables, config, occ, circle_center, camera_xy, yaw)
    image = background.image
    labels = np.zeros((level_h, level_w), dtype=np.uint16)

    people = list(world.people)
    table = np.zeros(len(people), dtype=GT_PERSON_DTYPE)
    figures: list[tuple[int, tuple[int, int], np.ndarray]] = []  # (row, origin, part ids)
    if people:
        figures = _draw_people(people, tables, config, camera_xy, yaw, background, labels, table)

    rgb = cv2.cvtColor(image.view(np.uint8).reshape(level_h, level_w, 4), cv2.COLOR_RGBA2RGB)
    height, width = config.height, config.width
    remap = tables.remap
    if remap is not None:
        rgb = cv2.remap(rgb, *remap.fixed, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        # Labels and amodal masks through the same float maps: the same nearest pixels.
        labels = cv2.remap(labels, remap.map_x, remap.map_y, cv2.INTER_NEAREST)
    # One zeroed block for the masks of the figures drawn; everybody else (no amodal pixel in
    # the image) shares one read-only all-false mask.
    masks = np.zeros((2, len(figures), height, width), dtype=bool)
    boxes = np.zeros((len(people), 9), dtype=np.float32)  # amodal, visible box; fraction
    visible_masks = dict.fromkeys(ids, tables.no_mask)
    amodal_masks = dict.fromkeys(ids, tables.no_mask)
    for slot, (row, (u0, v0), figure) in enumerate(figures):
        source, x0, y0 = figure, u0, v0
        if remap is not None:
            # Resample only the output box that sees the figure's level box.
            h, w = figure.shape
            x0, y0, x1, y1 = _image_box(
                remap.level_to_image, u0, v0, u0 + w, v0 + h, width, height
            )
            if x1 <= x0 or y1 <= y0:
                continue
            source = cv2.remap(
                figure,
                remap.map_x[y0:y1, x0:x1] - np.float32(u0),
                remap.map_y[y0:y1, x0:x1] - np.float32(v0),
                cv2.INTER_NEAREST,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=0,
            )
        n_amodal, n_visible, *edges = _mask_kernel(
            source, labels, ids[row] + 1, x0, y0, masks[1, slot], masks[0, slot]
        )
        if not n_amodal:
            continue
        visible_masks[ids[row]], amodal_masks[ids[row]] = masks[0, slot], masks[1, slot]
        box = boxes[row]
        box[:8] = edges
        box[8] = n_visible / n_amodal
    for column, name in enumerate(GT_BOX_FIELDS):
        table[name] = boxes[:, column]

    if config.noise_std > 0.0:
        noise = rng.standard_normal(rgb.shape, dtype=np.float32)
        noise *= np.float32(config.noise_std)
        noise += rgb
        noise += np.float32(0.5)  # round to nearest on the cast below
        rgb = np.clip(noise, 0.0, 255.0, out=noise).astype(np.uint8)
    camera_pose = np.array([camera_xy[0], camera_xy[1], config.mount_height, yaw, config.pitch])
    return CameraFrame(
        rgb=rgb,
        instance_labels=labels,
        people=table,
        visible_masks=visible_masks,
        amodal_masks=amodal_masks,
        K=tables.K.copy(),
        pose=camera_pose,
    )


def _draw_people(
    people: list[Any],
    tables: _Tables,
    config: CameraConfig,
    camera_xy: np.ndarray,
    yaw: float,
    background: _Background,
    labels: np.ndarray,
    table: np.ndarray,
) -> list[tuple[int, tuple[int, int], np.ndarray]]:
    """Draw the figures far to near into ``background.image`` and ``labels`` (level camera).

    Fills the position columns of ``table`` and returns, for each figure with pixels in the
    image, its row in ``people``, the top-left pixel of its box and its part-id buffer there
    (uint8, 0 outside the figure: the amodal mask).
    """
    focal, level_w, level_h = tables.focal, tables.level_width, tables.level_height
    fx, fy = math.cos(yaw), math.sin(yaw)
    figure = _figure_points(people, camera_xy, fx, fy)
    depth = figure["depth"]  # (N, 21) camera depth of every key point
    centre_depth, centre_lateral = figure["centre_depth"], figure["centre_lateral"]
    table["person_id"] = [p.id for p in people]
    table["distance"] = figure["distance"]
    table["bearing"] = np.arctan2(-centre_lateral, centre_depth)
    table["map_x"], table["map_y"] = figure["map_xy"].T
    n = len(people)
    box = np.empty((4, n), dtype=np.int64)  # u0, v0, u1, v1
    drawn = np.empty(n, dtype=np.bool_)
    fixed = np.empty((n, depth.shape[1], 2), dtype=np.int32)
    widths = np.empty((n, 7), dtype=np.int64)
    inputs = ("depth", "lateral", "height", "centre_depth", "stature", "head_half_width")
    _layout_kernel(
        *(np.ascontiguousarray(figure[name]) for name in inputs),  # one compiled layout
        focal,
        tables.level_cx,
        tables.level_cy,
        config.mount_height,
        config.range_max,
        float(level_w),
        float(level_h),
        box,
        drawn,
        fixed,
        widths,
    )
    if not drawn.any():
        return []
    # Everything the drawing loop needs, per person, as Python lists (one conversion each).
    points = fixed.tolist()
    pelvis, chest = fixed[:, _PELVIS].copy(), fixed[:, _CHEST].copy()  # C order for OpenCV
    # Limbs far to near; _LIMB_JOINTS is in descending joint order, so a stable sort breaks
    # depth ties by descending joint, like sorting (depth, joint) tuples in reverse.
    negated_depth = -depth[:, _LIMB_JOINTS]
    limbs = np.take(_LIMB_JOINTS, np.argsort(negated_depth, axis=1, kind="stable"))
    # Each limb, far to near, farther than the neck (the sorted values need no index).
    behind = np.sort(negated_depth, axis=1) < -depth[:, _NECK_LOW, None]
    palette = _person_palette(figure["colors"], centre_depth, config)
    facing_camera = (figure["facing"] > -0.3).tolist()
    widths_list = widths.tolist()
    limbs_list, behind_list = limbs.tolist(), behind.tolist()
    ids = (table["person_id"].astype(np.int64) + 1).tolist()
    figures = []
    order = np.argsort(-centre_depth, kind="stable")
    for row in order[drawn[order]].tolist():
        x0, y0, x1, y1 = box[:, row].tolist()
        buffer = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
        _draw_figure(
            buffer,
            points[row],
            pelvis[row],
            chest[row],
            limbs_list[row],
            behind_list[row],
            widths_list[row],
            facing_camera[row],
        )
        _composite_kernel(
            buffer,
            palette[row],
            float(centre_depth[row]),
            ids[row],
            x0,
            y0,
            background.depth,
            background.top_row,
            background.layers,
            background.image,
            labels,
        )
        figures.append((row, (x0, y0), buffer))
    return figures


@numba.njit(cache=True, nogil=True)
def _layout_kernel(
    depth,
    lateral,
    height,
    centre_depth,
    stature,
    head_half_width,
    focal,
    cx,
    cy,
    mount_height,
    range_max,
    level_w,
    level_h,
    box,
    drawn,
    fixed,
    widths,
):
    """Per figure: its box in the level image, whether it is drawn, its key points in box
    pixels and its line widths (outputs filled in place).

    Inputs are the (N, K) key points' camera ``depth``, ``lateral`` offset and ``height``
    (metres) and per person the ``centre_depth``, ``stature`` and ``head_half_width``
    (metres); ``focal`` in pixels, (``cx``, ``cy``) the level principal point, the camera's
    ``mount_height`` and ``range_max`` (metres), the level image size. The box is the key
    points grown by the limb and head half-widths, pixel edges (max exclusive) clipped to the
    image: ``box`` (4, N) u0, v0, u1, v1. A figure is ``drawn`` when all its key points are
    past the near clip, its centre within range and its box not empty. ``fixed`` (N, K, 2):
    key points relative to the box with ``_SHIFT`` fraction bits. ``widths`` (N, 7): leg,
    shoe, arm, forearm and neck thickness, head half-axes (pixels; axes with ``_SHIFT``
    fraction bits), at least 1.
    """
    n, k = depth.shape
    uv = np.empty((k, 2))
    for i in range(n):
        px_per_m = focal / max(centre_depth[i], NEAR_CLIP)
        u_min, v_min, u_max, v_max, depth_min = np.inf, np.inf, -np.inf, -np.inf, np.inf
        for j in range(k):
            px = focal / max(depth[i, j], NEAR_CLIP)
            u = lateral[i, j] * px + cx
            v = (mount_height - height[i, j]) * px + cy
            uv[j, 0], uv[j, 1] = u, v
            u_min, u_max = min(u_min, u), max(u_max, u)
            v_min, v_max = min(v_min, v), max(v_max, v)
            depth_min = min(depth_min, depth[i, j])
        side = max(0.5 * LEG_THICKNESS * stature[i], head_half_width[i]) * px_per_m + 2.0
        head = HEAD_HALF_HEIGHT * stature[i] * px_per_m + 2.0
        u0 = min(max(np.floor(u_min - side), 0.0), level_w)
        v0 = min(max(np.floor(v_min - head), 0.0), level_h)
        u1 = min(max(np.ceil(u_max + side) + 1.0, 0.0), level_w)
        v1 = min(max(np.ceil(v_max + side) + 1.0, 0.0), level_h)
        box[0, i], box[1, i], box[2, i], box[3, i] = int(u0), int(v0), int(u1), int(v1)
        drawn[i] = depth_min > NEAR_CLIP and centre_depth[i] < range_max and u0 < u1 and v0 < v1
        origin_u, origin_v = np.int32(int(u0) << _SHIFT), np.int32(int(v0) << _SHIFT)
        for j in range(k):
            fixed[i, j, 0] = np.int32(np.rint(uv[j, 0] * _SCALE)) - origin_u
            fixed[i, j, 1] = np.int32(np.rint(uv[j, 1] * _SCALE)) - origin_v
        leg = max(np.rint(stature[i] * LEG_THICKNESS * px_per_m), 1.0)
        arm = max(np.rint(stature[i] * ARM_THICKNESS * px_per_m), 1.0)
        neck = max(np.rint(stature[i] * NECK_THICKNESS * px_per_m), 1.0)
        widths[i, 0], widths[i, 2], widths[i, 4] = int(leg), int(arm), int(neck)
        widths[i, 1] = int(max(np.rint(leg * 0.6), 1.0))
        widths[i, 3] = int(max(np.rint(arm * 0.8), 1.0))
        widths[i, 5] = int(max(np.rint(head_half_width[i] * px_per_m * _SCALE), 1.0))
        widths[i, 6] = int(max(np.rint(HEAD_HALF_HEIGHT * stature[i] * px_per_m * _SCALE), 1.0))


@numba.njit(cache=True, nogil=True)
def _composite_kernel(
    parts, palette, centre_depth, label, x0, y0, depth, top_row, layers, image, labels
):
    """Lay one figure over the level image and labels where the background does not hide it.

    ``parts``: (h, w) uint8 part ids of the figure's box at column ``x0``, row ``y0`` (0 = not
    figure); ``palette``: (6,) uint32 packed colour of each part id. A figure pixel is hidden
    at or below the top edge of any background layer (of the first ``layers``) nearer than the
    person's ``centre_depth``; visible pixels get the part's colour and ``label``.
    """
    h, w = parts.shape
    image_height = image.shape[0]
    for c in range(w):
        u = x0 + c
        cover = image_height
        for layer in range(layers):
            if depth[u, layer] < centre_depth:
                cover = min(cover, top_row[u, layer])
        for r in range(min(h, cover - y0)):
            part = parts[r, c]
            if part:
                image[y0 + r, u] = palette[part]
                labels[y0 + r, u] = label


@numba.njit(cache=True, nogil=True)
def _mask_kernel(source, labels, label, x0, y0, amodal, visible):
    """Amodal and visible mask of one person, their pixel counts and boxes.

    ``source``: (h, w) uint8 figure part ids (0 = not figure) of the image box at column
    ``x0``, row ``y0``; ``labels``: (H, W) uint16 instance labels. Sets ``amodal`` (H, W) bool
    where the figure is and, if it has a pixel, ``visible`` (H, W) bool where ``labels ==
    label`` in the box (both zeroed by the caller). Returns (amodal pixels, visible pixels,
    amodal box x_min, y_min, x_max, y_max, visible box the same; max exclusive, zeros when
    empty).
    """
    h, w = source.shape
    n_amodal, n_visible = 0, 0
    ax0, ay0, ax1, ay1 = w, h, 0, 0
    for r in range(h):
        for c in range(w):
            if source[r, c]:
                amodal[y0 + r, x0 + c] = True
                n_amodal += 1
                ax0, ax1 = min(ax0, c), max(ax1, c + 1)
                ay0, ay1 = min(ay0, r), max(ay1, r + 1)
    if not n_amodal:
        return 0, 0, 0, 0, 0, 0, 0, 0, 0, 0
    vx0, vy0, vx1, vy1 = w, h, 0, 0
    for r in range(h):
        for c in range(w):
            if labels[y0 + r, x0 + c] == label:
                visible[y0 + r, x0 + c] = True
                n_visible += 1
                vx0, vx1 = min(vx0, c), max(vx1, c + 1)
                vy0, vy1 = min(vy0, r), max(vy1, r + 1)
    if not n_visible:
        vx0, vy0, vx1, vy1 = -x0, -y0, -x0, -y0  # a zero box
    return (
        n_amodal,
        n_visible,
        x0 + ax0,
        y0 + ay0,
        x0 + ax1,
        y0 + ay1,
        x0 + vx0,
        y0 + vy0,
        x0 + vx1,
        y0 + vy1,
    )


def _image_box(
    homography: np.ndarray, u0: int, v0: int, u1: int, v1: int, width: int, height: int
) -> tuple[int, int, int, int]:
    """Output-image pixel box (x0, y0, x1, y1), max exclusive, that covers level pixels
    [u0, u1) x [v0, v1) (a homography maps the box's corners; one pixel of margin)."""
    corners = np.array([[u0, v0, 1.0], [u1, v0, 1.0], [u0, v1, 1.0], [u1, v1, 1.0]])
    corners[:, :2] -= 0.5  # pixel edges
    mapped = corners @ homography.T
    x = mapped[:, 0] / mapped[:, 2]
    y = mapped[:, 1] / mapped[:, 2]
    return (
        max(0, math.floor(x.min()) - 1),
        max(0, math.floor(y.min()) - 1),
        min(width, math.ceil(x.max()) + 2),
        min(height, math.ceil(y.max()) + 2),
    )


def _person_palette(colors: np.ndarray, depth: np.ndarray, config: CameraConfig) -> np.ndarray:
    """(N, 6) uint32 look-up tables from part id (0 = not figure) to packed RGBA colour.

    ``colors``: (N, 5, 3) RGB of part ids 1-5, lit and fogged by each person's (N,) depth.
    """
    shade = (1.0 - FOG * np.clip(depth / config.range_max, 0.0, 1.0)) * config.lighting
    rgba = np.zeros((len(depth), 6, 4), dtype=np.uint8)
    rgba[:, 1:6, 3] = ALPHA_SOLID
    rgb = colors * shade[:, None, None]
    rgb += 0.5
    rgba[:, 1:6, :3] = np.clip(rgb, 0.0, 255.0)  # truncation of x + 0.5: round to nearest
    return rgba.view(np.uint32).reshape(len(depth), 6)
