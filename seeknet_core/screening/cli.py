"""``seeknet screening``: multi-robot screening of a crowd, fraction screened over time.

    seeknet screening --out results --seed 0        # 4 methods x 1 and 2 robots
    seeknet screening --quick --out /tmp/screening  # CI: one short episode per cell

Every (method, robot count) cell runs the same held-out worlds; robots share one screening
state and are assigned unscreened people by the policy package's Hungarian target assignment
(``docs/screening.md``). Writes ``screening.csv``, ``screening.md``, ``screening_curves.csv``,
``screening_over_time.png`` and ``screening_run.json`` (command, wall time, config) into
``--out``; ``seeknet eval --report`` puts them on the results page. As in ``seeknet eval``,
finished episodes are kept in ``--out``/``screening_cache/``, and ``--resume`` reruns only the
missing ones.
"""

from __future__ import annotations

import argparse
import json
import shlex
import time
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import Any

import yaml
from tqdm import tqdm

from seeknet_core.config import non_negative_int, to_dict
from seeknet_core.evaluation.cli import (
    cache_settings,
    config_from_args,
    model_digests,
    models_key,
    run_flags,
)
from seeknet_core.evaluation.harness import EvalConfig
from seeknet_core.evaluation.stats import Estimate
from seeknet_core.evaluation.tables import format_estimate
from seeknet_core.evaluation.workers import TaskCache
from seeknet_core.screening.experiment import (
    ScreeningEpisode,
    ScreeningExperimentConfig,
    experiment_tasks,
    run_episode,
    run_experiment,
    summary_rows,
    write_outputs,
)

# --quick: one episode per family and cell, ending at the last report time; family 5 and
# report times 1 and 3 s unless --config sets them.
QUICK = {"episodes_per_family": 1, "families": [5], "report_times": [1.0, 3.0]}
SCREENING_DT = 0.1  # seconds: the environment's native step (no sub-second horizons here)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default="", help="YAML of ScreeningExperimentConfig fields")
    parser.add_argument("--out", default="results", help="results folder (default: results)")
    parser.add_argument("--seed", type=non_negative_int, default=None, help="first episode seed")
    parser.add_argument("--episodes", type=int, default=None, help="episodes per family")
    parser.add_argument(
        "--quick", action="store_true",
        help="one episode per family, ending at the last report time; the --config file's "
        "families and report times, else 5 and 1, 3 s",
    )  # fmt: skip
    parser.add_argument(
        "--detector", choices=("network", "ground-truth"), default="network",
        help="who finds the people to screen: the perception network or the ground-truth "
        "view with the policy's confidence surrogate (faster)",
    )  # fmt: skip
    parser.add_argument("--perception", default="", help="segmenter checkpoint ('' = default)")
    parser.add_argument("--policy", default="", help="SeekNet policy checkpoint ('' = default)")
    parser.add_argument(
        "--workers", type=int, default=1, help="processes running episodes (same results)"
    )
    parser.add_argument(
        "--resume", action="store_true",
        help="reuse the episodes an interrupted run of the same config left in --out",
    )  # fmt: skip


def command_line(args: argparse.Namespace) -> str:
    """The ``seeknet screening`` command that reproduces this run."""
    parts = ["seeknet", "screening"]
    for flag, value in (("--config", args.config), ("--perception", args.perception),
                        ("--policy", args.policy)):  # fmt: skip
        if value:
            parts += [flag, value]
    parts += ["--out", args.out, "--detector", args.detector]
    return shlex.join(parts + run_flags(args))


def markdown(rows: list[dict], report_times: tuple[float, ...]) -> str:
    """The summary as a markdown table (percent, mean ± 95% CI half width)."""
    header = ["Method", "Robots", "n", *(f"screened at {t:g} s" for t in report_times),
              "Acc_C19 at the end"]  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = [row["method"], str(row["robots"]), str(row["episodes"])]
        for key in [f"screened_{t:g}s" for t in report_times] + ["acc_c19"]:
            estimate = Estimate(row[key], row[f"{key}_lo"], row[f"{key}_hi"], row["episodes"])
            cells.append(format_estimate(estimate.mean, estimate.lo, estimate.hi))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


class ScreeningWorker:
    """One process's episodes: ``(method, robots, family, seed) -> ScreeningEpisode``, models
    loaded once per process, one runner per (method, robots) cell."""

    def __init__(self, eval_config: EvalConfig, config: ScreeningExperimentConfig,
                 detector: str) -> None:  # fmt: skip
        from seeknet_core.evaluation.methods import Pipeline

        self.config = config
        self.detector = detector
        self.pipeline = Pipeline(eval_config, seed=config.seed)
        self.runners: dict[tuple[str, int], Any] = {}

    def __call__(self, task: tuple[str, int, int, int]) -> ScreeningEpisode:
        method, robots, family, seed = task
        if (method, robots) not in self.runners:
            self.runners[method, robots], _ = self.pipeline.runner(
                "SeekNet", method, screening=True, n_robots=robots, dt=SCREENING_DT,
                detector=self.detector, crowd_robots=max(self.config.robots),
            )  # fmt: skip
        runner = self.runners[method, robots]
        steps = round(self.config.duration / runner.env.world.config.dt)
        return run_episode(runner, method, robots, family, seed, steps)


def load_config(args: argparse.Namespace) -> ScreeningExperimentConfig:
    """The experiment of ``seeknet screening``'s command line."""
    config = config_from_args(ScreeningExperimentConfig, args, QUICK)
    return replace(config, duration=max(config.report_times)) if args.quick else config


def run(args: argparse.Namespace) -> int:
    config = load_config(args)
    out = Path(args.out)
    started = time.time()
    eval_config = EvalConfig(
        families=config.families, screening=config.screening, perception_passive=args.perception,
        perception_shortestpath=args.perception, perception_seeknet=args.perception,
        policy_checkpoint=args.policy,
    )  # fmt: skip
    make_worker = partial(ScreeningWorker, eval_config, config, args.detector)
    total = len(experiment_tasks(config))
    # Every cell detects with the SeekNet-path perception; only SeekNet runs the policy.
    digests = model_digests(eval_config, [("SeekNet", "SeekNet")])
    cache = TaskCache(
        out / "screening_cache",
        {"config": cache_settings(config, ("episodes_per_family", "seed")),
         "detector": args.detector},
        key=lambda task: (task, *models_key(digests, "SeekNet", task[0])),
    )  # fmt: skip
    if not args.resume:
        cache.clear()
    with tqdm(total=total, desc="seeknet screening", unit="episode") as progress:
        episodes = run_experiment(
            config, make_worker, args.workers, lambda _: progress.update(1), cache
        )
    write_outputs(out, episodes, config)
    rows = summary_rows(episodes, config.report_times)
    table = markdown(rows, config.report_times)
    (out / "screening.md").write_text(table + "\n")
    wall = time.time() - started
    (out / "screening_run.json").write_text(json.dumps({
        "command": command_line(args), "wall_time_s": round(wall, 1),
        "detector": args.detector, "dt": SCREENING_DT, "workers": args.workers,
        "resumed": cache.reused > 0, "reused_episodes": cache.reused, "config": to_dict(config),
    }, indent=2) + "\n")  # fmt: skip
    (out / "screening_config.yaml").write_text(yaml.safe_dump(to_dict(config), sort_keys=False))
    print(table)
    print(f"wrote {out}/screening.* in {wall:.0f} s")
    return 0
