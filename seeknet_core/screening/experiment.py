"""The multi-robot screening experiment: fraction of the crowd screened over time, per method.

For each method (Passive, ShortestPath, the greedy next-best-view planner, SeekNet) and robot
count (1, 2), episodes on the held-out families run in the policy environment with a
:class:`~seeknet_core.screening.multi_robot.ScreeningView`; every step records the fraction of
the crowd screened with confidence > lambda and Acc_C19 so far. Outputs (``write_outputs``):

- ``screening.csv``: per method and robot count, the fraction screened at a few times and
  Acc_C19 at the end, each with a 95% CI over episodes;
- ``screening_curves.csv``: the fraction screened at every step (mean, lo, hi);
- ``screening_over_time.png``: those curves with CI bands;
- ``screening_trajectories.png``: one episode per method with the most robots: each robot's
  path (robot 1 blue, robot 2 orange) and viewpoints labelled with the mean screening
  confidence of the people that robot detects there.
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from seeknet_core.config import help_field
from seeknet_core.evaluation.harness import reseed_screening
from seeknet_core.evaluation.plots import plot_curves, plot_trajectories
from seeknet_core.evaluation.stats import PERCENT, mean_ci, mean_ci_curve
from seeknet_core.evaluation.workers import TaskCache, run_tasks
from seeknet_core.screening.ensemble import ScreeningConfig

METHODS = ("Passive", "ShortestPath", "Greedy", "SeekNet")


@dataclass(frozen=True)
class ScreeningExperimentConfig:
    """Which runs to make and how long."""

    methods: tuple[str, ...] = help_field(METHODS, "testing paths to compare")
    robots: tuple[int, ...] = help_field((1, 2), "robot counts to compare")
    families: tuple[int, ...] = help_field((5, 6), "scenario families (held out)")
    episodes_per_family: int = help_field(10, "episodes per family and (method, robots) cell")
    seed: int = help_field(0, "episode e of a family uses scenario seed seed + e")
    duration: float = help_field(30.0, "seconds per episode")
    report_times: tuple[float, ...] = help_field(
        (5.0, 10.0, 20.0, 30.0), "times at which screening.csv reports the fraction, seconds"
    )
    screening: ScreeningConfig = help_field(ScreeningConfig(), "screeners, fusion and lambda")

    def __post_init__(self) -> None:
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown:
            raise ValueError(f"methods: unknown {unknown}; choose from {list(METHODS)}")
        if not self.methods or not self.robots or self.episodes_per_family < 1:
            raise ValueError("need at least one method, one robot count and one episode")
        if any(r < 1 for r in self.robots):
            raise ValueError(f"robots must be >= 1, got {self.robots}")
        if not self.families or any(f not in range(1, 7) for f in self.families):
            raise ValueError(f"families must be scenario families 1..6, got {self.families}")
        if self.duration <= 0.0 or any(t > self.duration for t in self.report_times):
            raise ValueError("duration must be > 0 and cover every report time")
        if not self.report_times or min(self.report_times) <= 0.0:
            raise ValueError(f"report_times must be positive seconds, got {self.report_times}")


@dataclass
class ScreeningEpisode:
    """One episode's record: the fraction screened and Acc_C19 after every step."""

    method: str
    robots: int
    family: int
    seed: int
    times: np.ndarray  # (T,) seconds
    screened: np.ndarray  # (T,) fraction of the crowd
    acc_c19: np.ndarray  # (T,)
    people: int
    trajectories: np.ndarray  # (T, R, 2) robot positions, metres
    view_confidence: np.ndarray  # (T, R) mean screening confidence of the people each robot
    # detects (NaN: nobody detected)


def _robot_records(env: Any) -> tuple[np.ndarray, np.ndarray]:
    positions = np.array([robot.pose[:2] for robot in env.world.robots], float)
    confidence = np.array([
        float(np.mean(view.confidence[view.in_view])) if np.any(view.in_view) else np.nan
        for view in env.views
    ])  # fmt: skip
    return positions, confidence


def run_episode(runner: Any, method: str, robots: int, family: int, seed: int,
                steps: int) -> ScreeningEpisode:  # fmt: skip
    """Run one episode with ``runner`` and record the screening state after every step (the
    screeners' noise reseeded from ``(family, seed)``, so the episode depends only on itself)."""
    reseed_screening(runner.env, family, seed)
    obs = runner.reset(seed, family)
    env = runner.env
    dt = env.world.config.dt
    times, screened, accuracy, positions, confidences = [], [], [], [], []

    def record(time: float) -> None:
        state = env.view.state
        times.append(time)
        screened.append(float(state.screened().mean()) if len(state.person_ids) else np.nan)
        accuracy.append(state.acc_c19())
        position, confidence = _robot_records(env)
        positions.append(position)
        confidences.append(confidence)

    record(0.0)
    for k in range(steps):
        obs, *_ = env.step(runner.act(obs))
        record((k + 1) * dt)
    return ScreeningEpisode(
        method, robots, family, seed, np.array(times), np.array(screened), np.array(accuracy),
        len(env.view.state.person_ids), np.array(positions), np.array(confidences),
    )  # fmt: skip


def experiment_tasks(config: ScreeningExperimentConfig) -> list[tuple[str, int, int, int]]:
    """``(method, robots, family, seed)`` of every episode, cell by cell; the same worlds in
    every cell."""
    return [
        (method, robots, family, config.seed + e)
        for method in config.methods for robots in config.robots for family in config.families
        for e in range(config.episodes_per_family)
    ]  # fmt: skip


def run_experiment(
    config: ScreeningExperimentConfig,
    make_worker: Callable[[], Callable[[tuple[str, int, int, int]], ScreeningEpisode]],
    workers: int = 1,
    progress: Callable[[Any], None] | None = None,
    cache: TaskCache | None = None,
) -> list[ScreeningEpisode]:
    """Every episode of ``config`` (:func:`experiment_tasks`) over ``workers`` processes.

    Args:
        config: the runs.
        make_worker: picklable factory of the per-process callable
            ``(method, robots, family, seed) -> ScreeningEpisode`` (``seeknet screening``'s
            ``ScreeningWorker``).
        workers: processes (``seeknet_core.evaluation.workers.run_tasks``).
        progress: called with each task as it finishes.
        cache: finished episodes (reused, not rerun) and where new ones are kept.

    Returns:
        The episodes in task order, the same for any ``workers``.
    """
    return run_tasks(experiment_tasks(config), make_worker, workers, progress, cache)


def _label(method: str, robots: int) -> str:
    return f"{method}, {robots} robot{'s' if robots > 1 else ''}"


def summary_rows(
    episodes: Sequence[ScreeningEpisode], report_times: Sequence[float]
) -> list[dict[str, Any]]:
    """Per (method, robots): fraction screened at ``report_times`` and final Acc_C19, percent."""
    groups: dict[tuple[str, int], list[ScreeningEpisode]] = {}
    for episode in episodes:
        groups.setdefault((episode.method, episode.robots), []).append(episode)
    rows = []
    for (method, robots), members in groups.items():
        row: dict[str, Any] = {"method": method, "robots": robots, "episodes": len(members)}
        for t in report_times:
            values = [100.0 * m.screened[int(np.argmin(np.abs(m.times - t)))] for m in members]
            estimate = mean_ci(np.array(values), bounds=PERCENT)
            key = f"screened_{t:g}s"
            row[key], row[f"{key}_lo"], row[f"{key}_hi"] = estimate.mean, estimate.lo, estimate.hi
        estimate = mean_ci(np.array([100.0 * m.acc_c19[-1] for m in members]), bounds=PERCENT)
        row["acc_c19"], row["acc_c19_lo"], row["acc_c19_hi"] = (
            estimate.mean, estimate.lo, estimate.hi,
        )  # fmt: skip
        rows.append(row)
    return rows


def curve_rows(episodes: Sequence[ScreeningEpisode]) -> list[dict[str, Any]]:
    """``{label, time, mean, lo, hi}`` rows of the percent screened, per (method, robots)."""
    groups: dict[tuple[str, int], list[ScreeningEpisode]] = {}
    for episode in episodes:
        groups.setdefault((episode.method, episode.robots), []).append(episode)
    rows = []
    for (method, robots), members in groups.items():
        length = min(len(m.times) for m in members)
        values = np.stack([100.0 * m.screened[:length] for m in members])
        for t, estimate in zip(
            members[0].times[:length], mean_ci_curve(values, bounds=PERCENT), strict=True
        ):
            rows.append({"label": _label(method, robots), "time": float(t),
                         "mean": estimate.mean, "lo": estimate.lo, "hi": estimate.hi})  # fmt: skip
    return rows


def _write(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        for row in rows:
            writer.writerow(
                {k: (f"{v:.3f}" if isinstance(v, float) else v) for k, v in row.items()}
            )


def trajectory_runs(
    episodes: Sequence[ScreeningEpisode], layout_robots: int, viewpoints: int = 6
) -> list[dict[str, Any]]:
    """For ``plots.plot_trajectories``: the first episode of each method with the most robots,
    ``viewpoints`` evenly spaced viewpoints per robot with its view's screening confidence."""
    most = max(e.robots for e in episodes)
    chosen: dict[str, ScreeningEpisode] = {}
    for episode in episodes:
        if episode.robots == most:
            chosen.setdefault(episode.method, episode)
    runs = []
    for method, episode in chosen.items():
        index = np.linspace(0, len(episode.times) - 1, viewpoints).round().astype(int)
        runs.append({
            "label": f"{_label(method, most)} (family {episode.family}, seed {episode.seed})",
            "family": episode.family, "seed": episode.seed, "layout_robots": layout_robots,
            "trajectories": [episode.trajectories[:, r] for r in range(most)],
            "viewpoints": [episode.trajectories[index, r] for r in range(most)],
            "confidences": [episode.view_confidence[index, r] for r in range(most)],
        })  # fmt: skip
    return runs


def write_outputs(
    out_dir: Path, episodes: Sequence[ScreeningEpisode], config: ScreeningExperimentConfig
) -> list[Path]:
    """Write ``screening.csv``, ``screening_curves.csv`` and ``screening_over_time.png``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    summary, curves = summary_rows(episodes, config.report_times), curve_rows(episodes)
    _write(out_dir / "screening.csv", summary)
    _write(out_dir / "screening_curves.csv", curves)
    plot_curves(
        out_dir / "screening_over_time.png",
        curves,
        f"People screened with confidence > lambda = {config.screening.threshold:g}",
        "screened (% of the crowd)",
        marks=config.report_times,
    )
    plot_trajectories(
        out_dir / "screening_trajectories.png", trajectory_runs(episodes, max(config.robots)),
        columns=2,
    )  # fmt: skip
    names = ("screening.csv", "screening_curves.csv", "screening_over_time.png",
             "screening_trajectories.png")  # fmt: skip
    return [out_dir / name for name in names]
