"""Camera render speed on the benchmark scene; prints one JSON line.

Scene (issue 2): a 12 m x 12 m room (4 walls), 6 obstacles of mixed shapes and heights (one a
distractor coat stand), 8 people (standing, in a conversation pair, walking mid-stride), 2
robots; the camera of robot 0 at 320x240, turning a little every frame.

    .venv/bin/python bench/camera_speed.py [--frames N] [--width W --height H]
        [--pitch RAD] [--noise-std SIGMA] [--picture docs/images/camera_masks.png]

``--picture`` also writes the first frame beside its instance labels and amodal masks.
"""

from __future__ import annotations

import argparse
import json
import time
from types import SimpleNamespace

import cv2
import numpy as np

from sim_bridge.camera import CameraFrame, render
from sim_bridge.config import CameraConfig
from sim_bridge.entities import Appearance, Obstacle, Person, Robot, Wall

# (x, y, heading, walking): placed so that robot 0 sees legs behind the low box, a person
# behind the tall shelf, a conversation pair overlapping, and people in the open.
PEOPLE = [
    (-1.0, 1.4, -2.0, False),
    (-0.5, -1.6, 1.9, False),  # conversation pair with the next one
    (0.1, -1.1, -1.2, False),
    (2.9, 1.8, 3.0, False),  # legs hidden by the low box at (2.0, 1.5)
    (4.6, -2.2, 2.8, False),  # behind the tall shelf at (3.5, -2.0)
    (1.5, 3.6, -0.3, True),
    (-2.5, -3.5, 0.7, True),
    (3.0, -4.5, 1.6, True),
]


def benchmark_scene(seed: int = 0) -> SimpleNamespace:
    """The benchmark world: room, obstacles, people and robots as plain entity records."""
    rng = np.random.default_rng(seed)
    corners = [(-6.0, -6.0), (6.0, -6.0), (6.0, 6.0), (-6.0, 6.0)]
    walls = [Wall(corners[k], corners[(k + 1) % 4]) for k in range(4)]
    obstacles = [
        Obstacle("square", (2.0, 1.5), (0.8, 0.8), 0.6, yaw=0.3, color=(150, 110, 70)),
        Obstacle("rectangle", (3.5, -2.0), (1.8, 0.5), 2.0, yaw=1.4, color=(120, 120, 130)),
        Obstacle("round", (-2.0, 2.5), (0.6, 0.6), 0.9, color=(90, 130, 90)),
        Obstacle("rectangle", (-3.0, -3.0), (1.2, 0.7), 0.75, yaw=0.8, color=(160, 140, 100)),
        Obstacle("round", (4.0, 3.5), (0.3, 0.3), 1.75, color=(40, 90, 170), distractor=True),
        Obstacle("square", (0.5, -4.0), (1.0, 1.0), 1.2, color=(100, 80, 60)),
    ]
    robots = [
        Robot(id=0, pose=np.array([-4.5, -0.3, 0.05])),
        Robot(id=1, pose=np.array([1.0, 0.6, np.pi])),
    ]
    people = []
    for index, (x, y, heading, walking) in enumerate(PEOPLE):
        look = Appearance(
            height=float(rng.uniform(1.55, 1.9)),
            shoulder_width=float(rng.uniform(0.38, 0.48)),
            shirt=tuple(int(c) for c in rng.integers(20, 235, 3)),
            trousers=tuple(int(c) for c in rng.integers(20, 120, 3)),
            arm_pose=0.5 if index == 2 else 0.0,  # gesturing in the conversation
        )
        people.append(
            Person(
                id=index,
                position=np.array([x, y]),
                heading=heading,
                appearance=look,
                behaviour="walking" if walking else "standing",
                walk_phase=float(rng.uniform(0, 2 * np.pi)) if walking else 0.0,
            )
        )
    return SimpleNamespace(walls=walls, obstacles=obstacles, people=people, robots=robots)


def masks_picture(frame: CameraFrame) -> np.ndarray:
    """(H, 3W, 3) RGB: the frame, its instance labels, its amodal masks (hidden parts light)."""
    height, width = frame.instance_labels.shape
    palette = np.array(
        [
            (230, 25, 75),
            (60, 180, 75),
            (255, 225, 25),
            (0, 130, 200),
            (245, 130, 48),
            (145, 30, 180),
            (70, 240, 240),
            (240, 50, 230),
        ],
        dtype=np.uint8,
    )
    labels = np.zeros((height, width, 3), dtype=np.uint8)
    amodal = np.zeros((height, width, 3), dtype=np.uint8)
    for pid, visible in frame.visible_masks.items():
        color = palette[pid % len(palette)]
        labels[visible] = color
        hidden = frame.amodal_masks[pid] & ~visible
        amodal[visible] = color
        amodal[hidden] = (0.45 * color + 0.55 * 255).astype(np.uint8)
    return np.concatenate([frame.rgb, labels, amodal], axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=400, help="frames to time")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--pitch", type=float, default=0.0, help="camera pitch, radians")
    parser.add_argument("--noise-std", type=float, default=0.0, help="pixel noise, 0-255")
    parser.add_argument("--picture", help="write the first frame and its masks to this PNG")
    args = parser.parse_args()
    cv2.setNumThreads(1)  # one core, as the target is stated
    world = benchmark_scene()
    config = CameraConfig(
        width=args.width, height=args.height, pitch=args.pitch, noise_std=args.noise_std
    )
    rng = np.random.default_rng(0)
    first = render(world, 0, config, rng)  # also warms the per-configuration tables
    if args.picture:
        cv2.imwrite(args.picture, cv2.cvtColor(masks_picture(first), cv2.COLOR_RGB2BGR))
    visible = 0
    start, start_cpu = time.perf_counter(), time.process_time()
    for frame in range(args.frames):
        # Turn the robot a little each frame so the view (and what is visible) changes.
        world.robots[0].pose[2] = 0.05 + 0.5 * np.sin(0.05 * frame)
        result = render(world, 0, config, rng)
        visible += int((result.people["visible_fraction"] > 0).sum())
    elapsed = time.perf_counter() - start
    cpu = time.process_time() - start_cpu
    print(
        json.dumps(
            {
                "renders_per_s": round(args.frames / elapsed, 1),
                "ms_per_render": round(1000.0 * elapsed / args.frames, 3),
                # CPU time of this process: less sensitive to other jobs on a shared machine.
                "renders_per_cpu_s": round(args.frames / cpu, 1),
                "width": args.width,
                "height": args.height,
                "pitch": args.pitch,
                "noise_std": args.noise_std,
                "frames": args.frames,
                "mean_visible_people": round(visible / args.frames, 2),
            }
        )
    )


if __name__ == "__main__":
    main()
