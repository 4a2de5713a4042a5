"""The paper's "Training" column: perception data seen along a moving path, and its models.

Table I crosses the path whose views trained the perception model (Passive: the robot stands at
its start; ShortestPath: it drives the shortest path to its goal; SeekNet: it runs the policy)
with the path it moves along at test time. This module renders a training set along one path,
on the training families 1-4, in the perception package's synthetic dataset format (same
appearance, lighting and noise randomisation as ``seeknet make-perception-data``; only the
robot's motion differs), and trains one model per path with the same command and budget:

    seeknet eval --prepare-perception --paths Passive ShortestPath --frames 4000 \\
        --train-steps 2500 --seed 1

writes ``data/perception_views/<path>/`` (not committed) and
``results/perception/perception_<path>.pt`` with their cards (``EvalConfig``'s defaults), the
trainings in parallel, one thread each.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from seeknet_core.config import help_field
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


class PathMotion:
    """The synthetic generator's ``motion`` (``synthetic.RobotMotion``): the robot driven along
    ``path`` by the policy package's controller of that path, in its environment at its 0.1 s
    step (``policy``: the SeekNet policy and its config, needed for the SeekNet path).
    """

    def __init__(self, path: str, families: tuple[int, ...], seed: int,
                 policy: tuple[Any, Any] | None = None) -> None:  # fmt: skip
        from seeknet_core.policy import baselines
        from seeknet_core.policy.env import EmbodiedRecognitionEnv, EnvConfig, GroundTruthView
        from seeknet_core.policy.evaluate import make_controller
        from seeknet_core.policy.network import PolicyConfig
        from seeknet_core.policy.train import load_surrogate

        if path not in VIEW_PATHS:
            raise UserError(f"path must be one of {VIEW_PATHS}, got {path!r}")
        if path == "SeekNet" and policy is None:
            raise UserError("the SeekNet path needs the policy checkpoint")
        network, policy_config = policy if policy is not None else (None, PolicyConfig())
        controller = make_controller(path, network, policy_config, surrogate=None)
        self.path = path
        self.view = _LastFrame(GroundTruthView(load_surrogate("")))
        env_config = EnvConfig(families=tuple(families), camera_width=320, camera_height=240,
                               policy=policy_config, max_steps=10**9)  # fmt: skip
        self.env = EmbodiedRecognitionEnv(env_config, self.view, seed=seed)
        self.runner = baselines.Runner(self.env, controller)
        self.obs: dict[str, np.ndarray] = {}

    def start(self, family: int, episode_seed: int, camera: Any) -> Any:
        size = self.env.world.config.camera
        camera = replace(camera, width=size.width, height=size.height)
        self.env.world.config = replace(self.env.world.config, camera=camera)
        self.obs = self.runner.reset(episode_seed, family)
        return self.env.world

    def advance(self, world: Any, steps: int, rng: np.random.Generator) -> Any:
        for _ in range(steps):
            self.obs, *_ = self.env.step(self.runner.act(self.obs))
        return self.view.frame

    def describe(self) -> dict:
        return {"name": "path", "path": self.path, "dt": self.env.world.config.dt}


def synthetic_config(config: PathViewsConfig) -> Any:
    """The synthetic generator's settings for ``config`` (its aiming fields are unused)."""
    from seeknet_core.perception.datasets.synthetic import SyntheticConfig

    return SyntheticConfig(
        families=tuple(config.families), frames=config.frames,
        frames_per_episode=config.frames_per_episode,
        steps_between_frames=config.steps_between_frames,
        lighting_range=tuple(config.lighting_range), noise_levels=tuple(config.noise_levels),
        shard_size=config.shard_size,
    )  # fmt: skip


def write_path_views(
    config: PathViewsConfig,
    out_dir: Path,
    seed: int,
    command: str,
    policy: tuple[Any, Any] | None = None,
    progress: Callable[[int], None] | None = None,
) -> dict:
    """Write a training set of views along ``config.path`` into ``out_dir``.

    The synthetic generator (``seeknet_core.perception.datasets.synthetic.generate``) with the
    same appearance, lighting and noise randomisation and episode seeds as
    ``seeknet make-perception-data``, and :class:`PathMotion` as its motion.

    Returns:
        The ``meta.json`` contents (``motion`` names the path).

    Raises:
        UserError: if ``out_dir`` already holds a dataset.
    """
    from seeknet_core.perception.datasets import synthetic

    motion = PathMotion(config.path, tuple(config.families), seed, policy)
    return synthetic.generate(synthetic_config(config), out_dir, seed, command, progress, motion)


def training_commands(
    paths: tuple[str, ...], data_root: Path, checkpoint_root: Path, steps: int, seed: int,
    train_config: str,
) -> list[list[str]]:  # fmt: skip
    """The ``seeknet train-perception`` argument lists, one per path: the same config, seed,
    number of optimiser steps and one thread for every path (a step budget, not wall time, so a
    loaded machine changes when a model finishes, not what it is); ``--resume`` where the
    path's training state (``<checkpoint>.train.pt``) exists."""
    if steps < 1:
        raise UserError(f"--train-steps must be >= 1, got {steps}")
    commands = []
    for path in paths:
        out = checkpoint_root / f"perception_{path.lower()}.pt"
        command = ["train-perception", "--config", train_config, "--data", str(data_root / path),
                   "--out", str(out), "--max-steps", str(steps), "--seed", str(seed),
                   "--threads", "1"]  # fmt: skip
        if out.with_suffix(".train.pt").is_file():
            command.append("--resume")
        commands.append(command)
    return commands
