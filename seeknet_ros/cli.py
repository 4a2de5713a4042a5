"""The ``seeknet`` command: one entry point, one subcommand per job.

Subcommands are looked up lazily so that ``seeknet train-perception`` never imports rclpy and
``seeknet --help`` stays fast. Each entry names a module exposing ``add_arguments(parser)`` and
``run(args) -> int``; a subcommand that fails with a user error, or on a path it cannot read or
write, exits non-zero with its message.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from seeknet_core.errors import UserError

# name -> (module, one-line help). Modules provide add_arguments(parser) and run(args) -> int.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "sim": ("sim_bridge.cli", "run the simulator headless and write pictures of an episode"),
    "launch": ("seeknet_ros.launch", "start the nodes of a YAML launch file as processes"),
    "record": ("seeknet_ros.record", "record topics into a rosbag2 bag (MCAP, metadata v9)"),
    "bag": ("seeknet_ros.bag", "inspect (info) or recover (repair) a bag"),
    "replay": ("seeknet_ros.replay", "publish a bag's messages with their timing"),
    "demo": ("seeknet_ros.demo", "run the simulator and every node, record, summarise"),
    "perceive": ("seeknet_ros.perceive", "run segmentation and tracking over a bag, offline"),
    "make-perception-data": ("seeknet_core.perception.datasets.synthetic", "render person data"),
    "compute-priors": ("seeknet_core.perception.priors", "k-means prior boxes of a dataset"),
    "train-perception": ("seeknet_core.perception.train", "train the amodal person segmenter"),
    "eval-perception": ("seeknet_core.perception.evaluate", "perception metrics (+ HOG)"),
    "eval-tracking": ("seeknet_core.tracking.evaluate", "MOTA/IDF1/HOTA on sim or MOT data"),
    "eval": ("seeknet_core.evaluation.cli", "Tables I and II on held-out families, with CIs"),
    "screening": ("seeknet_core.screening.cli", "multi-robot screening, screened share over time"),
    "train-policy": ("seeknet_core.policy.train", "train the embodied-recognition policy (PPO)"),
    "eval-policy": ("seeknet_core.policy.evaluate", "policy vs baselines on families 5-6, CIs"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="seeknet", description="SeekNet: move to see people better (ROS 2 Jazzy)."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (_, help_text) in SUBCOMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def error_message(exc: Exception) -> str:
    """What failed, in words: an OSError as ``<path>: <reason>``, not ``[Errno N] ...``."""
    if not isinstance(exc, OSError) or not exc.strerror:
        return str(exc)
    reason = exc.strerror[0].lower() + exc.strerror[1:]
    paths = [str(p) for p in (exc.filename, exc.filename2) if p is not None]
    return f"{' -> '.join(paths)}: {reason}" if paths else reason


def main(argv: list[str] | None = None) -> int:
    # DDS stays on loopback for every process started from this command.
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] not in SUBCOMMANDS:
        parser.parse_args(argv)  # prints usage / the error and exits
        return 2
    name, rest = argv[0], argv[1:]
    module = importlib.import_module(SUBCOMMANDS[name][0])
    sub_parser = argparse.ArgumentParser(prog=f"seeknet {name}", description=SUBCOMMANDS[name][1])
    module.add_arguments(sub_parser)
    args = sub_parser.parse_args(rest)
    try:
        return int(module.run(args) or 0)
    except (UserError, OSError) as exc:  # OSError: a path it cannot read or write
        print(f"seeknet {name}: error: {error_message(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
