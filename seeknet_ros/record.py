"""``seeknet record`` / ``seeknet_record``: record topics into a rosbag2 bag (MCAP, metadata v9).

Node ``seeknet_record``.

Subscribes (serialized, never deserialized) to the chosen topics, or to every topic it
discovers when ``--all`` is given, re-checking the graph every ``--discovery-period`` seconds.
Each subscription's QoS matches the publishers found: reliable unless one of them is
best-effort, transient-local only when all of them are (like ``ros2 bag record``).

Output: a directory ``<output>/`` with ``metadata.yaml`` (rosbag2 version 9) and
``<output>_<i>.mcap`` files written by rosbags' ``Writer(..., version=9,
storage_plugin=StoragePlugin.MCAP)``; a new file starts when ``--max-bag-size`` bytes or
``--max-bag-duration`` seconds are reached. Timestamps are receive times on the node's clock
(``use_sim_time`` -> simulated time).

Stopping: on SIGINT or SIGTERM the current file is closed and ``metadata.yaml`` written, so the
bag is valid with every message received; neither interrupts a write, a file split or the close
(``sigint_like_sigterm``), a second one included. The pending chunk is flushed every
``--flush-period`` seconds; after a SIGKILL, ``seeknet bag repair <output>`` recovers everything
up to the last flush. The file being written lives in ``<output>/<output>_<i>/`` until closed.
A recording stopped by an error keeps its bag when it holds messages, and removes it when not,
so that the same command can run again.

Parameters: none beyond ``use_sim_time``; options are command-line flags (below), and
``--ros-args`` (namespace, remappings) apply when run as ``seeknet_record``. Relative topic names
are resolved in the node's namespace.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import re
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
import yaml
from rclpy.exceptions import NameValidationException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.validate_topic_name import validate_topic_name
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer

from seeknet_core.config import ConfigError, help_field
from seeknet_core.errors import UserError
from seeknet_ros.bag import jazzy_typestore, read_metadata, ros_message_class
from seeknet_ros.spinning import sigint_like_sigterm, stopping_on_signal

# Per-message bytes of an MCAP Message record besides the payload (opcode, length, channel id,
# sequence, log and publish time) plus its 16-byte message-index entry.
_MESSAGE_OVERHEAD = 9 + 2 + 4 + 8 + 8 + 16


@dataclass(frozen=True)
class RecordConfig:
    """What to record and where."""

    output: str = help_field("bag", "bag directory to create (must not exist)")
    topics: tuple[str, ...] = help_field((), "topics to record (relative names use the namespace)")
    all_topics: bool = help_field(False, "record every discovered topic")
    exclude: str = help_field("", "regular expression of topic names not to record")
    max_bag_size: int = help_field(0, "start a new file after this many bytes (0 = never)")
    max_bag_duration: float = help_field(
        0.0, "start a new file after this many seconds (0 = never)"
    )
    discovery_period: float = help_field(1.0, "seconds between checks for new topics")
    flush_period: float = help_field(1.0, "seconds between flushes of the pending chunk to disk")
    depth: int = help_field(100, "subscription queue depth (messages)")

    def __post_init__(self) -> None:
        if not self.topics and not self.all_topics:
            raise ConfigError("topics: name the topics to record, or pass --all")
        if self.topics and self.all_topics:
            raise ConfigError("topics: give topics or --all, not both")
        for topic in self.topics:
            try:
                validate_topic_name(topic)
            except NameValidationException as exc:
                raise ConfigError(f"topics: {str(exc).splitlines()[0]} {topic!r}") from exc
        if self.max_bag_size < 0 or self.max_bag_duration < 0.0:
            raise ConfigError("max_bag_size / max_bag_duration: must be >= 0 (0 = no split)")
        periods = (self.discovery_period, self.flush_period)
        if not all(math.isfinite(period) and 0.0 < period <= 3600.0 for period in periods):
            raise ConfigError("discovery_period / flush_period: must be > 0 and <= 3600 seconds")
        if not math.isfinite(self.max_bag_duration):
            raise ConfigError("max_bag_duration: must be finite seconds (0 = no split)")
        if self.depth < 1:
            raise ConfigError(f"depth: must be >= 1, got {self.depth}")
        try:
            re.compile(self.exclude)
        except re.error as exc:
            raise ConfigError(f"exclude: invalid regular expression: {exc}") from exc


def _qos_time(duration: Any) -> QosTime:
    ns = int(duration.nanoseconds)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def rosbags_qos(profile: QoSProfile) -> Qos:
    """An rclpy QoS profile as rosbags' ``Qos`` (the enum values are the rmw ones in both)."""
    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=_qos_time(profile.deadline),
        lifespan=_qos_time(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def subscription_qos(offered: list[QoSProfile], depth: int) -> QoSProfile:
    """The QoS that receives from every publisher in ``offered`` (rosbag2's adaptation rule)."""
    best_effort = any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in offered)
    latched = bool(offered) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def merge_metadata(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """One ``rosbag2_bagfile_information`` for a bag split into the files of ``parts``."""
    starts = [p["starting_time"]["nanoseconds_since_epoch"] for p in parts if p["message_count"]]
    ends = [
        p["starting_time"]["nanoseconds_since_epoch"] + p["duration"]["nanoseconds"]
        for p in parts
        if p["message_count"]
    ]
    start = min(starts) if starts else 0
    topics: dict[tuple[str, str], dict[str, Any]] = {}
    for part in parts:
        for entry in part["topics_with_message_count"]:
            meta = entry["topic_metadata"]
            key = (meta["name"], meta["type"])
            if key in topics:
                topics[key]["message_count"] += entry["message_count"]
            else:
                topics[key] = {
                    "topic_metadata": dict(meta),
                    "message_count": entry["message_count"],
                }
    merged = dict(parts[0])
    merged.update(
        {
            "relative_file_paths": [f for p in parts for f in p["relative_file_paths"]],
            "starting_time": {"nanoseconds_since_epoch": start},
            "duration": {"nanoseconds": (max(ends) - start) if ends else 0},
            "message_count": sum(p["message_count"] for p in parts),
            "topics_with_message_count": list(topics.values()),
            "files": [f for p in parts for f in p["files"]],
        }
    )
    return merged


class SplitBagWriter:
    """A rosbag2 MCAP bag made of one or more files, each written by a rosbags ``Writer``."""

    def __init__(self, output: Path, max_bytes: int, max_duration_ns: int) -> None:
        if output.exists():
            raise UserError(f"{output}: exists already; choose a new bag directory with -o")
        self.output = output
        self.max_bytes = max_bytes
        self.max_duration_ns = max_duration_ns
        self.typestore = jazzy_typestore()
        self.topics: dict[str, tuple[str, list[Qos]]] = {}
        self.counts: dict[str, int] = {}
        self.parts: list[dict[str, Any]] = []
        self.output.mkdir(parents=True)
        self._open_file()

    def _open_file(self) -> None:
        index = len(self.parts)
        self.part_dir = self.output / f"{self.output.name}_{index}"
        self.writer = Writer(self.part_dir, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.connections: dict[str, Any] = {}
        self.file_bytes = 0
        self.file_start_ns: int | None = None
        for topic, (msgtype, qos) in self.topics.items():
            self._connect(topic, msgtype, qos)

    def _connect(self, topic: str, msgtype: str, qos: list[Qos]) -> None:
        self.connections[topic] = self.writer.add_connection(
            topic, msgtype, typestore=self.typestore, offered_qos_profiles=qos
        )

    def knows_type(self, msgtype: str) -> bool:
        return msgtype in self.typestore.fielddefs

    def add_topic(self, topic: str, msgtype: str, qos: list[Qos]) -> None:
        self.topics[topic] = (msgtype, qos)
        self.counts.setdefault(topic, 0)
        self._connect(topic, msgtype, qos)

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        if self.file_start_ns is None:
            self.file_start_ns = timestamp_ns
        elif (self.max_bytes and self.file_bytes + len(data) > self.max_bytes) or (
            self.max_duration_ns and timestamp_ns - self.file_start_ns >= self.max_duration_ns
        ):
            self._close_file()
            self._open_file()
            self.file_start_ns = timestamp_ns
        self.writer.write(self.connections[topic], timestamp_ns, data)
        self.file_bytes += len(data) + _MESSAGE_OVERHEAD
        self.counts[topic] += 1

    def flush(self) -> None:
        """Write the pending chunk to disk so that a SIGKILL loses at most one flush period.

        rosbags' MCAP storage keeps up to 1 MiB of messages in memory before writing a chunk
        (rosbags 0.11.9 ``McapWriter.write``); this closes that chunk early.
        """
        storage = self.writer.storage
        if storage is not None and storage.chunk.bio.tell():
            storage.close_chunk()
            storage.bio.flush()

    def _close_file(self) -> None:
        self.writer.close()
        name = f"{self.part_dir.name}.mcap"
        shutil.move(str(self.part_dir / name), str(self.output / name))
        self.parts.append(read_metadata(self.part_dir / "metadata.yaml"))
        shutil.rmtree(self.part_dir)
        text = yaml.safe_dump(
            {"rosbag2_bagfile_information": merge_metadata(self.parts)}, sort_keys=False
        )
        tmp = self.output / "metadata.yaml.tmp"
        tmp.write_text(text)
        tmp.replace(self.output / "metadata.yaml")

    def close(self) -> None:
        self._close_file()

    def discard(self) -> None:
        """Remove the bag after a failure before any message: it would block a rerun."""
        with contextlib.suppress(Exception):  # the bag goes anyway
            self.writer.close()
        shutil.rmtree(self.output, ignore_errors=True)


class Recorder(Node):
    """Discovers topics, subscribes with matching QoS, writes every message it receives."""

    def __init__(self, config: RecordConfig, **node_kwargs: Any) -> None:
        super().__init__("seeknet_record", **node_kwargs)
        self.config = config
        self.bag = SplitBagWriter(
            Path(config.output), config.max_bag_size, int(config.max_bag_duration * 1e9)
        )
        self.wanted = {self.resolve_topic_name(t) for t in config.topics}
        self.exclude = re.compile(config.exclude) if config.exclude else None
        self.subscriptions_by_topic: dict[str, Any] = {}
        self.skipped: set[str] = set()
        try:
            self.create_timer(config.discovery_period, self.discover)
            self.create_timer(config.flush_period, self.bag.flush)
        except BaseException:
            self.bag.discard()
            raise

    def _selected(self, topic: str) -> bool:
        if self.exclude is not None and self.exclude.search(topic):
            return False
        return self.config.all_topics or topic in self.wanted

    def discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subscriptions_by_topic or topic in self.skipped:
                continue
            if not self._selected(topic):
                continue
            if len(types) != 1:
                self.get_logger().warning(f"not recording {topic}: several types {types}")
                self.skipped.add(topic)
                continue
            msgtype = types[0]
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: the publishers' QoS is not known yet
            if not self.bag.knows_type(msgtype):
                self.get_logger().warning(
                    f"not recording {topic}: type {msgtype} is not in the ROS 2 Jazzy type store"
                )
                self.skipped.add(topic)
                continue
            self._subscribe(topic, msgtype, [p.qos_profile for p in publishers])

    def _subscribe(self, topic: str, msgtype: str, offered: list[QoSProfile]) -> None:
        self.bag.add_topic(topic, msgtype, [rosbags_qos(p) for p in offered])
        qos = subscription_qos(offered, self.config.depth)
        self.subscriptions_by_topic[topic] = self.create_subscription(
            ros_message_class(msgtype, topic),
            topic,
            lambda data, topic=topic: self.bag.write(
                topic, self.get_clock().now().nanoseconds, data
            ),
            qos,
            raw=True,
        )
        self.get_logger().info(
            f"recording {topic} ({msgtype}, {qos.reliability.name.lower()}, "
            f"{qos.durability.name.lower()})"
        )

    def close(self, failed: bool = False) -> str:
        """Close the bag; returns a one-line summary (the context may be shut down by now).

        ``failed``: recording stopped on an error. A bag without messages is then removed, so
        that the same command can run again; one with messages is kept.
        """
        total = sum(self.bag.counts.values())
        if failed and not total:
            self.bag.discard()
            return f"removed {self.bag.output}: it failed before recording any message"
        self.bag.close()
        messages = f"{total} messages on {len(self.bag.counts)} topics"
        if failed:
            return f"kept {self.bag.output}: {messages} recorded before the error"
        return f"wrote {messages} to {self.bag.output}"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("topics", nargs="*", help="topics to record (relative or absolute)")
    parser.add_argument("-a", "--all", action="store_true", help="record every topic discovered")
    parser.add_argument("-o", "--output", type=Path, required=True, help="bag directory to create")
    parser.add_argument("--exclude", default="", help="regex of topic names not to record")
    parser.add_argument(
        "--max-bag-size", type=int, default=0, help="bytes per file before a split (0 = none)"
    )
    parser.add_argument(
        "--max-bag-duration", type=float, default=0.0, help="seconds per file (0 = no split)"
    )
    parser.add_argument(
        "--discovery-period", type=float, default=1.0, help="seconds between discovery checks"
    )
    parser.add_argument(
        "--flush-period", type=float, default=1.0, help="seconds between flushes to disk"
    )


def config_from_args(args: argparse.Namespace) -> RecordConfig:
    return RecordConfig(
        output=str(args.output),
        topics=tuple(args.topics),
        all_topics=args.all,
        exclude=args.exclude,
        max_bag_size=args.max_bag_size,
        max_bag_duration=args.max_bag_duration,
        discovery_period=args.discovery_period,
        flush_period=args.flush_period,
    )


def record(config: RecordConfig, ros_args: list[str] | None = None) -> int:
    """Record until SIGINT/SIGTERM, then close the bag. Returns the exit code."""
    with sigint_like_sigterm():
        rclpy.init(args=ros_args)
        recorder = None
        failed = True
        try:
            with stopping_on_signal():  # a signal can land while the recorder still starts
                recorder = Recorder(config)
                recorder.discover()
                rclpy.spin(recorder)
            failed = False
        finally:
            if recorder is not None:
                print(f"seeknet_record: {recorder.close(failed)}", file=sys.stderr, flush=True)
                recorder.destroy_node()
            rclpy.try_shutdown()
    return 0


def run(args: argparse.Namespace) -> int:
    return record(config_from_args(args))


def main(argv: list[str] | None = None) -> int:
    """Console script ``seeknet_record``: the ``seeknet record`` flags plus ``--ros-args``."""
    from rclpy.utilities import remove_ros_args

    argv = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(prog="seeknet_record", description=__doc__.split("\n")[0])
    add_arguments(parser)
    args = parser.parse_args(remove_ros_args(argv)[1:])
    try:
        return record(config_from_args(args), ros_args=argv)
    except UserError as exc:
        print(f"seeknet_record: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
