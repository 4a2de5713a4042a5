"""A forward-looking pinhole RGB camera: a 2.5D extruded-world render with amodal ground truth.

Like Stage's camera, the world is an extrusion of the floor plan: walls are vertical quads,
obstacles are prisms (boxes, cylinders) of their height, other robots short cylinders, people
articulated human figures (head, hair, torso, arms, legs). The renderer works in two passes:

1. Background by per-column ray casting. Every image column is a vertical plane through the
   optical centre. One vectorised pass intersects the column rays with all wall and obstacle
   faces and all round obstacles and robots (``(W, M)`` hits), then peels the hits near to far.
   On a level camera a prism standing on the floor covers one contiguous run of rows, from its
   top edge down to its foot, and a far prism can only show above the tops of the nearer ones
   (the voxel-terrain "running horizon"), so each column is a few disjoint row spans. Spans,
   floor and backdrop are turned into one index image and one colour-table lookup.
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
import numpy as np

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
MAX_LAYERS = 8  # most background hits peeled per column (the rest are hidden by then)

# Body proportions as fractions of stature, after Drillis & Contini (1966) as tabulated in
# D. A. Winter, "Biomechanics and Motor Control of Human Movement", 4th ed., Fig. 4.1.
SHOULDER_Z = 0.818
CHIN_Z = 0.870
HIP_Z = 0.530
HIP_WIDTH = 0.191
UPPER_ARM = 0.186
FOREARM_HAND = 0.254  # forearm 0.146 + hand 0.108
HEAD_HALF_HEIGHT = 0.065  # chin to crown is 0.130 of stature
HEAD_HALF_WIDTH = 0.045  # head breadth about 0.09 of stature
HEAD_HALF_DEPTH = 0.055
CHEST_HALF_DEPTH = 0.065
LIMB_THICKNESS = {"leg": 0.075, "arm": 0.05, "neck": 0.06}  # fractions of stature
LEG_SWING = 0.35  # radians of hip swing at the peak of the walking cycle
ARM_SWING = 0.30  # radians of shoulder swing, opposite to the legs

# Part ids painted into the figure buffers; index into a person's colour lookup table.
PART_TROUSERS, PART_SHIRT, PART_SKIN, PART_HAIR, PART_SHOES = 1, 2, 3, 4, 5
SHOE_COLOR = (30, 28, 28)
_SHIFT = 4  # OpenCV sub-pixel bits for figure drawing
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
            clipped to the image.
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
class _Tables:
    """Per-configuration constants: level virtual camera, floor palette, remap tables."""

    focal: float
    K: np.ndarray
    level_width: int
    level_height: int
    level_cx: float
    level_cy: float
    column_x: np.ndarray  # (Wl,) (u - cx) / f of each level column
    rows: np.ndarray  # (Hl,) float row coordinates
    floor_first_row: int  # first level row whose centre looks below the horizon
    floor_depth_over_tile: np.ndarray  # (Hl - floor_first_row, 1) float32 depth / FLOOR_TILE
    background_palette: np.ndarray  # (2 * Hl,) uint32 packed RGBA: 2 tones per row
    background_base: np.ndarray  # (Hl, 1) int32 index of each row's first tone
    remap: tuple[np.ndarray, np.ndarray] | None  # fixed-point maps level -> output, or None


def _pack(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) float RGB in 0-255 -> (...) uint32 little-endian RGBA with alpha 255."""
    c = np.clip(rgb + 0.5, 0.0, 255.0).astype(np.uint32)
    return c[..., 0] | (c[..., 1] << 8) | (c[..., 2] << 16) | np.uint32(0xFF000000)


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
        remap = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)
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
    tone_a = (mean + contrast * (tones[0] - mean)) * fog * config.lighting
    tone_b = (mean + contrast * (tones[1] - mean)) * fog * config.lighting
    backdrop_rows = floor_first_row
    backdrop = np.asarray(BACKDROP, dtype=float) * config.lighting
    shade = np.linspace(1.0, 0.85, max(backdrop_rows, 1))[:backdrop_rows, None]
    palette = np.empty((level_h, 2, 3))
    palette[:backdrop_rows] = (backdrop * shade)[:, None, :]
    palette[backdrop_rows:, 0] = tone_a
    palette[backdrop_rows:, 1] = tone_b
    tables = _Tables(
        focal=focal,
        K=K,
        level_width=level_w,
        level_height=level_h,
        level_cx=level_cx,
        level_cy=level_cy,
        column_x=column_x,
        rows=rows,
        floor_first_row=floor_first_row,
        floor_depth_over_tile=(floor_depth / FLOOR_TILE).astype(np.float32)[:, None],
        background_palette=_pack(palette).reshape(-1),
        background_base=(2 * np.arange(level_h, dtype=np.int32))[:, None],
        remap=remap,
    )
    for array in (K, column_x, rows, tables.floor_depth_over_tile, tables.background_palette):
        array.flags.writeable = False
    return tables


@dataclass
class _Occluders:
    """Background hit candidates for one frame: segments then circles, culled to the view."""

    seg_start: np.ndarray  # (S, 2)
    seg_dir: np.ndarray  # (S, 2) end - start
    seg_normal: np.ndarray  # (S, 2) unit normal
    seg_length: np.ndarray  # (S,)
    seg_panels: np.ndarray  # (S,) bool, draw wall panel seams
    circle_center: np.ndarray  # (C, 2)
    circle_radius: np.ndarray  # (C,)
    height: np.ndarray  # (S + C,) top height, metres
    split: np.ndarray  # (S + C,) height where the upper colour band starts, metres
    upper: np.ndarray  # (S + C, 3) float RGB above ``split``
    lower: np.ndarray  # (S + C, 3) float RGB below ``split``


def _occluders(world: Any, robot_index: int, camera_xy: np.ndarray, reach: float) -> _Occluders:
    """Walls, obstacle faces, round obstacles and other robots within ``reach`` of the camera."""
    starts, ends, heights, colors = [], [], [], []
    for wall in world.walls:
        starts.append(wall.start)
        ends.append(wall.end)
        heights.append(wall.height)
        colors.append(wall.color)
    n_walls = len(starts)
    boxes = [o for o in world.obstacles if o.shape != "round"]
    rounds = [o for o in world.obstacles if o.shape == "round"]
    box_heights, box_colors, box_distractor = [], [], []
    if boxes:
        centers = np.array([o.center for o in boxes], dtype=float)
        half = 0.5 * np.array([o.size for o in boxes], dtype=float)
        yaw = np.array([o.yaw for o in boxes], dtype=float)
        local = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
        corners_local = local[None, :, :] * half[:, None, :]  # (B, 4, 2), counter-clockwise
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        corners = (
            np.stack(
                [
                    c * corners_local[..., 0] - s * corners_local[..., 1],
                    s * corners_local[..., 0] + c * corners_local[..., 1],
                ],
                axis=-1,
            )
            + centers[:, None, :]
        )
        box_start = corners.reshape(-1, 2)
        box_end = np.roll(corners, -1, axis=1).reshape(-1, 2)
        for o in boxes:
            box_heights.extend([o.height] * 4)
            box_colors.extend([o.color] * 4)
            box_distractor.extend([o.distractor] * 4)
    else:
        box_start = box_end = np.zeros((0, 2))
    seg_start = np.concatenate([np.asarray(starts, dtype=float).reshape(-1, 2), box_start])
    seg_end = np.concatenate([np.asarray(ends, dtype=float).reshape(-1, 2), box_end])
    circle_center = [o.center for o in rounds]
    circle_radius = [o.radius for o in rounds]
    circle_heights = [o.height for o in rounds]
    circle_colors = [o.color for o in rounds]
    circle_distractor = [o.distractor for o in rounds]
    for index, robot in enumerate(world.robots):
        if index == robot_index:
            continue
        circle_center.append((robot.pose[0], robot.pose[1]))
        circle_radius.append(robot.radius)
        circle_heights.append(ROBOT_HEIGHT)
        circle_colors.append(robot.color)
        circle_distractor.append(False)
    circle_center = np.asarray(circle_center, dtype=float).reshape(-1, 2)
    circle_radius = np.asarray(circle_radius, dtype=float)

    seg_dir = seg_end - seg_start
    seg_length = np.hypot(seg_dir[:, 0], seg_dir[:, 1])
    # Cull faces entirely beyond reach (distance from the camera to the segment).
    rel = camera_xy - seg_start
    t = np.clip(np.einsum("ij,ij->i", rel, seg_dir) / np.maximum(seg_length**2, 1e-12), 0, 1)
    nearest = seg_start + t[:, None] * seg_dir
    seg_keep = (np.hypot(*(nearest - camera_xy).T) < reach) & (seg_length > 0)
    circle_keep = np.hypot(*(circle_center - camera_xy).T) - circle_radius < reach

    n_seg = len(seg_start)
    seg_height = np.asarray(heights + box_heights, dtype=float).reshape(n_seg)
    seg_color = np.asarray(colors + box_colors, dtype=float).reshape(n_seg, 3)
    seg_distractor = np.asarray([False] * n_walls + box_distractor, dtype=bool).reshape(n_seg)
    is_wall = np.arange(n_seg) < n_walls
    n_circ = len(circle_center)
    circ_height = np.asarray(circle_heights, dtype=float).reshape(n_circ)
    circ_color = np.asarray(circle_colors, dtype=float).reshape(n_circ, 3)
    circ_distractor = np.asarray(circle_distractor, dtype=bool).reshape(n_circ)
    is_robot = np.arange(n_circ) >= len(rounds)

    height = np.concatenate([seg_height, circ_height])
    color = np.concatenate([seg_color, circ_color])
    distractor = np.concatenate([seg_distractor, circ_distractor])
    upper = color.copy()
    lower = color.copy()
    split = np.zeros(len(height))
    # Walls: a dark baseboard below BASEBOARD_HEIGHT.
    wall_rows = np.flatnonzero(is_wall)
    split[wall_rows] = np.minimum(BASEBOARD_HEIGHT, height[wall_rows])
    lower[wall_rows] *= BASEBOARD_SHADE
    # Distractors: body in the obstacle colour under a skin-toned head band.
    split[distractor] = np.maximum(height[distractor] - DISTRACTOR_TOP, 0.0)
    upper[distractor] = DISTRACTOR_TOP_COLOR
    # Robots: body colour under a dark sensor band.
    robot_rows = n_seg + np.flatnonzero(is_robot)
    split[robot_rows] = ROBOT_HEIGHT - ROBOT_TOP
    upper[robot_rows] = ROBOT_TOP_COLOR

    keep = np.concatenate([seg_keep, circle_keep])
    normal = (
        np.stack([-seg_dir[:, 1], seg_dir[:, 0]], axis=1) / np.maximum(seg_length, 1e-12)[:, None]
    )
    return _Occluders(
        seg_start=seg_start[seg_keep],
        seg_dir=seg_dir[seg_keep],
        seg_normal=normal[seg_keep],
        seg_length=seg_length[seg_keep],
        seg_panels=is_wall[seg_keep],
        circle_center=circle_center[circle_keep],
        circle_radius=circle_radius[circle_keep],
        height=height[keep],
        split=split[keep],
        upper=upper[keep],
        lower=lower[keep],
    )


@dataclass
class _Background:
    """The background of one frame in the level camera."""

    image: np.ndarray  # (Hl, Wl) uint32 packed RGBA
    depth: np.ndarray  # (L, Wl) depth of the L peeled layers per column (inf = none)
    top_row: np.ndarray  # (L, Wl) int first row each layer covers (its top edge)


def _render_background(
    tables: _Tables,
    config: CameraConfig,
    occ: _Occluders,
    camera_xy: np.ndarray,
    yaw: float,
) -> _Background:
    width, height, focal = tables.level_width, tables.level_height, tables.focal
    cam_h = config.mount_height
    forward = np.array([math.cos(yaw), math.sin(yaw)])
    right = np.array([math.sin(yaw), -math.cos(yaw)])
    # Column ray directions with unit forward component: a hit at parameter s has depth s.
    ray = forward[None, :] + tables.column_x[:, None] * right[None, :]  # (W, 2)
    n_seg = len(occ.seg_start)

    # Rays against segments: camera + s * ray = start + t * dir.
    rel = occ.seg_start - camera_xy  # (S, 2)
    denom = ray[:, None, 0] * occ.seg_dir[None, :, 1] - ray[:, None, 1] * occ.seg_dir[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / denom
        s_seg = (
            rel[None, :, 0] * occ.seg_dir[None, :, 1] - rel[None, :, 1] * occ.seg_dir[None, :, 0]
        ) * inv
        t_seg = (rel[None, :, 0] * ray[:, None, 1] - rel[None, :, 1] * ray[:, None, 0]) * inv
    s_seg[~((t_seg >= 0.0) & (t_seg <= 1.0))] = np.inf
    # Rays against circles: |camera + s * ray - centre|^2 = r^2, nearer root.
    oc = camera_xy - occ.circle_center  # (C, 2)
    a = (ray * ray).sum(axis=1)[:, None]  # (W, 1)
    b = ray @ oc.T  # (W, C) half of the linear coefficient
    c = (oc * oc).sum(axis=1)[None, :] - occ.circle_radius[None, :] ** 2
    disc = b * b - a * c
    with np.errstate(invalid="ignore"):
        s_circ = (-b - np.sqrt(disc)) / a
    s_circ[~(disc >= 0.0)] = np.inf
    depth_all = np.concatenate([s_seg, s_circ], axis=1)  # (W, M)
    depth_all[~((depth_all > NEAR_CLIP) & (depth_all < config.range_max))] = np.inf

    columns = np.arange(width)
    horizon = np.full(width, float(height))  # running minimum of the tops of nearer layers
    layer_index, layer_depth, layer_top, layer_bottom, layer_visible_bottom = [], [], [], [], []
    if depth_all.shape[1]:
        for _ in range(MAX_LAYERS):
            index = depth_all.argmin(axis=1)
            depth = depth_all[columns, index]
            hit = np.isfinite(depth)
            if not hit.any():
                break
            depth_all[columns, index] = np.inf
            safe = np.where(hit, depth, 1.0)
            top = np.where(
                hit, tables.level_cy - focal * (occ.height[index] - cam_h) / safe, height
            )
            bottom = np.where(hit, tables.level_cy + focal * cam_h / safe, height)
            layer_index.append(index)
            layer_depth.append(np.where(hit, depth, np.inf))
            layer_top.append(top)
            layer_bottom.append(bottom)
            layer_visible_bottom.append(np.minimum(bottom, horizon))
            horizon = np.minimum(horizon, top)
            if not (horizon > 0.0).any():
                break
    n_layers = len(layer_index)

    # Floor and backdrop: checker tiles in map coordinates, one palette entry per row and tone.
    image_index = np.empty((height, width), dtype=np.int32)
    first = tables.floor_first_row
    image_index[:first] = tables.background_base[:first]
    tile_x = (forward[0] + tables.column_x * right[0]).astype(np.float32)
    tile_y = (forward[1] + tables.column_x * right[1]).astype(np.float32)
    depth_rows = tables.floor_depth_over_tile
    # The offset keeps coordinates positive so that truncation is floor (valid within 4 km).
    offset = 8192.0
    gx = depth_rows * tile_x[None, :]
    gx += np.float32(camera_xy[0] / FLOOR_TILE + offset)
    gy = depth_rows * tile_y[None, :]
    gy += np.float32(camera_xy[1] / FLOOR_TILE + offset)
    parity = (gx.astype(np.int32) + gy.astype(np.int32)) & 1
    parity += tables.background_base[first:]
    image_index[first:] = parity

    if n_layers:
        index = np.stack(layer_index)  # (L, W)
        depth = np.stack(layer_depth)
        top = np.stack(layer_top)
        bottom_visible = np.stack(layer_visible_bottom)
        hit = np.isfinite(depth)
        safe = np.where(hit, depth, 1.0)
        split_row = tables.level_cy - focal * (occ.split[index] - cam_h) / safe
        # Integer spans: row r is covered by [y0, y1) when ceil(y0) <= r < ceil(y1).
        row_top = np.clip(np.ceil(top), 0, height).astype(np.int32)
        row_end = np.clip(np.ceil(bottom_visible), 0, height).astype(np.int32)
        row_end = np.maximum(row_end, row_top)
        row_split = np.clip(np.ceil(split_row), row_top, row_end).astype(np.int32)
        # Colours of each layer's two bands, shaded by the face orientation to the key light,
        # the wall panels and the distance.
        hit_x = camera_xy[0] + safe * ray[None, :, 0]
        hit_y = camera_xy[1] + safe * ray[None, :, 1]
        is_seg = index < n_seg
        seg_index = np.minimum(index, max(n_seg - 1, 0))
        circ_index = np.clip(index - n_seg, 0, max(len(occ.circle_center) - 1, 0))
        if n_seg:
            normal_x = occ.seg_normal[seg_index, 0]
            normal_y = occ.seg_normal[seg_index, 1]
            along = (hit_x - occ.seg_start[seg_index, 0]) * occ.seg_dir[seg_index, 0] + (
                hit_y - occ.seg_start[seg_index, 1]
            ) * occ.seg_dir[seg_index, 1]
            along /= occ.seg_length[seg_index]
            panel = along / WALL_PANEL
            seam = (panel - np.floor(panel)) < (WALL_SEAM / WALL_PANEL)
            panel_shade = 1.0 - 0.03 * ((np.floor(panel).astype(np.int64) * 7) % 3)
            texture = np.where(
                is_seg & occ.seg_panels[seg_index], np.where(seam, 0.8, panel_shade), 1.0
            )
        else:
            normal_x = normal_y = np.zeros_like(safe)
            texture = np.ones_like(safe)
        if len(occ.circle_center):
            cn_x = (hit_x - occ.circle_center[circ_index, 0]) / occ.circle_radius[circ_index]
            cn_y = (hit_y - occ.circle_center[circ_index, 1]) / occ.circle_radius[circ_index]
            normal_x = np.where(is_seg, normal_x, cn_x)
            normal_y = np.where(is_seg, normal_y, cn_y)
        lambert = np.abs(normal_x * LIGHT_DIRECTION[0] + normal_y * LIGHT_DIRECTION[1])
        shade = (0.55 + 0.45 * lambert) * texture
        shade *= 1.0 - FOG * np.clip(safe / config.range_max, 0.0, 1.0)
        shade *= config.lighting
        colors = np.empty((n_layers, 2, width), dtype=np.uint32)
        colors[:, 0] = _pack(occ.upper[index] * shade[..., None])
        colors[:, 1] = _pack(occ.lower[index] * shade[..., None])
        # Band ids: 0 = background, 2k+1 = upper band of layer k, 2k+2 = lower band.
        band_ids = 2 * np.arange(n_layers, dtype=np.int32)[:, None] + 1
        diff = np.zeros((height + 1) * width, dtype=np.int32)
        flat_columns = np.broadcast_to(columns, (n_layers, width))
        np.add.at(
            diff,
            (row_top * width + flat_columns).ravel(),
            np.broadcast_to(band_ids, row_top.shape).ravel(),
        )
        np.add.at(diff, (row_split * width + flat_columns).ravel(), 1)
        np.add.at(
            diff,
            (row_end * width + flat_columns).ravel(),
            -np.broadcast_to(band_ids + 1, row_top.shape).ravel(),
        )
        bands = np.cumsum(diff.reshape(height + 1, width)[:height], axis=0)
        palette_size = len(tables.background_palette)
        table = np.concatenate([tables.background_palette, colors.reshape(-1)])
        layered = bands > 0
        image_index[layered] = (palette_size - width + bands * width + columns[None, :])[layered]
        image = table[image_index]
        layer_top_rows = np.where(hit, row_top, height)
    else:
        image = tables.background_palette[image_index]
        depth = np.full((0, width), np.inf)
        layer_top_rows = np.zeros((0, width), dtype=np.int32)
    return _Background(image=image, depth=depth, top_row=layer_top_rows)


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


def _figure_points(people: list[Any], camera_xy: np.ndarray) -> dict[str, np.ndarray]:
    """3D key points and silhouette sizes of all figures at once (vectorised over people)."""
    n = len(people)
    position = np.array([p.position for p in people], dtype=float).reshape(n, 2)
    heading = np.array([p.heading for p in people], dtype=float)
    stature = np.array([p.appearance.height for p in people], dtype=float)
    shoulder = np.array([p.appearance.shoulder_width for p in people], dtype=float)
    phase = np.array([p.walk_phase for p in people], dtype=float)
    arm_pose = np.array([p.appearance.arm_pose for p in people], dtype=float)
    fwd = np.stack([np.cos(heading), np.sin(heading)], axis=1)  # (N, 2) the way they face
    left = np.stack([-fwd[:, 1], fwd[:, 0]], axis=1)
    rel = position - camera_xy
    distance = np.hypot(rel[:, 0], rel[:, 1])
    los = rel / np.maximum(distance, 1e-9)[:, None]
    across = np.stack([los[:, 1], -los[:, 0]], axis=1)  # horizontal, perpendicular to the view
    across_l = np.abs((across * left).sum(axis=1))
    across_f = np.abs((across * fwd).sum(axis=1))

    def silhouette(half_width: np.ndarray, half_depth: np.ndarray) -> np.ndarray:
        # Half-width of an elliptic cross-section seen along ``los`` (its support function).
        return np.hypot(half_width * across_l, half_depth * across_f)

    chest = silhouette(0.5 * shoulder, CHEST_HALF_DEPTH * stature)
    hips = silhouette(0.5 * HIP_WIDTH * stature, 0.8 * CHEST_HALF_DEPTH * stature)
    head_half_width = silhouette(HEAD_HALF_WIDTH * stature, HEAD_HALF_DEPTH * stature)

    points = np.zeros((n, 21, 3))
    points[:, :, :2] = position[:, None, :]

    def put(index: int, offset: np.ndarray, z: np.ndarray) -> None:
        points[:, index, :2] += offset
        points[:, index, 2] = z

    zero = np.zeros((n, 2))
    put(_SHIRT_TL, chest[:, None] * across, SHOULDER_Z * stature)
    put(_SHIRT_TR, -chest[:, None] * across, SHOULDER_Z * stature)
    put(_WAIST_R, -hips[:, None] * across, WAIST_Z * stature)
    put(_WAIST_L, hips[:, None] * across, WAIST_Z * stature)
    put(_CROTCH_R, -hips[:, None] * across, CROTCH_Z * stature)
    put(_CROTCH_L, hips[:, None] * across, CROTCH_Z * stature)
    put(_NECK_LOW, zero, (SHOULDER_Z - 0.02) * stature)
    put(_NECK_HIGH, zero, (CHIN_Z + 0.02) * stature)
    put(_HEAD, zero, (CHIN_Z + HEAD_HALF_HEIGHT) * stature)
    leg = (HIP_Z - FOOT_Z) * stature
    swing = LEG_SWING * np.sin(phase)
    hip_offset = 0.25 * HIP_WIDTH * stature
    for hip, foot, toe, side, sign in (
        (_HIP_L, _FOOT_L, _TOE_L, 1.0, 1.0),
        (_HIP_R, _FOOT_R, _TOE_R, -1.0, -1.0),
    ):
        base = side * hip_offset[:, None] * left
        put(hip, base, HIP_Z * stature)
        angle = sign * swing
        put(
            foot,
            base + (leg * np.sin(angle))[:, None] * fwd,
            HIP_Z * stature - leg * np.cos(angle),
        )
        put(
            toe,
            base + (leg * np.sin(angle) + TOE_LENGTH * stature)[:, None] * fwd,
            HIP_Z * stature - leg * np.cos(angle),
        )
    arm_offset = 0.5 * shoulder - 0.5 * LIMB_THICKNESS["arm"] * stature
    shoulder_z = (SHOULDER_Z - 0.025) * stature
    for joint, elbow, hand, side in (
        (_SHOULDER_L, _ELBOW_L, _HAND_L, 1.0),
        (_SHOULDER_R, _ELBOW_R, _HAND_R, -1.0),
    ):
        base = side * arm_offset[:, None] * left
        put(joint, base, shoulder_z)
        # Arm direction: down, swung fore/aft by the gait, lifted sideways by arm_pose.
        fore = -side * ARM_SWING * np.sin(phase)
        down = -np.cos(arm_pose) * np.cos(fore)
        ahead = np.cos(arm_pose) * np.sin(fore)
        out = np.sin(arm_pose)
        direction_xy = ahead[:, None] * fwd + (side * out)[:, None] * left
        put(
            elbow,
            base + (UPPER_ARM * stature)[:, None] * direction_xy,
            shoulder_z + UPPER_ARM * stature * down,
        )
        reach = (UPPER_ARM + FOREARM_HAND) * stature
        put(hand, base + reach[:, None] * direction_xy, shoulder_z + reach * down)
    return {
        "points": points,
        "distance": distance,
        "head_half_width": head_half_width,
        "stature": stature,
        "facing": -(fwd * los).sum(axis=1),  # 1 = faces the camera, -1 = back to it
    }


def _draw_figure(
    u: np.ndarray,
    v: np.ndarray,
    part_depth: np.ndarray,
    px_per_m: float,
    stature: float,
    head_half_width: float,
    facing: float,
    origin: tuple[int, int],
    shape: tuple[int, int],
) -> np.ndarray:
    """Paint one figure's part ids into a (h, w) uint8 buffer whose top-left pixel is ``origin``.

    ``u``, ``v``: (21,) key point pixel coordinates in the level image; ``part_depth``: (21,)
    their depths, used to draw far limbs before the torso and near limbs after it.
    """
    buffer = np.zeros(shape, dtype=np.uint8)
    pts = np.empty((21, 2), dtype=np.int32)
    pts[:, 0] = np.rint((u - origin[0]) * _SCALE)
    pts[:, 1] = np.rint((v - origin[1]) * _SCALE)
    line = cv2.LINE_8

    def thickness(name: str) -> int:
        return max(1, round(LIMB_THICKNESS[name] * stature * px_per_m))

    def limb(a: int, b: int, part: int, width: int) -> None:
        cv2.line(buffer, tuple(pts[a]), tuple(pts[b]), part, width, line, _SHIFT)

    leg_w, arm_w = thickness("leg"), thickness("arm")
    shoe_w = max(1, round(0.6 * leg_w))

    def leg(hip: int, foot: int, toe: int) -> None:
        limb(hip, foot, PART_TROUSERS, leg_w)
        limb(foot, toe, PART_SHOES, shoe_w)

    def arm(joint: int, elbow: int, hand: int) -> None:
        limb(joint, elbow, PART_SHIRT, arm_w)
        limb(elbow, hand, PART_SKIN, max(1, round(0.8 * arm_w)))

    def torso() -> None:
        cv2.fillConvexPoly(
            buffer, pts[[_WAIST_L, _WAIST_R, _CROTCH_R, _CROTCH_L]], PART_TROUSERS, line, _SHIFT
        )
        cv2.fillConvexPoly(
            buffer, pts[[_SHIRT_TL, _SHIRT_TR, _WAIST_R, _WAIST_L]], PART_SHIRT, line, _SHIFT
        )

    centre = part_depth[_NECK_LOW]
    limbs = [
        (part_depth[_HIP_L], lambda: leg(_HIP_L, _FOOT_L, _TOE_L)),
        (part_depth[_HIP_R], lambda: leg(_HIP_R, _FOOT_R, _TOE_R)),
        (part_depth[_SHOULDER_L], lambda: arm(_SHOULDER_L, _ELBOW_L, _HAND_L)),
        (part_depth[_SHOULDER_R], lambda: arm(_SHOULDER_R, _ELBOW_R, _HAND_R)),
    ]
    limbs.sort(key=lambda item: -item[0])
    for depth, draw in limbs:
        if depth > centre:
            draw()
    torso()
    for depth, draw in limbs:
        if depth <= centre:
            draw()
    limb(_NECK_LOW, _NECK_HIGH, PART_SKIN, thickness("neck"))
    axes = (
        max(1, round(head_half_width * px_per_m * _SCALE)),
        max(1, round(HEAD_HALF_HEIGHT * stature * px_per_m * _SCALE)),
    )
    head = tuple(pts[_HEAD])
    if facing > -0.3:
        # Face towards the camera (or in profile): skin, with hair on the upper half.
        cv2.ellipse(buffer, head, axes, 0.0, 0.0, 360.0, PART_SKIN, -1, line, _SHIFT)
        cv2.ellipse(buffer, head, axes, 0.0, 180.0, 360.0, PART_HAIR, -1, line, _SHIFT)
    else:
        cv2.ellipse(buffer, head, axes, 0.0, 0.0, 360.0, PART_HAIR, -1, line, _SHIFT)
    return buffer


def _box(mask: np.ndarray, origin: tuple[int, int]) -> tuple[float, float, float, float] | None:
    """Pixel-edge box (x_min, y_min, x_max, y_max), max exclusive, of a mask; None if empty."""
    cols = np.flatnonzero(mask.any(axis=0))
    if not len(cols):
        return None
    rows = np.flatnonzero(mask.any(axis=1))
    return (
        origin[0] + cols[0],
        origin[1] + rows[0],
        origin[0] + cols[-1] + 1,
        origin[1] + rows[-1] + 1,
    )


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
        UserError: ``robot_index`` is out of range, or noise is asked for without an ``rng``.
        ConfigError: the pitch leaves the supported range.
    """
    robots = world.robots
    if not 0 <= robot_index < len(robots):
        raise UserError(
            f"robot_index {robot_index} is out of range: the world has {len(robots)} robots"
        )
    if config.noise_std > 0.0 and rng is None:
        raise UserError("camera.noise_std > 0 needs a numpy Generator: pass rng to render()")
    tables = _tables(config)
    pose = np.asarray(robots[robot_index].pose, dtype=float)
    camera_xy = pose[:2].copy()
    yaw = float(pose[2])
    focal, level_w, level_h = tables.focal, tables.level_width, tables.level_height
    occ = _occluders(world, robot_index, camera_xy, config.range_max)
    background = _render_background(tables, config, occ, camera_xy, yaw)
    image = background.image
    labels = np.zeros((level_h, level_w), dtype=np.uint16)

    people = list(world.people)
    table = np.zeros(len(people), dtype=GT_PERSON_DTYPE)
    figures: list[tuple[int, tuple[int, int], np.ndarray]] = []  # (row, origin, amodal buffer)
    if people:
        figure = _figure_points(people, camera_xy)
        forward = np.array([math.cos(yaw), math.sin(yaw)])
        right = np.array([math.sin(yaw), -math.cos(yaw)])
        points = figure["points"]
        rel = points[:, :, :2] - camera_xy
        depth = rel @ forward  # (N, 21) level-camera depth of every key point
        lateral = rel @ right
        safe = np.maximum(depth, NEAR_CLIP)
        u_all = tables.level_cx + focal * lateral / safe
        v_all = tables.level_cy + focal * (config.mount_height - points[:, :, 2]) / safe
        centre_rel = np.array([p.position for p in people], dtype=float).reshape(-1, 2) - camera_xy
        centre_depth = centre_rel @ forward
        centre_lateral = centre_rel @ right
        table["person_id"] = [p.id for p in people]
        table["distance"] = figure["distance"]
        table["bearing"] = np.arctan2(-centre_lateral, centre_depth)
        table["map_x"] = centre_rel[:, 0] + camera_xy[0]
        table["map_y"] = centre_rel[:, 1] + camera_xy[1]
        in_range = (depth.min(axis=1) > NEAR_CLIP) & (centre_depth < config.range_max)
        for row in np.argsort(-centre_depth, kind="stable"):
            if not in_range[row]:
                continue
            z = float(centre_depth[row])
            px_per_m = focal / z
            stature = float(figure["stature"][row])
            margin = 0.5 * LIMB_THICKNESS["leg"] * stature * px_per_m + 2.0
            head_margin = HEAD_HALF_HEIGHT * stature * px_per_m + 2.0
            u, v = u_all[row], v_all[row]
            u0 = max(
                0, math.floor(u.min() - max(margin, figure["head_half_width"][row] * px_per_m + 2))
            )
            u1 = min(
                level_w,
                math.ceil(u.max() + max(margin, figure["head_half_width"][row] * px_per_m + 2))
                + 1,
            )
            v0 = max(0, math.floor(v.min() - head_margin))
            v1 = min(level_h, math.ceil(v.max() + margin) + 1)
            if u0 >= u1 or v0 >= v1:
                continue
            buffer = _draw_figure(
                u,
                v,
                depth[row],
                px_per_m,
                stature,
                float(figure["head_half_width"][row]),
                float(figure["facing"][row]),
                (u0, v0),
                (v1 - v0, u1 - u0),
            )
            amodal = buffer > 0
            if not amodal.any():
                continue
            visible = amodal
            if len(background.depth):
                nearer = background.depth[:, u0:u1] < z
                cover = np.where(nearer, background.top_row[:, u0:u1], level_h).min(axis=0)
                visible = amodal & (np.arange(v0, v1)[:, None] < cover[None, :])
            person = people[row]
            lut = _person_palette(person, z, config)
            np.copyto(image[v0:v1, u0:u1], lut[buffer], where=visible)
            labels[v0:v1, u0:u1][visible] = person.id + 1
            figures.append((int(row), (u0, v0), amodal))

    rgb = cv2.cvtColor(image.view(np.uint8).reshape(level_h, level_w, 4), cv2.COLOR_RGBA2RGB)
    height, width = config.height, config.width
    visible_masks: dict[int, np.ndarray] = {}
    amodal_masks: dict[int, np.ndarray] = {}
    for person in people:
        visible_masks[person.id] = np.zeros((height, width), dtype=bool)
        amodal_masks[person.id] = np.zeros((height, width), dtype=bool)
    if tables.remap is not None:
        map1, map2 = tables.remap
        rgb = cv2.remap(rgb, map1, map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        labels = cv2.remap(labels, map1, map2, cv2.INTER_NEAREST)
    for row, (u0, v0), amodal in figures:
        person_id = int(table["person_id"][row])
        label = person_id + 1
        if tables.remap is None:
            h, w = amodal.shape
            amodal_masks[person_id][v0 : v0 + h, u0 : u0 + w] = amodal
            visible_roi = labels[v0 : v0 + h, u0 : u0 + w] == label
            visible_masks[person_id][v0 : v0 + h, u0 : u0 + w] = visible_roi
            amodal_box = _box(amodal, (u0, v0))
            visible_box = _box(visible_roi, (u0, v0))
            amodal_count = int(amodal.sum())
            visible_count = int(visible_roi.sum())
        else:
            level_mask = np.zeros((level_h, level_w), dtype=np.uint8)
            h, w = amodal.shape
            level_mask[v0 : v0 + h, u0 : u0 + w] = amodal
            amodal_full = cv2.remap(level_mask, map1, map2, cv2.INTER_NEAREST).astype(bool)
            visible_full = labels == label
            amodal_masks[person_id] = amodal_full
            visible_masks[person_id] = visible_full
            amodal_box = _box(amodal_full, (0, 0))
            visible_box = _box(visible_full, (0, 0))
            amodal_count = int(amodal_full.sum())
            visible_count = int(visible_full.sum())
        if amodal_box is None:
            continue
        record = table[row]
        record["x_min"], record["y_min"], record["x_max"], record["y_max"] = amodal_box
        if visible_box is not None:
            (
                record["visible_x_min"],
                record["visible_y_min"],
                record["visible_x_max"],
                record["visible_y_max"],
            ) = visible_box
        record["visible_fraction"] = visible_count / amodal_count

    if config.noise_std > 0.0:
        noise = rng.standard_normal(rgb.shape, dtype=np.float32)
        noise *= np.float32(config.noise_std)
        noise += rgb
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


def _person_palette(person: Any, depth: float, config: CameraConfig) -> np.ndarray:
    """(6,) uint32 packed colours indexed by part id (0 unused), lit and fogged for ``depth``."""
    look = person.appearance
    colors = np.array(
        [(0, 0, 0), look.trousers, look.shirt, look.skin, look.hair, SHOE_COLOR], dtype=float
    )
    shade = (1.0 - FOG * min(depth / config.range_max, 1.0)) * config.lighting
    return _pack(colors * shade)
