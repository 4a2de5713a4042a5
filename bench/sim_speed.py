"""Simulator speed on the benchmark world, side by side with ir-sim when it is installed.

The world (config/worlds/bench_irsim.yaml, the scene of ../shared/bench/irsim_world.yaml): a
12 x 12 m room, 2 robots each with a 360-beam 360-degree 10 m LiDAR, 6 static obstacles of
mixed shapes, 8 walking people. One step = people motion + both robots' motion and collision
checks + both LiDAR scans + the go-to-goal controller; ``steps_per_s_cameras`` adds one
320x240 camera frame per robot per step. ir-sim (``pip install -r requirements-bench.txt``)
steps its own version of the world (RVO people, 'dash' robots, lidar) in the same process.

Prints one JSON line: steps_per_s, steps_per_s_cameras, irsim_steps_per_s, ratio_vs_irsim.

    .venv/bin/python bench/sim_speed.py [--steps 3000] [--camera-steps 200] [--irsim-steps 300]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim_bridge.config import CameraConfig, LidarConfig, SimConfig  # noqa: E402
from sim_bridge.controllers import go_to_goal_actions  # noqa: E402
from sim_bridge.world import World  # noqa: E402
from sim_bridge.worldfile import load_world  # noqa: E402

WORLD = ROOT / "config" / "worlds" / "bench_irsim.yaml"
IRSIM_WORLD = ROOT.parent / "shared" / "bench" / "irsim_world.yaml"


def _world() -> World:
    config = SimConfig(
        dt=0.1,
        lidar=LidarConfig(beams=360, fov=2 * math.pi, range_min=0.0, range_max=10.0),
        camera=CameraConfig(width=320, height=240),
    )
    return World.from_spec(load_world(WORLD), config, seed=0)


def _rate(world: World, steps: int, cameras: bool) -> float:
    def one_step() -> None:
        world.step(go_to_goal_actions(world))
        world.scan_all()
        if cameras:
            for index in range(len(world.robots)):
                world.camera(index)

    for _ in range(min(20, steps)):  # warm caches, imports and the renderer
        one_step()
    start = time.perf_counter()
    for _ in range(steps):
        one_step()
    return steps / (time.perf_counter() - start)


def _irsim_rate(steps: int) -> tuple[float | None, str | None]:
    try:
        import irsim
    except ImportError:
        return None, "ir-sim not installed (pip install -r requirements-bench.txt)"
    if not IRSIM_WORLD.is_file():
        return None, f"{IRSIM_WORLD} not found"
    env = irsim.make(str(IRSIM_WORLD), display=False, disable_all_plot=True)
    for _ in range(5):
        env.step()
    start = time.perf_counter()
    for _ in range(steps):
        env.step()
    rate = steps / (time.perf_counter() - start)
    env.end(0) if hasattr(env, "end") else None
    return rate, None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="timed steps, cameras off")
    parser.add_argument("--camera-steps", type=int, default=200, help="timed steps, cameras on")
    parser.add_argument("--irsim-steps", type=int, default=300, help="timed ir-sim steps")
    args = parser.parse_args()

    result: dict[str, object] = {"steps_per_s": round(_rate(_world(), args.steps, False), 1)}
    try:
        import sim_bridge.camera  # noqa: F401

        result["steps_per_s_cameras"] = round(_rate(_world(), args.camera_steps, True), 1)
    except ImportError as exc:
        result["steps_per_s_cameras"] = None
        result["cameras_note"] = f"camera renderer unavailable: {exc}"
    irsim_rate, note = _irsim_rate(args.irsim_steps)
    result["irsim_steps_per_s"] = None if irsim_rate is None else round(irsim_rate, 1)
    result["ratio_vs_irsim"] = (
        None if irsim_rate is None else round(float(result["steps_per_s"]) / irsim_rate, 1)
    )
    if note:
        result["irsim_note"] = note
    result["numpy"] = np.__version__
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
