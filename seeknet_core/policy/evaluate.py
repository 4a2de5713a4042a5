"""``seeknet eval-policy``: the policy against the baselines on the held-out families 5 and 6.

Every method drives the same worlds (family f, scenario seed ``seed + e`` for episode e) with
the real perception network in the loop (:class:`~seeknet_core.policy.env.NetworkView`: the
policy's masks are the network's detections, target confidences its scores). Per episode:

- ``targets``: people on the first frame with enough visible pixels to be evaluated
  (``PERSON_MATCH_DTYPE.evaluated``) whose confidence is below lambda: the weakly detected or
  missed people the robot should see better;
- ``acc_1s`` / ``acc_3s``: the fraction of them detected (matched with a score of at least
  ``detect_threshold``, by default the segmenter's operating threshold) on the frame 1 s / 3 s
  after the start (NaN without targets);
- ``success``: the robot reached its goal within ``max_steps``; ``collision``: it collided.

``--network-steps N`` limits the perception network to the first N steps of each episode (the
accuracy horizons need 30 at dt = 0.1 s); the rest of the episode (success, collisions) then
runs on camera ground-truth masks and the surrogate confidence, to fit a CPU budget. The
default (0) keeps the network for the whole episode. Means over episodes with Student-t 95%
intervals (``seeknet_core.evaluation.stats.mean_ci``) go to a table and to
``results/policy_eval.json`` (one key per method with ``success_rate``, ``collision_rate``,
``acc_1s``, ``acc_3s``, each with ``_lo``/``_hi`` bounds and ``_n`` episodes, and ``meta``: the
command, the checkpoints, every episode's row and ``paired_with_seeknet``: SeekNet minus each
other method, episode by episode, with the same keys).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shlex
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from seeknet_core.config import (
    from_dict,
    load_json_object,
    non_negative_int,
    positive_int,
    unit_interval,
)
from seeknet_core.errors import UserError, check_output_file
from seeknet_core.evaluation.stats import mean_ci
from seeknet_core.policy.baselines import (
    GreedyView,
    LearnedPolicy,
    Passive,
    ProgressRecovery,
    RandomPath,
    Runner,
    ShortestPath,
)
from seeknet_core.policy.env import EmbodiedRecognitionEnv, EnvConfig, GroundTruthView, NetworkView
from seeknet_core.policy.network import load_policy
from seeknet_core.policy.train import DEFAULT_POLICY, load_surrogate

# SeekNet is the deployed system: the policy inside the progress checker and its recovery;
# SeekNetNoRecovery is the policy alone (the ablation).
METHODS = ("Passive", "RandomPath", "ShortestPath", "Greedy", "SeekNet", "SeekNetNoRecovery")
POLICY_METHODS = ("SeekNet", "SeekNetNoRecovery")  # the methods that run the policy
# The settings every merged or appended run must share.
SETTINGS = ("max_steps", "network_steps", "policy", "perception", "surrogate",
            "detect_threshold", "score_threshold")  # fmt: skip
HORIZONS = {"acc_1s": 1.0, "acc_3s": 3.0}


def make_controller(name: str, policy, policy_config, surrogate):
    """The controller called ``name`` (one of :data:`METHODS`)."""
    if name == "Passive":
        return Passive()
    if name == "RandomPath":
        return RandomPath(policy_config)
    if name == "ShortestPath":
        return ShortestPath()
    if name == "Greedy":
        return GreedyView(policy_config, surrogate)
    if name == "SeekNet":
        return ProgressRecovery(LearnedPolicy(policy, policy_config))
    if name == "SeekNetNoRecovery":
        return LearnedPolicy(policy, policy_config)
    raise UserError(f"unknown method {name!r}; choose from {', '.join(METHODS)}")


class SwitchableView:
    """The network for the first ``network_steps`` frames of an episode, then ground truth."""

    def __init__(self, network: NetworkView, fallback: GroundTruthView, network_steps: int):
        self.network = network
        self.fallback = fallback
        self.network_steps = network_steps
        self.frames = 0

    def __call__(self, frame):
        self.frames += 1
        if self.network_steps <= 0 or self.frames <= self.network_steps + 1:
            return self.network(frame)
        return self.fallback(frame)


def weak_targets(matches: np.ndarray, threshold: float) -> np.ndarray:
    """Person ids of evaluated people whose confidence is below ``threshold`` (lambda)."""
    weak = matches["evaluated"] & (matches["score"] < threshold)
    return matches["person_id"][weak].astype(np.int64)


def detected_fraction(matches: np.ndarray, targets: np.ndarray, detect_threshold: float):
    """Fraction of ``targets`` matched with score >= ``detect_threshold`` (NaN if none)."""
    if len(targets) == 0:
        return math.nan
    hit = matches["person_id"][matches["detection_index"] >= 0]
    scores = matches["score"][matches["detection_index"] >= 0]
    detected = set(hit[scores >= detect_threshold].tolist())
    return float(np.mean([int(t) in detected for t in targets]))


def run_episode(runner: Runner, view: SwitchableView, family: int, seed: int,
                detect_threshold: float) -> dict:  # fmt: skip
    """One episode: success, collision and the accuracy at the horizons."""
    env = runner.env
    view.frames = 0
    obs = runner.reset(seed, family)
    _, _, matches = view.network.last
    targets = weak_targets(matches, env.config.targets.confidence_threshold)
    horizon_steps = {k: round(t / env.world.config.dt) for k, t in HORIZONS.items()}
    row = {"family": family, "seed": seed, "targets": len(targets), "success": 0.0,
           "collision": 0.0, **{k: math.nan for k in HORIZONS}}  # fmt: skip
    while not env.done:
        obs, _, _, _, infos = env.step(runner.act(obs))
        for key, steps in horizon_steps.items():
            if env.steps == steps and not env.done:
                row[key] = detected_fraction(view.network.last[2], targets, detect_threshold)
        row["success"] = max(row["success"], float(infos[0]["arrived"]))
        row["collision"] = max(row["collision"], float(infos[0]["collided"]))
    for key, steps in horizon_steps.items():
        if math.isnan(row[key]) and len(targets) and env.steps < steps:
            # Episode over before the horizon (arrived or collided): the last frame counts.
            row[key] = detected_fraction(view.network.last[2], targets, detect_threshold)
    return row


def summarise(rows: list[dict]) -> dict:
    """Per-method means with 95% Student-t intervals."""
    out = {}
    for key in ("success_rate", "collision_rate", *HORIZONS):
        column = {"success_rate": "success", "collision_rate": "collision"}.get(key, key)
        estimate = mean_ci(np.array([r[column] for r in rows], dtype=float))
        out[key] = estimate.mean
        # Every quantity is a fraction: the Student-t bounds are clipped to [0, 1].
        out[key + "_lo"] = max(0.0, estimate.lo)
        out[key + "_hi"] = min(1.0, estimate.hi)
        out[key + "_n"] = estimate.n
    return out


def paired_differences(rows: dict[str, list[dict]], reference: str = "SeekNet") -> dict:
    """``reference`` minus each other method, episode by episode.

    Every method drives the same worlds (family, seed), so the per-episode differences remove
    most of the worlds' variance from the comparison. Per quantity: the mean difference over
    the episodes that both methods ran and where both define it, with its Student-t 95%
    interval (``_lo``/``_hi``, not clipped: a difference of fractions lies in [-1, 1]) and
    ``_n`` episodes. Empty without the reference method.
    """
    if reference not in rows:
        return {}
    ours = {(r["family"], r["seed"]): r for r in rows[reference]}
    out = {}
    for method, method_rows in rows.items():
        if method == reference:
            continue
        theirs = {(r["family"], r["seed"]): r for r in method_rows}
        common = [key for key in ours if key in theirs]
        summary = {}
        for key in ("success_rate", "collision_rate", *HORIZONS):
            column = {"success_rate": "success", "collision_rate": "collision"}.get(key, key)
            differences = [ours[k][column] - theirs[k][column] for k in common]
            estimate = mean_ci(np.array(differences, dtype=float))
            summary.update({key: estimate.mean, key + "_lo": estimate.lo,
                            key + "_hi": estimate.hi, key + "_n": estimate.n})  # fmt: skip
        out[method] = summary
    return out


def format_table(results: dict) -> str:
    """A fixed-width table of the summaries (percent, 95% CI)."""
    header = f"{'method':<18}" + "".join(
        f"{k:>22}" for k in ("success_rate", "collision_rate", *HORIZONS)
    )
    lines = [header, "-" * len(header)]
    for method, s in results.items():
        cells = []
        for key in ("success_rate", "collision_rate", *HORIZONS):
            mean, lo, hi = (100 * s[key + suffix] for suffix in ("", "_lo", "_hi"))
            cells.append(f"{mean:6.1f} [{lo:5.1f},{hi:5.1f}] n={s[key + '_n']:<3d}")
        lines.append(f"{method:<18}" + "".join(f"{c:>22}" for c in cells))
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", type=Path, default=DEFAULT_POLICY, help="policy checkpoint")
    parser.add_argument("--perception", default="", help="segmenter checkpoint ('' = default)")
    parser.add_argument(
        "--families", type=int, nargs="+", default=[5, 6], help="scenario families (default: 5 6)"
    )
    parser.add_argument("--episodes", type=int, default=200, help="episodes per family")
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, help="episode e uses scenario seed+e"
    )
    parser.add_argument(
        "--methods", nargs="+", default=list(METHODS), choices=METHODS,
        help="the policy and the baselines to run (default: all)",
    )  # fmt: skip
    parser.add_argument(
        "--max-steps", type=positive_int, default=400, help="steps per episode (0.1 s)"
    )
    parser.add_argument(
        "--network-steps",
        type=non_negative_int,
        default=0,
        help="perception network for the first N steps only (0 = all)",
    )
    parser.add_argument(
        "--score-threshold",
        type=unit_interval,
        default=0.1,
        help="segmenter score threshold (weak detections are candidates)",
    )
    parser.add_argument(
        "--detect-threshold",
        type=unit_interval,
        default=0.5,
        help="a target counts as detected at this score or above",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("results/policy_eval.json"),
        help="results JSON (default: results/policy_eval.json)",
    )  # fmt: skip
    parser.add_argument(
        "--merge",
        type=Path,
        nargs="+",
        metavar="RESULTS",
        help="run nothing: merge these results files (same settings, e.g. methods or seeds"
        " run in parallel processes) into --out",
    )
    parser.add_argument(
        "--append",
        action="store_true",
        help="add these episodes to the results already in --out (same settings; an episode"
        " of a method run again replaces the old one) and summarise them all",
    )


def run(args: argparse.Namespace) -> int:
    from seeknet_core.perception.inference import Segmenter
    from seeknet_core.perception.model import SegmenterConfig

    check_output_file(args.out)  # before the episodes, not after them
    if getattr(args, "merge", None):
        return merge_files(args.merge, args.out)
    previous = read_results(args.out) if args.append and args.out.is_file() else None
    if args.episodes < 1:
        raise UserError("--episodes must be >= 1")
    needed = round(max(HORIZONS.values()) / 0.1)
    if 0 < args.network_steps < needed:
        raise UserError(f"--network-steps must be 0 or >= {needed} (the 3 s horizon)")
    if args.detect_threshold is None:
        args.detect_threshold = SegmenterConfig().score_threshold
    policy, policy_config, card = load_policy(args.policy)
    train_env = card.get("train_config", {}).get("env", {})
    surrogate = load_surrogate(card.get("train_config", {}).get("surrogate", ""))
    segmenter = Segmenter(SegmenterConfig(checkpoint=args.perception,
                                          score_threshold=args.score_threshold))  # fmt: skip
    env_config = from_dict(EnvConfig, train_env) if train_env else EnvConfig()
    env_config = dataclasses.replace(
        env_config, families=tuple(args.families), n_robots=1, max_steps=args.max_steps,
        camera_width=320, camera_height=240, policy=policy_config,
    )  # fmt: skip
    settings = {
        "max_steps": args.max_steps,
        "network_steps": args.network_steps,
        "policy": str(args.policy),
        "perception": str(segmenter.checkpoint),
        "surrogate": surrogate.source,
        "detect_threshold": args.detect_threshold,
        "score_threshold": args.score_threshold,
    }
    if previous is not None:  # the settings must agree before any episode runs
        merge_runs(previous, {m: [] for m in args.methods}, settings, [], 0.0)
    view = SwitchableView(NetworkView(segmenter), GroundTruthView(surrogate), args.network_steps)
    env = EmbodiedRecognitionEnv(env_config, view, seed=args.seed)
    episodes = [(f, args.seed + e) for f in args.families for e in range(args.episodes)]
    rows: dict[str, list[dict]] = {m: [] for m in args.methods}
    started = time.monotonic()
    progress = tqdm(total=len(episodes) * len(args.methods), unit="episode")
    for family, seed in episodes:
        for method in args.methods:
            runner = Runner(env, make_controller(method, policy, policy_config, surrogate))
            rows[method].append(run_episode(runner, view, family, seed, args.detect_threshold))
            progress.update(1)
    progress.close()
    commands = ["seeknet eval-policy " + shlex.join(sys.argv[2:])]
    wall = round(time.monotonic() - started, 1)
    if previous is not None:
        rows, commands, wall = merge_runs(previous, rows, settings, commands, wall)
    write_results(args.out, rows, settings, commands, wall)
    return 0


def write_results(out: Path, rows: dict[str, list[dict]], settings: dict, commands: list[str],
                  wall: float) -> None:  # fmt: skip
    """Print the table and write ``out``: the summaries and ``meta`` (settings, commands,
    episode counts, every episode's row)."""
    results = {m: summarise(r) for m, r in rows.items()}
    print(format_table(results))
    differences = paired_differences(rows)
    if differences:
        print("\nSeekNet minus each method, paired over the same episodes:")
        print(format_table(differences))
    meta = {
        "commands": commands,
        **settings,
        "episodes_per_method": {m: episode_counts(r) for m, r in rows.items()},
        "paired_with_seeknet": differences,
        "wall_s": wall,
        "episodes": rows,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({**results, "meta": meta}, indent=2) + "\n")
    print(f"wrote {out}")


def merge_files(paths: list[Path], out: Path) -> int:
    """``--merge``: the results files at ``paths`` as one (see :func:`merge_runs`).

    Raises:
        UserError: a file is missing or was made with other settings than the first.
    """
    files = [read_results(path) for path in paths]
    meta = files[0]["meta"]
    settings = {key: meta[key] for key in SETTINGS if key in meta}
    rows, commands = meta.get("episodes", {}), meta.get("commands", [])
    wall = meta.get("wall_s", 0.0)
    for other in (f["meta"] for f in files[1:]):
        so_far = {"meta": {**settings, "episodes": rows, "commands": commands, "wall_s": wall}}
        rows, commands, wall = merge_runs(
            so_far,
            other["episodes"],
            {key: other[key] for key in SETTINGS if key in other},
            other.get("commands", []),
            other.get("wall_s", 0.0),
        )
    write_results(out, rows, settings, commands, wall)
    return 0


def episode_counts(rows: list[dict]) -> dict[str, int]:
    """Episodes per family (family as a string key) in ``rows``."""
    families = sorted({row["family"] for row in rows})
    return {str(f): sum(row["family"] == f for row in rows) for f in families}


def read_results(path: Path) -> dict:
    """An eval-policy results file, or a UserError saying why it cannot be one."""
    data = load_json_object(path, "an eval-policy results file")
    episodes = data.get("meta", {}).get("episodes") if isinstance(data.get("meta"), dict) else None
    if not isinstance(episodes, dict) or not all(
        isinstance(rows, list)
        and all(isinstance(row, dict) and {"family", "seed"} <= row.keys() for row in rows)
        for rows in episodes.values()
    ):
        raise UserError(
            f"{path}: not an eval-policy results file (meta.episodes: method -> episode rows, "
            "each with its family and seed)"
        )
    return data


def merge_runs(previous: dict, rows: dict[str, list[dict]], settings: dict,
               commands: list[str], wall: float) -> tuple[dict, list[str], float]:  # fmt: skip
    """Rows of an earlier results file plus this run's (same settings; a (method, family,
    seed) episode run again replaces the earlier one); the commands and wall time add up.

    Raises:
        UserError: the earlier file was made with other settings.
    """
    meta = previous.get("meta", {})
    for key, value in settings.items():
        if key == "policy" and not any(m in POLICY_METHODS for m in rows):
            continue  # the policy only matters to the SeekNet rows
        if key in meta and meta[key] != value:
            raise UserError(
                f"--append: {key} was {meta[key]!r} in the earlier results, now {value!r}"
            )
    merged = {m: list(r) for m, r in meta.get("episodes", {}).items()}
    for method, new in rows.items():
        fresh = {(row["family"], row["seed"]) for row in new}
        kept = [r for r in merged.get(method, []) if (r["family"], r["seed"]) not in fresh]
        merged[method] = kept + new
    ordered = {m: merged[m] for m in METHODS if m in merged}
    old_commands = meta.get("commands", [meta["command"]] if "command" in meta else [])
    return ordered, old_commands + commands, round(meta.get("wall_s", 0.0) + wall, 1)
