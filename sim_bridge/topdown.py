"""Top-down pictures of a world, after the paper's scenario figure, and episode animations.

Drawn (Pillow, no matplotlib): walls as black lines; obstacles filled in their colour with a
black outline, darker the taller they are (low furniture light grey, tall shelves black);
distractors outlined orange; people as light-green discs (walkers darker green) with a tick
showing which way they face; robots as discs with a heading line; each robot's LiDAR rays,
camera frustum and trajectory in the robot's colour; a green start and a red goal per robot.
Image x grows with map x, image y with map -y (north up).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from seeknet_core.errors import UserError
from sim_bridge import lidar
from sim_bridge.world import World

# Trajectory / ray colours per robot index (matplotlib's tab10, as in the paper's result figure:
# robot 1 blue, robot 2 orange).
ROBOT_COLOURS = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
)
START_COLOUR = (40, 200, 60)
GOAL_COLOUR = (220, 30, 30)
PERSON_COLOUR = (150, 230, 150)
WALKER_COLOUR = (60, 170, 80)


def render_topdown(
    world: World,
    scale: float = 40.0,
    scans: np.ndarray | None = None,
    trajectories: Sequence[np.ndarray] | None = None,
    ray_stride: int = 4,
    show_frustum: bool = True,
) -> np.ndarray:
    """Draw the world as it is now.

    Args:
        world: the world to draw.
        scale: pixels per metre.
        scans: optional (R, beams) ranges (``world.scan_all()``) to draw as rays.
        trajectories: optional per-robot (T, 2) paths in metres.
        ray_stride: draw every ``ray_stride``-th beam.
        show_frustum: draw each robot's camera field of view.

    Returns:
        (H, W, 3) uint8 RGB image.
    """
    if scale <= 0:
        raise UserError(f"scale must be > 0 pixels per metre, got {scale}")
    x_min, y_min, x_max, y_max = world.spec.bounds
    margin = 0.3
    x_min, y_min, x_max, y_max = x_min - margin, y_min - margin, x_max + margin, y_max + margin
    width = max(1, round((x_max - x_min) * scale))
    height = max(1, round((y_max - y_min) * scale))
    image = Image.new("RGB", (width, height), (255, 255, 255))
    draw = ImageDraw.Draw(image, "RGBA")

    def px(x: float, y: float) -> tuple[float, float]:
        return ((x - x_min) * scale, (y_max - y) * scale)

    def disc(x: float, y: float, r: float, fill: tuple, outline: tuple | None = None) -> None:
        cx, cy = px(x, y)
        rr = r * scale
        draw.ellipse([cx - rr, cy - rr, cx + rr, cy + rr], fill=fill, outline=outline)

    for index, robot in enumerate(world.robots):
        colour = ROBOT_COLOURS[index % len(ROBOT_COLOURS)]
        if show_frustum and world.config.camera.enabled:
            cam = world.config.camera
            x, y, theta = robot.pose
            reach = min(cam.range_max, 4.0)
            left = theta + 0.5 * cam.hfov
            right = theta - 0.5 * cam.hfov
            points = [
                px(x, y),
                px(x + reach * math.cos(left), y + reach * math.sin(left)),
                px(x + reach * math.cos(right), y + reach * math.sin(right)),
            ]
            draw.polygon(points, fill=(255, 220, 60, 70), outline=(200, 160, 0, 160))
        if scans is not None:
            offsets = lidar.beam_offsets(world.config.lidar)
            ranges = np.asarray(scans[index], dtype=float)
            x, y, theta = robot.pose
            for beam in range(0, len(offsets), max(1, ray_stride)):
                r = ranges[beam]
                if not math.isfinite(r):
                    continue
                angle = theta + offsets[beam]
                draw.line(
                    [px(x, y), px(x + r * math.cos(angle), y + r * math.sin(angle))],
                    fill=(*colour, 60),
                    width=1,
                )

    for obstacle in world.obstacles:
        shade = int(np.clip(200 - 90 * obstacle.height, 0, 200))
        fill = tuple(int(0.5 * c + 0.5 * shade) for c in obstacle.color)
        outline = (255, 140, 0) if obstacle.distractor else (0, 0, 0)
        if obstacle.shape == "round":
            disc(*obstacle.center, obstacle.radius, fill, outline)
        else:
            draw.polygon([px(*c) for c in obstacle.corners()], fill=fill, outline=outline)

    line_width = max(2, round(0.06 * scale))
    for wall in world.walls:
        draw.line([px(*wall.start), px(*wall.end)], fill=(0, 0, 0), width=line_width)

    if trajectories is not None:
        for index, path in enumerate(trajectories):
            path = np.asarray(path, dtype=float)
            if len(path) >= 2:
                colour = ROBOT_COLOURS[index % len(ROBOT_COLOURS)]
                draw.line([px(x, y) for x, y in path], fill=colour, width=max(2, line_width // 2))

    for robot in world.robots:
        disc(*robot.start, 0.15, START_COLOUR)
        disc(*robot.goal, 0.15, GOAL_COLOUR)

    for person in world.people:
        fill = WALKER_COLOUR if person.behaviour == "walking" else PERSON_COLOUR
        x, y = person.position
        disc(x, y, person.radius, fill, (0, 90, 0))
        tip = (x + 1.6 * person.radius * math.cos(person.heading),
               y + 1.6 * person.radius * math.sin(person.heading))  # fmt: skip
        draw.line([px(x, y), px(*tip)], fill=(0, 90, 0), width=2)

    for index, robot in enumerate(world.robots):
        colour = ROBOT_COLOURS[index % len(ROBOT_COLOURS)]
        x, y, theta = robot.pose
        disc(x, y, robot.radius, robot.color, colour)
        tip = (x + robot.radius * math.cos(theta), y + robot.radius * math.sin(theta))
        draw.line([px(x, y), px(*tip)], fill=colour, width=3)
    return np.asarray(image)


def save_png(image: np.ndarray, path: str | Path) -> Path:
    """Write an (H, W, 3) uint8 image as PNG, creating the folder; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(path, optimize=True)
    return path


def save_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float = 10.0) -> Path:
    """Write (H, W, 3) uint8 frames as a looping GIF at ``fps`` frames per second."""
    if not frames:
        raise UserError("an animation needs at least one frame")
    if fps <= 0:
        raise UserError(f"fps must be > 0, got {fps}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [
        Image.fromarray(f).quantize(colors=128, method=Image.Quantize.MEDIANCUT) for f in frames
    ]
    images[0].save(
        path,
        save_all=True,
        append_images=images[1:],
        duration=round(1000.0 / fps),
        loop=0,
        optimize=True,
    )
    return path
