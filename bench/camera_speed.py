"""Camera render speed on the benchmark scene; prints one JSON line.

Scene (issue 2): a 12 m x 12 m room (4 walls), 6 obstacles of mixed shapes and heights (one a
distractor), 8 people (some walking, mid-stride), 2 robots; the camera of robot 0 at 320x240.

    .venv/bin/python bench/camera_speed.py [--frames N] [--width W --height H]
"""

from __future__ import annotations

import argparse
import json
import time
from types import SimpleNamespace

import cv2
import numpy as np

from sim_bridge.camera import render
from sim_bridge.config import CameraConfig
from sim_bridge.entities import Appearance, Obstacle, Person, Robot, Wall


def benchmark_scene(seed: int = 0) -> SimpleNamespace:
    """The benchmark world: room, obstacles, people and robots as plain entity records."""
    rng = np.random.default_rng(seed)
    corners = [(-6.0, -6.0), (6.0, -6.0), (6.0, 6.0), (-6.0, 6.0)]
    walls = [Wall(corners[k], corners[(k + 1) % 4]) for k in range(4)]
    obstacles = [
        Obstacle("square", (2.0, 1.5), (0.8, 0.8), 0.6, yaw=0.3, color=(150, 110, 70)),
        Obstacle("rectangle", (3.5, -2.0), (1.8, 0.5), 2.0, yaw=-0.2, color=(120, 120, 130)),
        Obstacle("round", (-2.0, 2.5), (0.6, 0.6), 0.9, color=(90, 130, 90)),
        Obstacle("rectangle", (-3.0, -3.0), (1.2, 0.7), 0.75, yaw=0.8, color=(160, 140, 100)),
        Obstacle("round", (4.0, 3.5), (0.3, 0.3), 1.75, color=(40, 90, 170), distractor=True),
        Obstacle("square", (0.5, -4.0), (1.0, 1.0), 1.2, color=(100, 80, 60)),
    ]
    people = []
    for index in range(8):
        angle = 2.0 * np.pi * index / 8 + 0.2
        radius = rng.uniform(2.0, 5.0)
        look = Appearance(
            height=float(rng.uniform(1.55, 1.9)),
            shoulder_width=float(rng.uniform(0.38, 0.48)),
            shirt=tuple(int(c) for c in rng.integers(20, 235, 3)),
            trousers=tuple(int(c) for c in rng.integers(20, 120, 3)),
        )
        people.append(
            Person(
                id=index,
                position=np.array([radius * np.cos(angle), radius * np.sin(angle)]),
                heading=float(rng.uniform(-np.pi, np.pi)),
                appearance=look,
                behaviour="walking" if index % 2 else "standing",
                walk_phase=float(rng.uniform(0, 2 * np.pi)) if index % 2 else 0.0,
            )
        )
    robots = [
        Robot(id=0, pose=np.array([-4.5, -0.5, 0.1])),
        Robot(id=1, pose=np.array([1.0, 0.3, np.pi])),
    ]
    return SimpleNamespace(walls=walls, obstacles=obstacles, people=people, robots=robots)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=400, help="frames to time")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    args = parser.parse_args()
    cv2.setNumThreads(1)  # one core, as the target is stated
    world = benchmark_scene()
    config = CameraConfig(width=args.width, height=args.height)
    rng = np.random.default_rng(0)
    render(world, 0, config, rng)  # warm the per-config tables
    visible = 0
    start, start_cpu = time.perf_counter(), time.process_time()
    for frame in range(args.frames):
        # Turn the robot a little each frame so the view (and what is visible) changes.
        world.robots[0].pose[2] = 0.1 + 0.6 * np.sin(0.05 * frame)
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
                "frames": args.frames,
                "mean_visible_people": round(visible / args.frames, 2),
            }
        )
    )


if __name__ == "__main__":
    main()
