"""Environment steps per second during PPO training of the policy (simulator + policy + reward).

``steps_per_s_surrogate``: PPO (stable-baselines3, the committed training settings of
config/policy_train.yaml: 8 worlds stepped by ``env_processes`` processes, ``threads`` torch
threads for the update, 64x48 camera, 32x32 masks, surrogate confidence) for ``--steps`` robot
transitions, rollouts and updates included. ``steps_per_s_surrogate_serial`` is the same with
one process and one thread, measured in the same run, so that their ratio shows what the
second core buys on a shared machine. ``steps_per_s_network``: one process, with the real
perception network on every full-size (320x240) camera frame (``NetworkView``), for
``--network-steps`` transitions; null with a note when there is no perception checkpoint. The
issue's target is >= 1000 steps/s with the surrogate on 2 cores.

Where the time goes: ``env_steps_per_s_surrogate`` steps the same training env alone (random
actions, no policy, no updates, one process) for ``--env-steps`` transitions, and
``update_share`` = 1 - (env CPU per step) / (serial training CPU per step) is the share of the
training's CPU time spent outside the environments (policy forward passes, PPO updates).
Every rate is also given per CPU second (``*_per_cpu_s_*``; this process plus its env
workers), which other jobs on a shared machine slow down much less than the wall clock;
``load_average`` is the 1-minute load at the start and the end.

Prints one JSON line: steps_per_s_surrogate, steps_per_s_surrogate_serial,
steps_per_s_network, the CPU-second rates, the environment-only rate, update_share,
load_average and the settings.

    .venv/bin/python bench/policy_train_speed.py [--steps 4096] [--network-steps 256]
        [--env-steps 2048]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from seeknet_core.config import from_dict, load_yaml  # noqa: E402
from seeknet_core.errors import UserError  # noqa: E402
from seeknet_core.policy.env import EmbodiedRecognitionEnv, NetworkView  # noqa: E402
from seeknet_core.policy.train import (  # noqa: E402
    TrainConfig,
    build_model,
    load_surrogate,
    make_vec_env,
    split_rollouts,
)
from seeknet_core.policy.vec_env import ProcessVecEnv, RecognitionVecEnv  # noqa: E402

CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pids: list[int]) -> float:
    """CPU seconds of this process plus those of ``pids`` (Linux /proc), so far."""
    total = time.process_time()
    for pid in pids:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        total += (int(fields[11]) + int(fields[12])) / CLOCK_TICKS  # utime, stime
    return total


def ppo_rate(model, steps: int, config: TrainConfig) -> tuple[float, float]:
    """Robot transitions per wall second and per CPU second of ``model.learn(steps)``.

    With ``config.env_processes > 1`` the model's env is split over that many processes
    first; ``config.threads`` torch threads run the update (as ``seeknet train-policy``).
    """
    callbacks = split_rollouts(model, config)
    env = model.get_env()
    pids = env.worker_pids if isinstance(env, ProcessVecEnv) else []
    torch.set_num_threads(config.threads)
    wall, cpu = time.perf_counter(), cpu_seconds(pids)
    model.learn(steps, callback=callbacks)
    rates = (
        model.num_timesteps / (time.perf_counter() - wall),
        model.num_timesteps / (cpu_seconds(pids) - cpu),
    )
    env.close()
    return rates


def env_rate(env: RecognitionVecEnv, steps: int, seed: int) -> tuple[float, float]:
    """Transitions per wall and CPU second of ``env`` stepped alone with random actions."""
    rng = np.random.default_rng(seed)
    n, space = env.num_envs, env.action_space
    rounds = max(1, steps // n)
    if isinstance(space, gym.spaces.Discrete):
        batches = rng.integers(space.n, size=(rounds + 1, n))
    else:
        batches = rng.uniform(space.low, space.high, size=(rounds + 1, n, *space.shape))
    env.reset()
    env.step(batches[0])  # warm-up: compiled kernels loaded, first allocations
    wall, cpu = time.perf_counter(), time.process_time()
    for batch in batches[1:]:
        env.step(batch)
    return rounds * n / (time.perf_counter() - wall), rounds * n / (time.process_time() - cpu)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4096)
    parser.add_argument("--network-steps", type=int, default=256)
    parser.add_argument("--env-steps", type=int, default=2048)
    args = parser.parse_args()
    load_start = os.getloadavg()[0]
    config = from_dict(TrainConfig, load_yaml(ROOT / "config" / "policy_train.yaml")["train"])
    config = dataclasses.replace(config, checkpoint_every=10**9)
    serial = dataclasses.replace(config, env_processes=1, threads=1)
    surrogate = load_surrogate(config.surrogate)
    torch.set_num_threads(1)
    env_wall, env_cpu = env_rate(make_vec_env(config, surrogate), args.env_steps, config.seed)
    rates = {
        name: ppo_rate(build_model(c, make_vec_env(c, surrogate), None), args.steps, c)
        for name, c in (("committed", config), ("serial", serial))
    }
    surrogate_rate, surrogate_cpu = rates["committed"]

    network_rate = network_cpu = None
    note = ""
    try:
        from seeknet_core.perception.inference import Segmenter
        from seeknet_core.perception.model import SegmenterConfig

        segmenter = Segmenter(SegmenterConfig(score_threshold=0.1))
        env_config = dataclasses.replace(config.env, camera_width=320, camera_height=240)
        worlds = [
            EmbodiedRecognitionEnv(env_config, NetworkView(segmenter), seed=k) for k in range(2)
        ]
        small = dataclasses.replace(
            config,
            n_steps=max(8, args.network_steps // 2),
            batch_size=min(config.batch_size, args.network_steps),
        )
        small = dataclasses.replace(small, env_processes=1, threads=1)
        model = build_model(small, RecognitionVecEnv(worlds), None)
        network_rate, network_cpu = ppo_rate(model, args.network_steps, small)
    except UserError as exc:  # no perception checkpoint yet: say so instead of a number
        note = f"network rate not measured: {type(exc).__name__}: {exc}"

    print(
        json.dumps(
            {
                "steps_per_s_surrogate": round(surrogate_rate, 1),
                "steps_per_s_surrogate_serial": round(rates["serial"][0], 1),
                "steps_per_s_network": None if network_rate is None else round(network_rate, 1),
                "steps_per_cpu_s_surrogate": round(surrogate_cpu, 1),
                "steps_per_cpu_s_surrogate_serial": round(rates["serial"][1], 1),
                "steps_per_cpu_s_network": None if network_cpu is None else round(network_cpu, 1),
                "env_steps_per_s_surrogate": round(env_wall, 1),
                "env_steps_per_cpu_s_surrogate": round(env_cpu, 1),
                "update_share": round(1.0 - rates["serial"][1] / env_cpu, 3),
                "load_average": [round(load_start, 2), round(os.getloadavg()[0], 2)],
                "surrogate_steps": args.steps,
                "network_steps": args.network_steps,
                "env_steps": args.env_steps,
                "n_worlds": config.n_worlds,
                "env_processes": config.env_processes,
                "threads": config.threads,
                "mask_size": config.env.policy.mask_size,
                "camera": [config.env.camera_width, config.env.camera_height],
                "surrogate": surrogate.source,
                "cpus": os.cpu_count(),
                "note": note,
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
