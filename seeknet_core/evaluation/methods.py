"""The evaluation's moving paths and perception models, built from the other packages.

Nothing here re-implements a method: the testing paths are the policy package's controllers
(``seeknet_core.policy.baselines``, made by ``seeknet_core.policy.evaluate.make_controller``)
driven by its ``Runner`` in its ``EmbodiedRecognitionEnv``;
the perception is ``seeknet_core.perception.inference.Segmenter`` seen through the policy's
``NetworkView``; the tracker is ``seeknet_core.tracking.tracker.Tracker``; screening runs wrap
the view in a ``seeknet_core.screening.multi_robot.ScreeningView``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from seeknet_core.errors import UserError
from seeknet_core.evaluation.harness import EvalConfig
from seeknet_core.screening.multi_robot import ScreeningView

BASELINE_MASK_SIZE = 32  # pixels; the baselines never look at the masks


def _policy_modules():
    from seeknet_core.policy import baselines, env, network, targets, train

    return baselines, env, network, targets, train


class Pipeline:
    """Builds runners (environment + view + controller) for the cells of an evaluation.

    Segmenters and the policy are loaded once and shared by the runners.

    Args:
        config: the evaluation config (checkpoints, dt, camera, screening).
        seed: seeds the environments' episode streams and the screeners' noise.
    """

    def __init__(self, config: EvalConfig, seed: int = 0) -> None:
        self.config = config
        self.seed = seed
        self._segmenters: dict[str, Any] = {}
        self._policy: tuple[Any, Any] | None = None

    def segmenter(self, training: str) -> Any:
        """The perception model trained on ``training``'s views (cached per checkpoint)."""
        from seeknet_core.perception.inference import Segmenter
        from seeknet_core.perception.model import SegmenterConfig

        checkpoint = self.config.perception_checkpoint(training)
        if checkpoint not in self._segmenters:
            self._segmenters[checkpoint] = Segmenter(
                SegmenterConfig(checkpoint=checkpoint, score_threshold=self.config.score_floor)
            )
        return self._segmenters[checkpoint]

    def policy(self) -> tuple[Any, Any]:
        """The SeekNet policy and its ``PolicyConfig`` (loaded once)."""
        if self._policy is None:
            _, _, network, _, train = _policy_modules()
            path = Path(self.config.policy_checkpoint or train.DEFAULT_POLICY)
            policy, policy_config, _ = network.load_policy(path)
            self._policy = (policy, policy_config)
        return self._policy

    def tracker(self) -> Any:
        """A fresh tracker whose frame period is the evaluation step."""
        from seeknet_core.tracking.tracker import Tracker, TrackerConfig

        return Tracker(replace(TrackerConfig(), frame_period=self.config.dt))

    def _crowd_spec(self, holder: list[Any], n_robots: int, crowd_robots: int):
        """``seed -> WorldSpec``: the environment's current family drawn with ``crowd_robots``
        robots, of which the first ``n_robots`` are kept (``holder[0]`` is the environment)."""
        from sim_bridge.scenarios import build_scenario

        def make_spec(seed: int):
            family = holder[0].family if holder else self.config.families[0]
            spec = build_scenario(family, seed, n_robots=crowd_robots)
            spec.robots = spec.robots[:n_robots]
            return spec

        return make_spec

    def controller(self, testing: str, policy_config: Any) -> Any:
        """The policy package's controller of a testing path (``policy.evaluate``'s factory)."""
        from seeknet_core.policy.evaluate import make_controller

        _, _, _, _, train = _policy_modules()
        policy = self.policy()[0] if testing == "SeekNet" else None
        return make_controller(testing, policy, policy_config, train.load_surrogate(""))

    def runner(
        self,
        training: str,
        testing: str,
        screening: bool = False,
        n_robots: int = 1,
        dt: float | None = None,
        detector: str = "network",
        crowd_robots: int | None = None,
    ) -> tuple[Any, Any]:
        """A ``baselines.Runner`` for one cell and the ``NetworkView`` inside it.

        Args:
            training: whose views trained the perception model.
            testing: the moving path at test time.
            screening: wrap the view in a ``ScreeningView`` (targets: unscreened people).
            n_robots: robots sharing the world.
            dt: simulation step, seconds; default the evaluation's ``dt``.
            detector: ``network`` (the perception model) or ``ground-truth`` (the policy's
                ``GroundTruthView`` with its confidence surrogate; for fast screening runs).
            crowd_robots: draw every world as the scenario's ``crowd_robots``-robot layout
                and keep its first ``n_robots`` robots, so that runs with different robot
                counts screen the same crowd (the layout of a family depends on its robot
                count); None: the ``n_robots`` layout.

        Returns:
            ``(runner, network_view)``; ``network_view`` is None with ``ground-truth``.
        """
        baselines, env_module, network, targets, train = _policy_modules()
        # Only the SeekNet policy reads the mask history; the baselines use the default action
        # grid, and small masks keep the history cheap to fill for them.
        policy_config = (
            self.policy()[1] if testing == "SeekNet"
            else replace(network.PolicyConfig(), mask_size=BASELINE_MASK_SIZE)
        )  # fmt: skip
        threshold = (
            self.config.screening.threshold
            if screening
            else targets.TargetConfig().confidence_threshold
        )
        env_config = env_module.EnvConfig(
            families=tuple(self.config.families),
            n_robots=n_robots,
            max_steps=10**9,  # episodes are ended by the harness, never truncated
            camera_width=self.config.camera_width,
            camera_height=self.config.camera_height,
            policy=policy_config,
            targets=replace(targets.TargetConfig(), confidence_threshold=threshold),
            shield=self.config.shield,
        )
        if detector == "network":
            network_view = env_module.NetworkView(self.segmenter(training))
            view: Any = network_view
        elif detector == "ground-truth":
            network_view = None
            view = env_module.GroundTruthView(train.load_surrogate(""))
        else:
            raise UserError(f"unknown detector {detector!r}: network or ground-truth")
        make_spec = None
        if crowd_robots is not None:
            if crowd_robots < n_robots:
                raise UserError(f"crowd_robots {crowd_robots} < n_robots {n_robots}")
            holder: list[Any] = []
            make_spec = self._crowd_spec(holder, n_robots, crowd_robots)
        env = env_module.EmbodiedRecognitionEnv(
            env_config, view, seed=self.seed, make_spec=make_spec
        )
        if crowd_robots is not None:
            holder.append(env)
        env.world.config = replace(env.world.config, dt=dt or self.config.dt)
        if screening:
            env.view = ScreeningView(
                view, env.world, self.config.screening, np.random.default_rng(self.seed)
            )
        return baselines.Runner(env, self.controller(testing, policy_config)), network_view
