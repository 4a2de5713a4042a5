"""Simulator speed on the benchmark world, side by side with ir-sim when it is installed.

The world (config/worlds/bench_irsim.yaml, the scene of ../shared/bench/irsim_world.yaml): a
12 x 12 m room, 2 robots each with a 360-beam 360-degree 10 m LiDAR, 6 static obstacles of
mixed shapes, 8 walking people. One step = people motion + both robots' motion and collision
checks + both LiDAR scans, with robots driven like ir-sim's 'dash' behaviour (turn toward the
goal, full speed once facing it; a collision stops them, as ir-sim's 'stop' mode does);
``steps_per_s_cameras`` adds one
320x240 camera frame per robot per step. ir-sim (``pip install -r requirements-bench.txt``)
steps its own version of the world (RVO people, 'dash' robots, lidar) in the same process.

Prints one JSON line: steps_per_s, steps_per_s_cameras (wall clock), steps_per_cpu_s_cameras
(per CPU second of this process, robust to other load), irsim_steps_per_s, ratio_vs_irsim.

    .venv/bin/python bench/sim_speed.py [--rounds 10] [--steps 300] [--irsim-steps 30]

The two simulators run in alternating rounds (``--steps`` of ours, ``--irsim-steps`` of
ir-sim, ``--rounds`` times) so that load changes on a shared machine hit both alike.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim_bridge.config import CameraConfig, LidarConfig, SimConfig  # noqa: E402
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


def _dash(world: World) -> np.ndarray:
    """ir-sim's 'dash' behaviour: turn toward the goal, full speed once roughly facing it."""
    poses = np.array([r.pose for r in world.robots])
    goals = np.array([r.goal for r in world.robots])
    error = np.arctan2(goals[:, 1] - poses[:, 1], goals[:, 0] - poses[:, 0]) - poses[:, 2]
    error = np.arctan2(np.sin(error), np.cos(error))
    far = np.hypot(*(goals - poses[:, :2]).T) > 0.1
    v = np.where((np.abs(error) < 0.2) & far, 1.0, 0.0)
    return np.stack([v, np.clip(2.0 * error, -1.0, 1.0) * far], axis=1)


class _Ours:
    """This simulator on the benchmark world; ``run(n)`` returns the seconds n steps took."""

    def __init__(self, cameras: bool) -> None:
        self.world = _world()
        self.cameras = cameras

    def run(self, steps: int) -> tuple[float, float]:
        """Wall-clock and CPU seconds of ``steps`` steps."""
        world = self.world
        start, start_cpu = time.perf_counter(), time.process_time()
        for _ in range(steps):
            world.step(_dash(world))
            world.scan_all()
            if self.cameras:
                for index in range(len(world.robots)):
                    world.camera(index)
        return time.perf_counter() - start, time.process_time() - start_cpu


class _IrSim:
    """ir-sim on its version of the world; its prints go to stderr, not into the JSON line."""

    def __init__(self) -> None:
        with contextlib.redirect_stdout(sys.stderr):
            import irsim

            self.env = irsim.make(str(IRSIM_WORLD), display=False, disable_all_plot=True)

    def run(self, steps: int) -> float:
        with contextlib.redirect_stdout(sys.stderr):
            start = time.perf_counter()
            for _ in range(steps):
                self.env.step()
            return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=10, help="interleaved timing rounds")
    parser.add_argument("--steps", type=int, default=300, help="our steps per round")
    parser.add_argument("--irsim-steps", type=int, default=30, help="ir-sim steps per round")
    parser.add_argument(
        "--camera-steps", type=int, default=40, help="steps with cameras on, per round"
    )
    args = parser.parse_args()
    cv2.setNumThreads(1)  # one core, as the camera target is stated (bench/camera_speed.py)

    ours, with_cameras = _Ours(cameras=False), _Ours(cameras=True)
    irsim_sim, note = None, None
    try:
        irsim_sim = _IrSim() if IRSIM_WORLD.is_file() else None
        note = None if irsim_sim else f"{IRSIM_WORLD} not found"
    except ImportError:
        note = "ir-sim not installed (pip install -r requirements-bench.txt)"
    # Warm up (the camera's kernels compile or load from cache), then alternate short rounds
    # of each so that a change in machine load during the run affects all three alike; the
    # rates are total steps / total time.
    ours.run(20)
    with_cameras.run(10)
    if irsim_sim:
        irsim_sim.run(5)
    our_time = camera_time = camera_cpu = irsim_time = 0.0
    for _ in range(args.rounds):
        our_time += ours.run(args.steps)[0]
        wall, cpu = with_cameras.run(args.camera_steps)
        camera_time, camera_cpu = camera_time + wall, camera_cpu + cpu
        if irsim_sim:
            irsim_time += irsim_sim.run(args.irsim_steps)
    steps_per_s = args.rounds * args.steps / our_time
    result: dict[str, object] = {
        "steps_per_s": round(steps_per_s, 1),
        "steps_per_s_cameras": round(args.rounds * args.camera_steps / camera_time, 1),
        # The same per CPU second of this process: what one uncontended core would give.
        "steps_per_cpu_s_cameras": round(args.rounds * args.camera_steps / camera_cpu, 1),
    }
    if irsim_sim:
        irsim_rate = args.rounds * args.irsim_steps / irsim_time
        result["irsim_steps_per_s"] = round(irsim_rate, 1)
        result["ratio_vs_irsim"] = round(steps_per_s / irsim_rate, 1)
    else:
        result["irsim_steps_per_s"] = None
        result["ratio_vs_irsim"] = None
        result["irsim_note"] = note
    result["numpy"] = np.__version__
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
