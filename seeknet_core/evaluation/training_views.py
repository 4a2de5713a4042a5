"""The paper's "Training" column: perception data seen along a moving path, and its models.

Table I crosses the path whose views trained the perception model (Passive: the robot stands at
its start; ShortestPath: it drives the shortest path to its goal; SeekNet: it runs the policy)
with the path it moves along at test time. This module renders a training set along one path,
on the training families 1-4, in the perception package's synthetic dataset format (same
appearance, lighting and noise randomisation as ``seeknet make-perception-data``; only the
robot's motion differs), and trains one model per path with the same command and budget:

    seeknet eval --prepare-perception --paths Passive ShortestPath --frames 3000 \\
        --time-budget 1800 --seed 0

writes ``data/perception_views/<path>/`` (not committed) and
``checkpoints/perception_<path>.pt`` with their cards, one training at a time.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from seeknet_core.config import help_field, to_dict
from seeknet_core.errors import UserError

VIEW_PATHS = ("Passive", "ShortestPath", "SeekNet")


@dataclass(frozen=True)
class PathViewsConfig:
    """One training set of views along a path."""

    path: str = help_field("ShortestPath", "the robot's motion: Passive, ShortestPath or SeekNet")
    families: tuple[int, ...] = help_field((1, 2, 3, 4), "training scenario families")
    frames: int = help_field(3000, "frames to write")
    frames_per_episode: int = help_field(6, "frames per world (as make-perception-data)")
    steps_between_frames: int = help_field(4, "0.1 s steps between two frames")
    lighting_range: tuple[float, float] = help_field((0.6, 1.3), "camera brightness range")
    noise_levels: tuple[float, ...] = help_field((0.0, 2.0, 5.0), "camera pixel noise levels")
    shard_size: int = help_field(250, "frames per shard file")

    def __post_init__(self) -> None:
        if self.path not in VIEW_PATHS:
            raise ValueError(f"path must be one of {VIEW_PATHS}, got {self.path!r}")
        if not self.families or any(f not in range(1, 5) for f in self.families):
            raise ValueError(f"families must be training families 1..4, got {self.families}")
        if min(self.frames, self.frames_per_episode, self.steps_between_frames) < 1:
            raise ValueError("frames, frames_per_episode and steps_between_frames must be >= 1")


class _LastFrame:
    """A view model that keeps the frame it was given (for writing) and delegates."""

    def __init__(self, view: Any) -> None:
        self.view = view
        self.frame: Any = None

    def __call__(self, frame: Any) -> Any:
        self.frame = frame
        return self.view(frame)


def render_path_frames(
    config: PathViewsConfig, seed: int, policy: tuple[Any, Any] | None = None
) -> Iterator[tuple[Any, int, int, int]]:
    """Yield ``(CameraFrame, family, episode_seed, step)`` along ``config.path``.

    Episode ``e`` draws family ``families[e % n]`` with scenario seed ``seed * 100003 + e``
    (the seeds ``make-perception-data`` uses), randomised appearance, lighting and noise; the
    robot is driven by the policy package's controller of the path (``policy``: the SeekNet
    policy and its config, needed for the SeekNet path).
    """
    from seeknet_core.perception.datasets.synthetic import _randomise_people
    from seeknet_core.policy import baselines
    from seeknet_core.policy.env import EmbodiedRecognitionEnv, EnvConfig, GroundTruthView
    from seeknet_core.policy.network import PolicyConfig
    from seeknet_core.policy.train import load_surrogate

    policy_config = policy[1] if policy is not None else PolicyConfig()
    if config.path == "Passive":
        controller: Any = baselines.Passive()
    elif config.path == "ShortestPath":
        controller = baselines.ShortestPath()
    elif policy is None:
        raise UserError("the SeekNet path needs the policy checkpoint")
    else:
        controller = baselines.LearnedPolicy(*policy)
    view = _LastFrame(GroundTruthView(load_surrogate("")))
    env_config = EnvConfig(families=tuple(config.families), camera_width=320, camera_height=240,
                           policy=policy_config, max_steps=10**9)  # fmt: skip
    env = EmbodiedRecognitionEnv(env_config, view, seed=seed)
    runner = baselines.Runner(env, controller)
    rng = np.random.default_rng(seed)
    produced, episode = 0, 0
    base_camera = env.world.config.camera
    while produced < config.frames:
        family = config.families[episode % len(config.families)]
        episode_seed = seed * 100003 + episode
        episode += 1
        low, high = config.lighting_range
        camera = replace(
            base_camera,
            lighting=round(float(rng.uniform(low, high)), 1),
            noise_std=float(rng.choice(config.noise_levels)),
        )
        env.world.config = replace(env.world.config, camera=camera)
        obs = runner.reset(episode_seed, family)
        _randomise_people(env.world.people, rng)
        for _ in range(config.frames_per_episode):
            for _ in range(config.steps_between_frames):
                obs, *_ = env.step(runner.act(obs))
            yield view.frame, family, episode_seed, env.world.step_count
            produced += 1
            if produced >= config.frames:
                return


def write_path_views(
    config: PathViewsConfig,
    out_dir: Path,
    seed: int,
    command: str,
    policy: tuple[Any, Any] | None = None,
    progress: Callable[[int], None] | None = None,
) -> dict:
    """Render :func:`render_path_frames` into ``out_dir`` in the synthetic dataset format.

    Returns:
        The ``meta.json`` contents.

    Raises:
        UserError: if ``out_dir`` already holds a dataset.
    """
    from seeknet_core.perception.datasets import synthetic

    if (out_dir / "meta.json").exists():
        raise UserError(f"{out_dir}: already holds a dataset (meta.json); choose another folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    shards: list[str] = []
    buffer: list[tuple[Any, int, int, int]] = []
    shape = None
    for item in render_path_frames(config, seed, policy):
        buffer.append(item)
        shape = item[0].rgb.shape
        if progress is not None:
            progress(1)
        if len(buffer) == config.shard_size:
            shards.append(f"shard_{len(shards):05d}.npz")
            synthetic._write_shard(out_dir / shards[-1], buffer)
            buffer = []
    if buffer:
        shards.append(f"shard_{len(shards):05d}.npz")
        synthetic._write_shard(out_dir / shards[-1], buffer)
    meta = {
        "format": synthetic.FORMAT,
        "version": synthetic.VERSION,
        "families": list(config.families),
        "frames": config.frames,
        "seed": seed,
        "image_size": [shape[1], shape[0]] if shape else None,
        "generator": {"views_along": config.path, **to_dict(config)},
        "shards": shards,
        "command": command,
    }
    (out_dir / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    return meta


def training_commands(
    paths: tuple[str, ...], data_root: Path, checkpoint_root: Path, time_budget: float,
    seed: int, train_config: str,
) -> list[list[str]]:  # fmt: skip
    """The ``seeknet train-perception`` argument lists, one per path, with the same budget."""
    if time_budget <= 0 or not math.isfinite(time_budget):
        raise UserError(f"--time-budget must be > 0 seconds, got {time_budget}")
    return [
        ["train-perception", "--config", train_config, "--data", str(data_root / path),
         "--out", str(checkpoint_root / f"perception_{path.lower()}.pt"),
         "--time-budget", f"{time_budget:g}", "--seed", str(seed)]
        for path in paths
    ]  # fmt: skip
