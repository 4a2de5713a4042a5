"""``seeknet sim``: run one episode headless and write a top-down PNG and an episode GIF.

The robots drive with the reactive go-to-goal controller (``sim_bridge.controllers``) until all
of them reach their goals or ``--steps`` run out::

    seeknet sim --scenario 5 --seed 3 --robots 2 --out out/sim
    seeknet sim --world config/worlds/bench_irsim.yaml --steps 200
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from seeknet_core.config import (
    errors_naming,
    from_dict,
    load_yaml,
    non_negative_int,
    positive_float,
)
from seeknet_core.errors import UserError
from sim_bridge.config import SimConfig
from sim_bridge.controllers import GoToGoal
from sim_bridge.topdown import render_topdown, save_gif, save_png
from sim_bridge.world import World
from sim_bridge.worldfile import load_world

MAX_SCALE = 200.0  # pixels per metre: a 30 m world as a 6000-pixel picture


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--scenario", type=int, default=1, help="scenario family 1..6 (default 1)")
    source.add_argument("--world", type=Path, help="world YAML file instead of a scenario")
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, help="scenario layout and sensor seed"
    )
    parser.add_argument("--robots", type=int, default=1, help="robots in a scenario (default 1)")
    parser.add_argument("--steps", type=int, default=400, help="at most this many steps")
    parser.add_argument("--config", type=Path, help="SimConfig YAML (dt, lidar, camera, crowd)")
    parser.add_argument("--out", type=Path, default=Path("out/sim"), help="output folder")
    parser.add_argument(
        "--scale", type=positive_float, default=30.0,
        help=f"picture pixels per metre (at most {MAX_SCALE:g})",
    )  # fmt: skip
    parser.add_argument("--gif-stride", type=int, default=2, help="one GIF frame every N steps")
    parser.add_argument("--no-gif", action="store_true", help="write the PNG only")


def run(args: argparse.Namespace) -> int:
    if args.steps < 1:
        raise UserError(f"--steps must be >= 1, got {args.steps}")
    if args.gif_stride < 1:
        raise UserError(f"--gif-stride must be >= 1, got {args.gif_stride}")
    if args.robots < 1:
        raise UserError(f"--robots must be >= 1, got {args.robots}")
    if args.scale > MAX_SCALE:  # a 30 m world at 1e6 px/m would not fit in memory
        raise UserError(
            f"--scale must be at most {MAX_SCALE:g} pixels per metre, got {args.scale}"
        )
    with errors_naming(args.config):
        config = from_dict(SimConfig, load_yaml(args.config)) if args.config else SimConfig()
    if args.world is not None:
        world = World.from_spec(load_world(args.world), config, seed=args.seed)
    else:
        world = World.from_scenario(args.scenario, args.seed, config, n_robots=args.robots)

    controller = GoToGoal()
    trajectories = [[robot.pose[:2].copy()] for robot in world.robots]
    frames = []
    collisions = 0
    started = time.perf_counter()
    for step in range(args.steps):
        scans = world.scan_all()
        if not args.no_gif and step % args.gif_stride == 0:
            frames.append(_frame(world, trajectories, scans, args.scale))
        events = world.step(controller(world, scans))
        collisions += len(events)
        for path, robot in zip(trajectories, world.robots, strict=True):
            path.append(robot.pose[:2].copy())
        if _all_arrived(world, controller.config.goal_tolerance):
            break
    elapsed = time.perf_counter() - started

    final = _frame(world, trajectories, world.scan_all(), args.scale)
    png = save_png(final, args.out / "topdown.png")
    written = [str(png)]
    if not args.no_gif:
        frames.append(final)
        written.append(str(save_gif(frames, args.out / "episode.gif", fps=1.0 / config.dt)))
    arrived = _arrived(world, controller.config.goal_tolerance)
    print(
        f"{world.spec.name}: {world.step_count} steps ({world.time:.1f} s simulated, "
        f"{elapsed:.2f} s wall), robots at goal {int(arrived.sum())}/{len(arrived)}, "
        f"collision events {collisions}"
    )
    print("wrote " + ", ".join(written))
    return 0


def _frame(
    world: World, trajectories: list[list[np.ndarray]], scans: np.ndarray, scale: float
) -> np.ndarray:
    return render_topdown(
        world, scale=scale, scans=scans, trajectories=[np.array(p) for p in trajectories]
    )


def _arrived(world: World, tolerance: float) -> np.ndarray:
    return np.array(
        [np.hypot(r.goal[0] - r.pose[0], r.goal[1] - r.pose[1]) < tolerance for r in world.robots]
    )


def _all_arrived(world: World, tolerance: float) -> bool:
    return bool(_arrived(world, tolerance).all())
