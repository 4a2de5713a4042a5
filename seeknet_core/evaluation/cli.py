"""``seeknet eval``: Table I and Table II on the held-out families, one command, one seed.

    seeknet eval --out results --seed 0                 # the full run (config in results/)
    seeknet eval --quick --out /tmp/eval                # CI: a few episodes, checks the pipeline
    seeknet eval --report --out results                 # regenerate docs/results.md only
    seeknet eval --prepare-perception --frames 4000 --train-steps 2500 --seed 1  # Training column

Writes into ``--out``: ``config.yaml`` (the EvalConfig used), ``run.json`` (command, wall time,
seeds, machine, git revision, notes), ``episodes.csv`` (one row per episode), ``table1.csv`` /
``table1.md``, ``table2.csv`` / ``table2.md`` (one row per training/testing pair, 95% CIs),
``accuracy_curves.csv`` and the PNGs ``accuracy_over_time.png``, ``trajectories.png`` and
``scenarios.png``; then regenerates ``docs/results.md`` from them.

Each finished episode is also kept in ``--out``/``episode_cache/`` (not committed): after an
interruption, the same command with ``--resume`` runs only the episodes that are missing, and
a resumed run may add cells or seeds; episodes are reused only under the same settings and
model files. A run without ``--resume`` empties the cache first.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import shlex
import subprocess
import sys
import time
from collections.abc import Sequence
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import yaml
from tqdm import tqdm

from seeknet_core.config import errors_naming, from_dict, load_yaml, non_negative_int, to_dict
from seeknet_core.errors import UserError
from seeknet_core.evaluation.harness import EpisodeResult, EvalConfig, run_episode
from seeknet_core.evaluation.plots import plot_curves, plot_scenario_gallery, plot_trajectories
from seeknet_core.evaluation.report import update_readme, write_report
from seeknet_core.evaluation.stats import PERCENT, mean_ci_curve
from seeknet_core.evaluation.tables import (
    aggregate,
    markdown_table,
    metric_columns,
    write_csv,
)
from seeknet_core.evaluation.training_views import (
    VIEW_PATHS,
    PathViewsConfig,
    training_commands,
    write_path_views,
)
from seeknet_core.evaluation.workers import TaskCache, file_digest, run_tasks

REPO = Path(__file__).resolve().parents[2]
DEFAULT_TRAIN_CONFIG = REPO / "seeknet_core" / "checkpoints" / "segmenter.train.yaml"
# --quick: one episode per family and cell; family 5 and horizons up to 1 s unless --config
# sets them.
T = TypeVar("T")

QUICK = {"families": [5], "episodes_per_family": 1, "horizons": [0.08, 0.16, 0.32, 1.0]}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default="", help="YAML of EvalConfig fields")
    parser.add_argument("--out", default="results", help="results folder (default: results)")
    parser.add_argument("--seed", type=non_negative_int, default=None, help="first episode seed")
    parser.add_argument("--episodes", type=int, default=None, help="episodes per family")
    parser.add_argument("--quick", action="store_true", help="a few episodes: pipeline check")
    parser.add_argument("--report", action="store_true", help="only regenerate docs/results.md")
    parser.add_argument(
        "--workers", type=int, default=1, help="processes running episodes (same results)"
    )
    parser.add_argument(
        "--resume", action="store_true",
        help="reuse the episodes an interrupted run of the same config left in --out",
    )  # fmt: skip
    parser.add_argument(
        "--docs", default=str(REPO / "docs" / "results.md"), help="results page to write"
    )
    parser.add_argument("--no-docs", action="store_true", help="do not write the results page")
    parser.add_argument(
        "--readme", default="",
        help="also regenerate this README's results section (between its results markers)",
    )  # fmt: skip
    prepare = parser.add_argument_group(
        "--prepare-perception: the Training column's models (one training set per path)"
    )
    prepare.add_argument(
        "--prepare-perception", action="store_true",
        help="render a training set along each of --paths and train one model per set",
    )  # fmt: skip
    prepare.add_argument("--paths", nargs="+", default=["Passive", "ShortestPath"],
                         choices=VIEW_PATHS, help="training paths")  # fmt: skip
    prepare.add_argument("--frames", type=int, default=3000, help="frames per training set")
    prepare.add_argument("--train-steps", type=int, default=2500,
                         help="optimiser steps per model (the same for every path)")  # fmt: skip
    prepare.add_argument("--data-root", default="data/perception_views",
                         help="where the training sets go (not committed)")  # fmt: skip
    prepare.add_argument("--checkpoint-root", default="results/perception",
                         help="where perception_<path>.pt go (eval's default)")  # fmt: skip
    prepare.add_argument(
        "--train-config", default=str(DEFAULT_TRAIN_CONFIG),
        help="TrainConfig YAML shared by every model (the packaged default's)",
    )  # fmt: skip


def config_from_args(cls: type[T], args: argparse.Namespace, quick: dict[str, Any]) -> T:
    """``cls`` from ``--config`` with ``--quick``, ``--seed`` and ``--episodes`` applied: the
    shared command line of ``seeknet eval`` and ``seeknet screening``.

    ``--quick`` shortens what the config file sets, never replaces it: ``quick``'s episode
    count always applies, its other fields only where the file does not set them.
    """
    data = load_yaml(args.config) if args.config else {}
    if args.quick:
        data = {**quick, **data, "episodes_per_family": quick["episodes_per_family"]}
    if args.seed is not None:
        data["seed"] = args.seed
    if args.episodes is not None:
        data["episodes_per_family"] = args.episodes
    with errors_naming(args.config):
        return from_dict(cls, data)


def load_config(args: argparse.Namespace) -> EvalConfig:
    """The EvalConfig of ``seeknet eval``'s command line."""
    return config_from_args(EvalConfig, args, QUICK)


def command_line(args: argparse.Namespace) -> str:
    """The ``seeknet eval`` command that reproduces this run (from the parsed options)."""
    parts = ["seeknet", "eval"]
    if args.config:
        parts += ["--config", args.config]
    parts += ["--out", args.out]
    return shlex.join(parts + run_flags(args))


def run_flags(args: argparse.Namespace) -> list[str]:
    """The episode-run options ``seeknet eval`` and ``seeknet screening`` share, as given."""
    parts = []
    if args.seed is not None:
        parts += ["--seed", str(args.seed)]
    if args.episodes is not None:
        parts += ["--episodes", str(args.episodes)]
    if args.quick:
        parts.append("--quick")
    if args.workers != 1:
        parts += ["--workers", str(args.workers)]
    if args.resume:
        parts.append("--resume")
    return parts


def git_revision() -> str:
    """The HEAD commit, "-dirty" if tracked files differ from it ('unknown' outside git)."""
    try:
        out = subprocess.run(
            ["git", "-C", str(REPO), "describe", "--always", "--dirty", "--abbrev=7"],
            capture_output=True, text=True, check=True, timeout=10,
        )  # fmt: skip
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


class EpisodeWorker:
    """One process's episodes: ``(training, testing, family, seed) -> EpisodeResult``.

    Models are loaded once per process and runners built once per cell; every episode reseeds
    what it draws from (``run_episode``), so its result depends only on its task.
    """

    def __init__(self, config: EvalConfig, screening: bool) -> None:
        from seeknet_core.evaluation.methods import Pipeline

        self.config = config
        self.screening = screening
        self.pipeline = Pipeline(config, seed=config.seed)
        self.runners: dict[tuple[str, str], tuple[Any, Any]] = {}

    def __call__(self, task: tuple[str, str, int, int]) -> EpisodeResult:
        training, testing, family, seed = task
        if (training, testing) not in self.runners:
            self.runners[training, testing] = self.pipeline.runner(
                training, testing, screening=self.screening
            )
        runner, view = self.runners[training, testing]
        return run_episode(runner, view, training, testing, family, seed, self.config,
                           self.pipeline.tracker())  # fmt: skip


def run_cells(
    config: EvalConfig,
    cells: Sequence[tuple[str, str]],
    screening: bool,
    workers: int = 1,
    progress: tqdm | None = None,
    cache: TaskCache | None = None,
) -> list[EpisodeResult]:
    """Every episode of every cell (the same worlds for every cell), cell by cell, over
    ``workers`` processes; the same results in the same order for any ``workers``. Episodes
    found in ``cache`` are not rerun; new ones are added to it."""
    tasks = [
        (training, testing, family, seed) for training, testing in cells
        for family, seed in config.episode_seeds()
    ]  # fmt: skip

    def tick(task: tuple[str, str, int, int]) -> None:
        if progress is not None:
            progress.set_postfix_str("{}/{} f{} s{}".format(*task))
            progress.update(1)

    return run_tasks(tasks, partial(EpisodeWorker, config, screening), workers, tick, cache)


def model_files(config: EvalConfig, cells: Sequence[tuple[str, str]]) -> dict[str, str]:
    """The perception checkpoint of each training path in ``cells`` and the policy's."""
    from seeknet_core.perception.inference import default_checkpoint
    from seeknet_core.policy.train import DEFAULT_POLICY

    files = {
        training: config.perception_checkpoint(training) or str(default_checkpoint())
        for training in dict.fromkeys(t for t, _ in cells)
    }
    files["policy"] = config.policy_checkpoint or str(DEFAULT_POLICY)
    return files


def model_digests(config: EvalConfig, cells: Sequence[tuple[str, str]]) -> dict[str, str]:
    """:func:`model_files` by their sha256 (what a cached episode's key holds)."""
    return {name: file_digest(path) for name, path in model_files(config, cells).items()}


def models_key(digests: dict[str, str], training: str, testing: str) -> tuple[str, str]:
    """What an episode of ``(training, testing)`` depends on besides the config: its
    perception checkpoint, and only when SeekNet moves the robot, the policy and the settings
    of its recovery (``policy.baselines.RecoveryConfig``)."""
    if testing != "SeekNet":
        return digests[training], ""
    from seeknet_core.policy.baselines import RecoveryConfig

    recovery = json.dumps(to_dict(RecoveryConfig()), sort_keys=True)
    return digests[training], f"{digests['policy']} recovery {recovery}"


def cache_settings(config: Any, per_task: Sequence[str]) -> dict[str, Any]:
    """``config`` as a dict without the fields that only say which tasks run (those are in
    the tasks), so a resumed run may add cells or seeds."""
    return {name: value for name, value in to_dict(config).items() if name not in per_task}


def episode_caches(
    out: Path, config: EvalConfig, cells: Sequence[tuple[str, str]], resume: bool
) -> dict[bool, TaskCache]:
    """The episode caches of Table I (``False``) and Table II (``True``, screening) under
    ``out/episode_cache``; emptied first unless ``resume``.

    An episode depends on the config (less the cell list, episode count and first seed: cells
    and seeds can be added to a resumed run), its training path's perception checkpoint and,
    when it tests SeekNet, the policy (both by digest, in the episode's key: retraining the
    policy reruns only the SeekNet cells)."""
    digests = model_digests(config, cells)
    settings = cache_settings(
        config, ("table1_cells", "table2_cells", "episodes_per_family", "seed")
    )

    def key(task: tuple[str, str, int, int]) -> tuple:
        return task, *models_key(digests, task[0], task[1])

    caches = {
        screening: TaskCache(
            out / "episode_cache", {"config": settings, "screening": screening}, key=key
        )
        for screening in (False, True)
    }
    if not resume:
        caches[False].clear()
    return caches


def curve_rows(results: Sequence[EpisodeResult]) -> list[dict[str, Any]]:
    """``{label, time, mean, lo, hi}`` of the accuracy curve (percent) per cell."""
    groups: dict[str, list[EpisodeResult]] = {}
    for result in results:
        groups.setdefault(f"{result.training}/{result.testing}", []).append(result)
    rows = []
    for label, members in groups.items():
        values = 100.0 * np.stack([m.accuracy for m in members])
        for t, estimate in zip(
            members[0].times, mean_ci_curve(values, bounds=PERCENT), strict=True
        ):
            rows.append({"label": label, "time": float(t), "mean": estimate.mean,
                         "lo": estimate.lo, "hi": estimate.hi})  # fmt: skip
    return rows


def _write_rows(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: f"{v:.4f}" if isinstance(v, float) else v for k, v in row.items()})


def trajectory_runs(results: Sequence[EpisodeResult], config: EvalConfig) -> list[dict]:
    """One episode per testing path for ``trajectories.png``: family ``trajectory_family``,
    the first seed, perception trained on ShortestPath views where that cell exists; a
    viewpoint every second of movement."""
    family = config.trajectory_family
    family = family if family in config.families else config.families[0]
    chosen: dict[str, EpisodeResult] = {}
    for result in results:
        if result.family != family or result.seed != config.seed:
            continue
        if result.testing not in chosen or result.training == "ShortestPath":
            chosen[result.testing] = result
    runs = []
    for testing, result in chosen.items():
        every = round(1.0 / config.dt)
        index = list(range(0, len(result.trajectory), every))
        runs.append({
            "label": f"{result.training}/{testing} (family {result.family}, seed {result.seed})",
            "family": result.family, "seed": result.seed, "trajectories": [result.trajectory],
            "viewpoints": [result.trajectory[index]],
            "confidences": [result.target_confidence[index]],
        })  # fmt: skip
    return runs


def perception_models(config: EvalConfig, cells: Sequence[tuple[str, str]]) -> list[dict]:
    """What each training path's perception checkpoint is, read from its card: where its
    training data came from and its budget (for ``run.json`` and the results page)."""
    from seeknet_core.perception.inference import card_path, default_checkpoint

    models = []
    for training in dict.fromkeys(t for t, _ in cells):
        checkpoint = config.perception_checkpoint(training) or str(default_checkpoint())
        card_file = card_path(checkpoint)
        card = json.loads(card_file.read_text()) if card_file.is_file() else {}
        trained = card.get("training", {})
        data = trained.get("data_meta") or {}
        models.append({
            "training": training,
            "checkpoint": os.path.relpath(checkpoint, REPO),
            "steps": trained.get("steps"),
            "train_wall_time_s": trained.get("wall_time_s"),
            "frames": data.get("frames"),
            "data_command": data.get("command"),
        })  # fmt: skip
    return models


def notes(config: EvalConfig, cells: Sequence[tuple[str, str]]) -> list[str]:
    """Honest remarks about this run that the results page must show."""
    out = []
    used: dict[str, list[str]] = {}
    for training in sorted({t for t, _ in cells}):
        used.setdefault(config.perception_checkpoint(training) or "(packaged default)", []).append(
            training
        )
    for checkpoint, trainings in used.items():
        if len(trainings) > 1:
            out.append(
                f"Training paths {', '.join(trainings)} all used the same perception checkpoint "
                f"{checkpoint}: in this run the Training column does not change the perception "
                "model, only the label."
            )
    if ("SeekNet", "SeekNet") not in cells:
        out.append(
            "The paper's SeekNet/SeekNet row (perception trained on views along the SeekNet "
            "policy's path) was not run: no perception model was trained on SeekNet views "
            "(`seeknet eval --prepare-perception --paths SeekNet` makes one)."
            + (" Default/SeekNet is the deployed system: the packaged perception and policy."
               if ("Default", "SeekNet") in cells else "")
        )  # fmt: skip
    return out


def prepare_perception(args: argparse.Namespace) -> int:
    """Render the training set of each path (unless already there), then train one model per
    set, all at once, each a ``seeknet train-perception`` child on one thread (its output in
    ``<checkpoint>.out``); a rerun resumes unfinished trainings."""
    seed = 0 if args.seed is None else args.seed
    data_root, checkpoint_root = Path(args.data_root), Path(args.checkpoint_root)
    policy = None
    if "SeekNet" in args.paths:
        from seeknet_core.evaluation.methods import Pipeline

        policy = Pipeline(load_config(args)).policy()
    for path in args.paths:
        if (data_root / path / "meta.json").is_file():
            print(f"{data_root / path}: already rendered", flush=True)
            continue
        config = PathViewsConfig(path=path, frames=args.frames)
        command = (f"seeknet eval --prepare-perception --paths {path} --frames {args.frames} "
                   f"--seed {seed}")  # fmt: skip
        with tqdm(total=config.frames, desc=f"views along {path}", unit="frame") as bar:
            write_path_views(config, data_root / path, seed, command, policy, bar.update)
    checkpoint_root.mkdir(parents=True, exist_ok=True)
    commands = training_commands(tuple(args.paths), data_root, checkpoint_root,
                                 args.train_steps, seed, args.train_config)  # fmt: skip
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    children = []
    for command in commands:
        log = Path(command[command.index("--out") + 1]).with_suffix(".out")
        print(f"seeknet {shlex.join(command)}  > {log}", flush=True)
        with log.open("a") as handle:
            child = [sys.executable, "-m", "seeknet_ros.cli", *command]
            children.append(
                (log, subprocess.Popen(child, stdout=handle, stderr=subprocess.STDOUT, env=env))
            )
    failed = [
        f"{path} (exit {code}, see {log})"
        for path, (log, child) in zip(args.paths, children, strict=True)
        if (code := child.wait())
    ]
    if failed:
        raise UserError(f"training failed for {', '.join(failed)}")
    return 0


def write_pages(out: Path, args: argparse.Namespace) -> None:
    """The results page, and the README's results section when ``--readme`` names one."""
    docs = write_report(out, Path(args.docs))
    print(f"wrote {docs}")
    if args.readme:
        print(f"wrote {update_readme(Path(args.readme), out, docs)}")


def run(args: argparse.Namespace) -> int:
    if args.prepare_perception:
        return prepare_perception(args)
    out = Path(args.out)
    if args.report:
        if args.no_docs:
            raise UserError("--report writes the results page (--docs); --no-docs contradicts it")
        write_pages(out, args)
        return 0
    config = load_config(args)
    command = command_line(args)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(yaml.safe_dump(to_dict(config), sort_keys=False))
    started = time.time()
    cells1, cells2 = list(config.table1_cells), list(config.table2_cells)
    total = (len(cells1) + len(cells2)) * len(config.episode_seeds())
    caches = episode_caches(out, config, cells1 + cells2, args.resume)
    with tqdm(total=total, desc="seeknet eval", unit="episode") as progress:
        table1 = run_cells(config, cells1, False, args.workers, progress, caches[False])
        table2 = run_cells(config, cells2, True, args.workers, progress, caches[True])
    horizons = tuple(config.horizons)
    columns = metric_columns(horizons)
    episodes = [
        {**r.row(horizons), "table": table} for table, rs in (("I", table1), ("II", table2))
        for r in rs
    ]  # fmt: skip
    _write_rows(out / "episodes.csv", episodes)
    columns1 = [c for c in columns if c != "acc_c19"]
    rows1 = aggregate([e for e in episodes if e["table"] == "I"], columns1)
    rows2 = aggregate([e for e in episodes if e["table"] == "II"], columns)
    write_csv(out / "table1.csv", rows1, columns1)
    write_csv(out / "table2.csv", rows2, columns)
    (out / "table1.md").write_text(markdown_table(rows1, columns1) + "\n")
    (out / "table2.md").write_text(markdown_table(rows2, columns) + "\n")
    curves = curve_rows(table1)
    _write_rows(out / "accuracy_curves.csv", curves)
    plot_curves(
        out / "accuracy_over_time.png", curves,
        "Accuracy on the first frame's people while moving (95% CI)", "accuracy (%)",
        marks=horizons,
    )  # fmt: skip
    plot_trajectories(out / "trajectories.png", trajectory_runs(table1, config))
    plot_scenario_gallery(out / "scenarios.png", seed=config.seed)
    wall = time.time() - started
    run_info = {
        "command": command,
        "wall_time_s": round(wall, 1),
        "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(started)),
        "finished": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPU cores, {platform.system()}",
        "git_revision": git_revision(),
        "quick": bool(args.quick),
        "resumed": any(cache.reused for cache in caches.values()),  # episodes were reused
        "reused_episodes": sum(cache.reused for cache in caches.values()),
        "episodes_per_cell": len(config.episode_seeds()),
        "families": list(config.families),
        "seeds": f"{config.seed}-{config.seed + config.episodes_per_family - 1}",
        "columns": columns,
        "workers": args.workers,
        "perception_models": perception_models(config, cells1 + cells2),
        "notes": notes(config, cells1 + cells2),
    }
    (out / "run.json").write_text(json.dumps(run_info, indent=2) + "\n")
    print(markdown_table(rows1, columns1))
    print(markdown_table(rows2, columns))
    print(f"wrote {out}/ in {wall:.0f} s")
    if not args.no_docs:
        write_pages(out, args)
    return 0
