"""Environment steps per second during PPO training of the policy (simulator + policy + reward).

``steps_per_s_surrogate``: PPO (stable-baselines3, the committed training settings of
config/policy_train.yaml: 8 worlds, 64x48 camera, 32x32 masks, surrogate confidence) for
``--steps`` robot transitions, rollouts and updates included. ``steps_per_s_network``: the same
with the real perception network on every full-size (320x240) camera frame
(``NetworkView``), for ``--network-steps`` transitions; null with a note when there is no
perception checkpoint. Both run in this one process with ``torch.set_num_threads(1)``; the
issue's target is >= 1000 steps/s with the surrogate on 2 cores.

Where the time goes: ``env_steps_per_s_surrogate`` steps the same training VecEnv alone
(random actions, no policy, no updates) for ``--env-steps`` transitions, and
``update_share`` = 1 - (env CPU per step) / (training CPU per step) is the share of the
training's CPU time spent outside the environments (policy forward passes, PPO updates).
Every rate is also given per CPU second of this process (``*_per_cpu_s_*``), which other jobs
on a shared machine slow down much less than the wall clock; ``load_average`` is the 1-minute
load at the start and the end.

Prints one JSON line: steps_per_s_surrogate, steps_per_s_network, the CPU-second rates, the
environment-only rate, update_share, load_average and the settings.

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
    RecognitionVecEnv,
    TrainConfig,
    build_model,
    load_surrogate,
    make_vec_env,
)


def ppo_rate(model, steps: int) -> tuple[float, float]:
    """Robot transitions per wall second and per CPU second of ``model.learn(steps)``."""
    wall, cpu = time.perf_counter(), time.process_time()
    model.learn(steps)
    return (
        model.num_timesteps / (time.perf_counter() - wall),
        model.num_timesteps / (time.process_time() - cpu),
    )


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
    torch.set_num_threads(1)
    load_start = os.getloadavg()[0]
    config = from_dict(TrainConfig, load_yaml(ROOT / "config" / "policy_train.yaml")["train"])
    config = dataclasses.replace(config, checkpoint_every=10**9)
    surrogate = load_surrogate(config.surrogate)
    env_wall, env_cpu = env_rate(make_vec_env(config, surrogate), args.env_steps, config.seed)
    model = build_model(config, make_vec_env(config, surrogate), None)
    surrogate_rate, surrogate_cpu = ppo_rate(model, args.steps)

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
        model = build_model(small, RecognitionVecEnv(worlds), None)
        network_rate, network_cpu = ppo_rate(model, args.network_steps)
    except UserError as exc:  # no perception checkpoint yet: say so instead of a number
        note = f"network rate not measured: {type(exc).__name__}: {exc}"

    print(
        json.dumps(
            {
                "steps_per_s_surrogate": round(surrogate_rate, 1),
                "steps_per_s_network": None if network_rate is None else round(network_rate, 1),
                "steps_per_cpu_s_surrogate": round(surrogate_cpu, 1),
                "steps_per_cpu_s_network": None if network_cpu is None else round(network_cpu, 1),
                "env_steps_per_s_surrogate": round(env_wall, 1),
                "env_steps_per_cpu_s_surrogate": round(env_cpu, 1),
                "update_share": round(1.0 - surrogate_cpu / env_cpu, 3),
                "load_average": [round(load_start, 2), round(os.getloadavg()[0], 2)],
                "surrogate_steps": args.steps,
                "network_steps": args.network_steps,
                "env_steps": args.env_steps,
                "n_worlds": config.n_worlds,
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
