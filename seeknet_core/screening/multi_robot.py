"""Multi-robot screening: robots share one crowd's screening, each person screened once.

The policy package's environment (``seeknet_core.policy.env.EmbodiedRecognitionEnv``) already
turns every robot's camera frame into a per-person confidence through a *view model*, makes the
people in view with confidence below lambda candidate targets and assigns them to robots with
the Hungarian method (``seeknet_core.policy.targets.assign_targets``), never one person to two
robots. :class:`ScreeningView` is a view model that wraps a detection view (the perception
network's, or the ground-truth one) and reports, instead of the detection confidence, the
person's *screening* confidence from one :class:`~seeknet_core.screening.ensemble.ScreeningState`
shared by all robots of the episode. So:

- every robot's frames add evidence to the same per-person state (late fusion over robots as
  well as over frames and screeners);
- a person stops being a candidate for every robot once screened (confidence > lambda): each
  person is pursued until screened once, by whichever robot was assigned them;
- only people the detection view found are screened (the paper "still use[s] an amodal human
  detection pipeline to detect and target human symptom screening").
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from seeknet_core.config import help_field
from seeknet_core.screening.ensemble import (
    ScreeningConfig,
    ScreeningState,
    frame_views,
    marker_truth,
)


@dataclass(frozen=True)
class ScreeningViewConfig:
    """How detections gate screening."""

    detection_threshold: float = help_field(
        0.5, "a person counts as detected when the detection view's confidence is at least this"
    )

    def __post_init__(self) -> None:
        if not 0.0 <= self.detection_threshold <= 1.0:
            raise ValueError(
                f"detection_threshold must be in [0, 1], got {self.detection_threshold}"
            )


class ScreeningView:
    """A view model (``policy.env.ViewModel``) reporting screening confidence, shared by robots.

    Args:
        detection_view: the wrapped view model: a callable ``frame -> PersonView`` whose
            ``confidence`` is the detection confidence (``policy.env.NetworkView`` or
            ``GroundTruthView``).
        world: the ``sim_bridge.world.World`` the frames come from (read for the people's
            headings and markers; a new episode, seen as a new ``world.spec``, starts a new
            screening state).
        config: the screener ensemble and lambda.
        rng: the screeners' noise.
        view_config: detection gating.
    """

    def __init__(
        self,
        detection_view: Any,
        world: Any,
        config: ScreeningConfig,
        rng: np.random.Generator,
        view_config: ScreeningViewConfig | None = None,
    ) -> None:
        self.detection_view = detection_view
        self.world = world
        self.config = config
        self.rng = rng
        self.view_config = view_config or ScreeningViewConfig()
        self._spec: Any = None
        self.state: ScreeningState | None = None

    def _ensure_state(self) -> ScreeningState:
        if self.state is None or self._spec is not self.world.spec:
            people = self.world.people
            self.state = ScreeningState(
                self.config, np.array([p.id for p in people], np.uint32), marker_truth(people)
            )
            self._spec = self.world.spec
        return self.state

    def __call__(self, frame: Any) -> Any:
        """Screen the people the detection view found, return its view with screening confidence.

        Returns:
            A ``PersonView`` of the same type as the detection view's, with ``confidence`` the
            shared screening confidence of each detected person and 0 for the others (so
            undetected people are not targets: they are not in view as far as the robot knows).
        """
        base = self.detection_view(frame)
        state = self._ensure_state()
        detected = np.asarray(base.in_view, bool) & (
            np.asarray(base.confidence, float) >= self.view_config.detection_threshold
        )
        state.observe_frame(frame_views(self.config, frame, self.world.people), self.rng, detected)
        confidence = np.where(detected, state.confidence(), 0.0)
        return replace(base, confidence=confidence, in_view=detected)
