"""``seeknet replay <bag>``: publish a bag's messages with their original timing.

Each recorded topic gets a publisher of its recorded type whose QoS follows what the original
publishers offered (best-effort if one was, transient-local if all were). Messages are published
as the recorded CDR bytes, unchanged, at ``wall_start + (t - t_first) / rate``. Options: a rate
factor, looping, a topic selection, and ``--clock HZ`` to publish ``/clock`` from the bag's
time (as ``ros2 bag play --clock``) for nodes running with ``use_sim_time``; a ``/clock`` topic
recorded in the bag is replayed like any other topic. ``--ros-args`` (remappings) go last.

A bag topic whose message package is not installed is a clear error naming it; leave such
topics out with ``--topics``.
"""

from __future__ import annotations

import argparse
import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from seeknet_core.config import ConfigError, help_field
from seeknet_core.errors import UserError
from seeknet_ros.bag import Bag, TopicSummary, ros_message_class


@dataclass(frozen=True)
class ReplayConfig:
    """How to replay."""

    rate: float = help_field(1.0, "time factor: 2 = twice as fast as recorded")
    loop: bool = help_field(False, "start again from the beginning after the last message")
    topics: tuple[str, ...] = help_field((), "bag topics to publish (empty = all)")
    clock_hz: float = help_field(0.0, "publish /clock from bag time at this rate (0 = off)")
    delay: float = help_field(0.5, "seconds to wait after creating publishers (discovery)")

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate) and self.rate > 0.0):
            raise ConfigError(f"rate: must be a finite number > 0, got {self.rate}")
        if not (math.isfinite(self.clock_hz) and self.clock_hz >= 0.0):
            raise ConfigError(f"clock_hz: must be a finite number >= 0, got {self.clock_hz}")
        if not (math.isfinite(self.delay) and self.delay >= 0.0):
            raise ConfigError(f"delay: must be a finite number >= 0 seconds, got {self.delay}")


def publisher_qos(summary: TopicSummary) -> QoSProfile:
    """The QoS that offers what the bag's recorded publishers offered."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=100,
        reliability=ReliabilityPolicy.RELIABLE
        if summary.reliable
        else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if summary.transient_local
        else DurabilityPolicy.VOLATILE,
    )


@dataclass
class ReplayStats:
    """What a replay published."""

    messages: int = 0
    clock_ticks: int = 0
    passes: int = 0


class Replayer:
    """Publishes a bag through ``node``; ``run`` blocks until done or ``stop`` is set."""

    def __init__(self, node: Node, bag_path: str | Path, config: ReplayConfig) -> None:
        self.node = node
        self.bag_path = Path(bag_path)
        self.config = config
        with Bag(self.bag_path) as bag:
            topics = bag.topics
            self.start_ns, self.end_ns = bag.start_ns, bag.end_ns
        selected = list(config.topics) or list(topics)
        missing = [t for t in selected if t not in topics]
        if missing:
            raise UserError(
                f"{self.bag_path}: no topic {', '.join(missing)} in the bag "
                f"(has: {', '.join(topics)})"
            )
        if config.loop and not sum(topics[t].count for t in selected):
            raise UserError(f"{self.bag_path}: no messages on the topics to replay; no loop")
        if config.clock_hz > 0.0 and "/clock" in selected:
            raise UserError(
                f"{self.bag_path}: the bag has a /clock topic; replay it or --clock, not both "
                "(leave /clock out with --topics)"
            )
        self.topics = selected
        self.publishers = {
            name: node.create_publisher(
                ros_message_class(topics[name].msgtype, name), name, publisher_qos(topics[name])
            )
            for name in selected
        }
        self.clock_publisher = (
            node.create_publisher(Clock, "/clock", 10) if config.clock_hz > 0.0 else None
        )
        self.stats = ReplayStats()  # of the last run, also when Ctrl-C interrupted it

    def _publish_clock(self, bag_ns: int) -> None:
        assert self.clock_publisher is not None
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(bag_ns, 1_000_000_000)
        self.clock_publisher.publish(msg)

    def run(self, stop: threading.Event | None = None) -> ReplayStats:
        stop = stop or threading.Event()
        stats = self.stats = ReplayStats()
        if stop.wait(self.config.delay):
            return stats
        rate = self.config.rate
        clock_period = 1.0 / self.config.clock_hz if self.config.clock_hz else None
        while not stop.is_set() and self.node.context.ok():
            wall_start = time.monotonic()
            next_clock = wall_start
            with Bag(self.bag_path) as bag:
                for message in bag.messages(self.topics):
                    due = wall_start + (message.timestamp - self.start_ns) * 1e-9 / rate
                    while True:
                        if not self.node.context.ok():
                            return stats
                        now = time.monotonic()
                        if clock_period is not None and now >= next_clock:
                            elapsed = now - wall_start
                            self._publish_clock(self.start_ns + int(elapsed * rate * 1e9))
                            stats.clock_ticks += 1
                            next_clock += clock_period
                        if now >= due:
                            break
                        wake = due if clock_period is None else min(due, next_clock)
                        # Short waits keep Ctrl-C (context shutdown) responsive across gaps.
                        if stop.wait(min(max(wake - now, 0.0), 0.1)):
                            return stats
                    self.publishers[message.topic].publish(message.data)
                    stats.messages += 1
            stats.passes += 1
            if not self.config.loop:
                break
        return stats


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=Path, help="rosbag2 directory or .mcap file")
    parser.add_argument("-r", "--rate", type=float, default=1.0, help="time factor (2 = 2x)")
    parser.add_argument("-l", "--loop", action="store_true", help="replay again and again")
    parser.add_argument("--topics", nargs="+", default=[], help="bag topics to publish")
    parser.add_argument(
        "--clock", type=float, default=0.0, metavar="HZ", help="publish /clock at HZ (0 = off)"
    )
    parser.add_argument(
        "--delay", type=float, default=0.5, help="seconds between setup and the first message"
    )
    parser.add_argument(
        "--ros-args",
        dest="ros_args",
        nargs=argparse.REMAINDER,
        default=[],
        help="ROS arguments (remappings, namespace), last on the line",
    )


def replay(bag_path: Path, config: ReplayConfig, ros_args: Sequence[str] = ()) -> ReplayStats:
    """Replay ``bag_path`` in a node ``seeknet_replay`` until done or Ctrl-C."""
    try:
        rclpy.init(args=["seeknet_replay", "--ros-args", *ros_args] if ros_args else None)
    except RuntimeError as exc:  # rcl's UnknownROSArgsError / RCLInvalidROSArgsError
        raise UserError(f"--ros-args {' '.join(ros_args)}: not understood by rcl ({exc})") from exc
    node: Any = None
    replayer: Replayer | None = None
    try:
        node = Node("seeknet_replay")
        replayer = Replayer(node, bag_path, config)
        replayer.run()
    except KeyboardInterrupt:
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return replayer.stats if replayer is not None else ReplayStats()


def run(args: argparse.Namespace) -> int:
    config = ReplayConfig(
        rate=args.rate,
        loop=args.loop,
        topics=tuple(args.topics),
        clock_hz=args.clock,
        delay=args.delay,
    )
    stats = replay(args.bag, config, args.ros_args)
    print(
        f"seeknet replay: published {stats.messages} messages and {stats.clock_ticks} clock "
        f"ticks in {stats.passes} pass(es) of {args.bag}"
    )
    return 0
