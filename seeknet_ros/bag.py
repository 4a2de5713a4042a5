"""Reading bags, shared by replay, perceive, the demo and ``seeknet bag info|repair``.

A bag is any of:

- a rosbag2 directory with ``metadata.yaml`` (MCAP or SQLite storage, split into several files
  or not), as written by ``ros2 bag record`` or ``seeknet record``;
- a directory of ``.mcap`` files without ``metadata.yaml``;
- a single ``.mcap`` file.

MCAP files are always read directly, never through the QoS of ``metadata.yaml``: rosbag2
versions 4 and 5 wrote QoS there that do not match the QoS stored in the MCAP, and rosbags then
silently reads zero messages (see ``shared/data/bags/PROVENANCE.txt``). Message definitions come
from the schemas embedded in the MCAP, falling back to the ROS 2 Jazzy type store.

``repair`` reads an MCAP file record by record without its summary, keeps every complete
message, including the complete ones of a truncated last chunk, and writes a new, valid bag.
"""

from __future__ import annotations

import argparse
import importlib
import mmap
import shutil
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import breakup_chunk
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Qos, QosDurability, QosReliability
from rosbags.rosbag2 import ReaderError, StoragePlugin, Writer
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from seeknet_core.errors import UserError

MCAP_MAGIC = b"\x89MCAP0\r\n"
_SEPARATOR = "=" * 80 + "\n"


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a bag: type, message count and the QoS its publishers offered."""

    name: str
    msgtype: str
    count: int
    qos: tuple[Qos, ...]
    has_definition: bool

    @property
    def reliable(self) -> bool:
        """True unless a recorded publisher was best-effort."""
        return not any(q.reliability == QosReliability.BEST_EFFORT for q in self.qos)

    @property
    def transient_local(self) -> bool:
        """True when every recorded publisher was transient-local (latched)."""
        return bool(self.qos) and all(
            q.durability == QosDurability.TRANSIENT_LOCAL for q in self.qos
        )


@dataclass(frozen=True)
class BagMessage:
    """One serialized message: topic, type, receive time (ns) and CDR bytes."""

    topic: str
    msgtype: str
    timestamp: int
    data: bytes


def jazzy_typestore() -> Typestore:
    """The ROS 2 Jazzy message definitions that rosbags ships."""
    return get_typestore(Stores.ROS2_JAZZY)


def bag_files(path: str | Path) -> list[Path]:
    """The storage files of a bag (see the module docstring for what a bag may be).

    Raises:
        UserError: the path does not exist, or holds no bag.
    """
    path = Path(path)
    if path.is_file():
        if path.suffix != ".mcap":
            raise UserError(f"{path}: not an .mcap file or a rosbag2 directory")
        return [path]
    if not path.is_dir():
        raise UserError(f"{path}: no such bag (expected a rosbag2 directory or an .mcap file)")
    metadata_path = path / "metadata.yaml"
    if metadata_path.is_file():
        info = read_metadata(metadata_path)
        storage = info.get("storage_identifier", "")
        if storage == "sqlite3":
            return [path]  # rosbags reads SQLite bags through the directory
        if storage != "mcap":
            raise UserError(f"{metadata_path}: unsupported storage {storage!r} (mcap or sqlite3)")
        files = [path / name for name in info.get("relative_file_paths", [])]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise UserError(f"{metadata_path}: lists files that are missing: {', '.join(missing)}")
        if not files:
            raise UserError(f"{metadata_path}: relative_file_paths is empty")
        return files
    files = sorted(path.glob("*.mcap"))
    if not files and list(path.glob("*/*.mcap")):
        raise UserError(
            f"{path}: an unfinished recording (no metadata.yaml, the file in progress is in a "
            f"sub-directory). Recover its complete messages with: seeknet bag repair {path}"
        )
    if not files:
        raise UserError(f"{path}: no metadata.yaml and no .mcap file in it")
    return files


def read_metadata(path: Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of a ``metadata.yaml``."""
    try:
        data = yaml.safe_load(path.read_text())
    except UnicodeDecodeError as exc:
        raise UserError(f"{path}: not a text (YAML) file") from exc
    except yaml.YAMLError as exc:
        raise UserError(f"{path}: invalid YAML: {exc}") from exc
    if not isinstance(data, dict) or "rosbag2_bagfile_information" not in data:
        raise UserError(f"{path}: not a rosbag2 metadata file (no rosbag2_bagfile_information)")
    info = data["rosbag2_bagfile_information"]
    if not isinstance(info, dict):
        raise UserError(f"{path}: rosbag2_bagfile_information must be a mapping")
    if not isinstance(info.get("relative_file_paths", []), list):
        raise UserError(f"{path}: relative_file_paths must be a list of file names")
    return info


def _damaged(path: Path, exc: Exception) -> UserError:
    return UserError(
        f"{path}: cannot read the bag, the file is truncated or damaged ({exc}). "
        f"Recover its complete messages with: seeknet bag repair {path}"
    )


class Bag:
    """A bag opened for reading; use as a context manager.

    Example::

        with Bag("run.bag") as bag:
            for message in bag.messages(["camera/image_raw"]):
                ...
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.files = bag_files(self.path)
        for file in self.files:
            if file.suffix == ".mcap":
                _check_mcap_complete(file)
        self._reader = AnyReader(self.files, default_typestore=jazzy_typestore())
        self._open = False

    def __enter__(self) -> Bag:
        try:
            self._reader.open()
        except (AnyReaderError, ReaderError, McapError, struct.error, EOFError) as exc:
            raise _damaged(self.path, exc) from exc
        self._open = True
        return self

    def __exit__(self, *exc: object) -> None:
        self._reader.close()
        self._open = False

    @property
    def topics(self) -> dict[str, TopicSummary]:
        """Topic name -> summary, in name order."""
        summaries: dict[str, TopicSummary] = {}
        for conn in sorted(self._reader.connections, key=lambda c: c.topic):
            previous = summaries.get(conn.topic)
            qos = tuple(getattr(conn.ext, "offered_qos_profiles", ()) or ())
            known = conn.msgtype in self._reader.typestore.fielddefs
            if previous is not None:
                if previous.msgtype != conn.msgtype:
                    raise UserError(
                        f"{self.path}: topic {conn.topic} has two types, "
                        f"{previous.msgtype} and {conn.msgtype}"
                    )
                summaries[conn.topic] = TopicSummary(
                    conn.topic,
                    conn.msgtype,
                    previous.count + conn.msgcount,
                    previous.qos + qos,
                    previous.has_definition and known,
                )
            else:
                summaries[conn.topic] = TopicSummary(
                    conn.topic, conn.msgtype, conn.msgcount, qos, known
                )
        return summaries

    @property
    def start_ns(self) -> int:
        return int(self._reader.start_time)

    @property
    def end_ns(self) -> int:
        return int(self._reader.end_time)

    @property
    def message_count(self) -> int:
        return int(self._reader.message_count)

    def messages(
        self, topics: Sequence[str] | None = None, start_ns: int | None = None
    ) -> Iterator[BagMessage]:
        """Messages in time order, optionally of ``topics`` only (names as in the bag).

        Raises:
            UserError: a requested topic is not in the bag, or the file is damaged.
        """
        connections = list(self._reader.connections)
        if topics is not None:
            available = {c.topic for c in connections}
            unknown = [t for t in topics if t not in available]
            if unknown:
                raise UserError(
                    f"{self.path}: no topic {', '.join(unknown)} in the bag "
                    f"(has: {', '.join(sorted(available))})"
                )
            connections = [c for c in connections if c.topic in set(topics)]
            if not connections:
                return
        try:
            for conn, timestamp, data in self._reader.messages(connections, start=start_ns):
                yield BagMessage(conn.topic, conn.msgtype, int(timestamp), bytes(data))
        except (ReaderError, McapError, struct.error, EOFError) as exc:
            raise _damaged(self.path, exc) from exc

    def deserialize(self, message: BagMessage) -> Any:
        """Decode with rosbags (a plain dataclass, not an rclpy message).

        Raises:
            UserError: the type has no definition in the bag nor in ROS 2 Jazzy.
        """
        if message.msgtype not in self._reader.typestore.fielddefs:
            raise UserError(
                f"{self.path}: topic {message.topic} has message type {message.msgtype}, which "
                "the bag does not define and ROS 2 Jazzy does not know"
            )
        return self._reader.deserialize(message.data, message.msgtype)


def ros_message_class(msgtype: str, topic: str) -> type:
    """The rclpy class of ``msgtype`` (``pkg/msg/Type``), imported from ``pkg.msg``.

    Raises:
        UserError: the message package is not installed in this ROS environment.
    """
    package, _, name = msgtype.rpartition("/")
    module_name = package.replace("/", ".")
    try:
        return getattr(importlib.import_module(module_name), name)
    except (ImportError, AttributeError, ValueError) as exc:
        raise UserError(
            f"topic {topic}: message type {msgtype!r} is not installed in this ROS environment "
            f"({exc}); leave the topic out with --topics"
        ) from exc


# ---------------------------------------------------------------- MCAP scanning and repair


def _check_mcap_complete(path: Path) -> None:
    """Raise a clear UserError when ``path`` is not an MCAP file or lacks its footer."""
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            raise UserError(f"{path}: not an MCAP file (bad magic bytes)")
        if size < 2 * len(MCAP_MAGIC) + 9 + 20:
            raise _damaged(path, ValueError("file too short"))
        f.seek(size - len(MCAP_MAGIC))
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise _damaged(path, ValueError("no closing magic: the file ends mid-record"))


@dataclass
class ScanResult:
    """What a record-by-record scan of one MCAP file found."""

    path: Path
    complete: bool = False
    messages: int = 0
    dropped_chunks: int = 0
    problem: str = ""


def _parse_inner(data: bytes, allow_partial: bool) -> Iterator[Any]:
    """Schema, Channel and Message records of a chunk's record area (or a prefix of it)."""
    pos, end = 0, len(data)
    while pos + 9 <= end:
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body_start = pos + 9
        if body_start + length > end:
            if allow_partial:
                return
            raise ValueError("record runs past the end of its chunk")
        stream = ReadDataStream(BytesIO(data[body_start : body_start + length]))
        if opcode == Opcode.SCHEMA:
            yield Schema.read(stream)
        elif opcode == Opcode.CHANNEL:
            yield Channel.read(stream)
        elif opcode == Opcode.MESSAGE:
            yield Message.read(stream, length)
        pos = body_start + length


def scan_mcap(path: Path, result: ScanResult) -> Iterator[Any]:
    """Every complete Schema, Channel and Message of ``path``, without its summary section.

    Stops at the footer (``result.complete``) or at the first incomplete record; a truncated
    uncompressed chunk still yields its complete records. A chunk whose CRC fails is skipped
    and counted in ``result.dropped_chunks``.
    """
    with path.open("rb") as f:
        size = path.stat().st_size
        if size < len(MCAP_MAGIC):
            result.problem = "file shorter than the MCAP magic"
            return
        # Slicing an mmap copies only the slice: records are read one at a time.
        data = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            yield from _scan_records(data, size, result)
        finally:
            data.close()


def _scan_records(data: mmap.mmap, size: int, result: ScanResult) -> Iterator[Any]:
    if data[: len(MCAP_MAGIC)] != MCAP_MAGIC:
        result.problem = "not an MCAP file (bad magic bytes)"
        return
    pos = len(MCAP_MAGIC)
    while True:
        if pos + 9 > size:
            result.problem = f"file ends inside a record header at byte {pos}"
            return
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body = pos + 9
        if opcode == Opcode.FOOTER:
            result.complete = True
            return
        if body + length > size:
            result.problem = f"file ends inside record 0x{opcode:02x} at byte {pos}"
            if opcode == Opcode.CHUNK:
                yield from _partial_chunk(data[body:size], result)
            return
        if opcode == Opcode.CHUNK:
            chunk = Chunk.read(ReadDataStream(BytesIO(data[body : body + length])))
            try:
                inner = breakup_chunk(chunk, validate_crc=True)
            except (McapError, ValueError) as exc:
                result.dropped_chunks += 1
                result.problem = f"chunk at byte {pos} skipped: {exc}"
                inner = []
            for item in inner:
                result.messages += isinstance(item, Message)
                yield item
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
            for item in _parse_inner(data[pos : body + length], allow_partial=False):
                result.messages += isinstance(item, Message)
                yield item
        pos = body + length


def _partial_chunk(record: bytes, result: ScanResult) -> Iterator[Any]:
    """The complete records at the start of a truncated chunk (uncompressed chunks only)."""
    header = 8 + 8 + 8 + 4
    if len(record) < header + 4:
        return
    (compression_length,) = struct.unpack_from("<I", record, header)
    offset = header + 4
    compression = record[offset : offset + compression_length].decode(errors="replace")
    offset += compression_length + 8  # compression string, then the u64 records length
    if compression:
        result.problem += f"; the truncated chunk is {compression}-compressed and is lost"
        return
    for item in _parse_inner(record[offset:], allow_partial=True):
        result.messages += isinstance(item, Message)
        yield item


def _schema_typestore_entry(schema: Schema) -> tuple[str, str]:
    """(msgdef text, rihs01 hash) of a schema, hashing through a rosbags type store."""
    text = schema.data.decode()
    typestore = get_typestore(Stores.EMPTY)
    if schema.encoding == "ros2msg":
        typestore.register(get_types_from_msg(text, schema.name))
    elif schema.encoding in ("ros2idl", "omgidl"):
        parts = text.split(_SEPARATOR)[1:] if text.startswith(_SEPARATOR + "IDL: ") else [text]
        for part in parts:
            idl = part.split("\n", 1)[1] if part.startswith("IDL: ") else part
            typestore.register(get_types_from_idl(idl))
    else:
        jazzy = jazzy_typestore()
        if schema.name not in jazzy.fielddefs:
            raise UserError(
                f"schema {schema.name!r} has encoding {schema.encoding!r} and no definition "
                "that ROS 2 Jazzy knows; cannot rewrite it"
            )
        msgdef, _ = jazzy.generate_msgdef(schema.name, ros_version=2)
        return msgdef, jazzy.hash_rihs01(schema.name)
    return text, typestore.hash_rihs01(schema.name)


@dataclass
class RepairReport:
    """What ``repair`` recovered."""

    output: Path
    scans: list[ScanResult] = field(default_factory=list)
    topics: dict[str, int] = field(default_factory=dict)

    @property
    def messages(self) -> int:
        return sum(self.topics.values())


def repair_sources(path: Path) -> list[Path]:
    """The MCAP files of a (possibly unfinished) bag, in recording order.

    An unfinished ``seeknet record`` bag keeps the file being written in a sub-directory
    ``<bag>/<bag>_<i>/``; those are included after the finished files.
    """
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise UserError(f"{path}: no such bag")
    files = sorted(path.glob("*.mcap")) + sorted(path.glob("*/*.mcap"))
    if not files:
        raise UserError(f"{path}: no .mcap file to repair")
    return files


def repair(source: str | Path, output: str | Path) -> RepairReport:
    """Recover every complete message of ``source`` into a new bag directory ``output``.

    Raises:
        UserError: ``output`` exists, or ``source`` holds no MCAP data.
    """
    source, output = Path(source), Path(output)
    if output.exists():
        raise UserError(f"{output}: exists already; choose another output with -o")
    report = RepairReport(output)
    writer = Writer(output, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connections: dict[tuple[str, str, str], Any] = {}
    try:
        for file in repair_sources(source):
            scan = ScanResult(file)
            report.scans.append(scan)
            schemas: dict[int, Schema] = {}
            channels: dict[int, Channel] = {}
            for record in scan_mcap(file, scan):
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                else:
                    channel = channels.get(record.channel_id)
                    if channel is None or channel.schema_id not in schemas:
                        scan.problem = f"message on unknown channel {record.channel_id} skipped"
                        continue
                    schema = schemas[channel.schema_id]
                    qos_text = channel.metadata.get("offered_qos_profiles", "")
                    key = (channel.topic, schema.name, qos_text)
                    if key not in connections:
                        msgdef, rihs01 = _schema_typestore_entry(schema)
                        connections[key] = writer.add_connection(
                            channel.topic,
                            schema.name,
                            msgdef=msgdef,
                            rihs01=rihs01,
                            serialization_format=channel.message_encoding,
                            offered_qos_profiles=parse_qos(qos_text) if qos_text else [],
                        )
                    writer.write(connections[key], record.log_time, record.data)
                    report.topics[channel.topic] = report.topics.get(channel.topic, 0) + 1
    except BaseException:
        writer.close()
        shutil.rmtree(output, ignore_errors=True)  # no half-written bag in the way of a rerun
        raise
    writer.close()
    if not report.topics:
        shutil.rmtree(output, ignore_errors=True)  # an empty bag is no repair
        details = "; ".join(f"{s.path}: {s.problem or 'no messages'}" for s in report.scans)
        raise UserError(f"{source}: no complete message could be recovered ({details})")
    return report


# ---------------------------------------------------------------- CLI


def _qos_words(summary: TopicSummary) -> str:
    if not summary.qos:
        return "qos unknown"
    reliability = "reliable" if summary.reliable else "best_effort"
    durability = "transient_local" if summary.transient_local else "volatile"
    return f"{reliability}, {durability}"


def format_info(bag: Bag) -> str:
    """A ``ros2 bag info``-like summary."""
    duration = max(0, bag.end_ns - bag.start_ns) * 1e-9 if bag.message_count else 0.0
    lines = [
        f"Files:      {', '.join(str(f) for f in bag.files)}",
        f"Duration:   {duration:.3f} s",
        f"Start:      {bag.start_ns * 1e-9:.6f} s" if bag.message_count else "Start:      -",
        f"End:        {bag.end_ns * 1e-9:.6f} s" if bag.message_count else "End:        -",
        f"Messages:   {bag.message_count}",
        "Topics:",
    ]
    topics = bag.topics
    width = max((len(t) for t in topics), default=0)
    for summary in topics.values():
        lines.append(
            f"  {summary.name:<{width}}  {summary.msgtype:<34} {summary.count:>8}  "
            f"{_qos_words(summary)}" + ("" if summary.has_definition else "  (unknown type)")
        )
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    info = sub.add_parser("info", help="print files, duration, topics, counts and QoS of a bag")
    info.add_argument("bag", type=Path, help="rosbag2 directory or .mcap file")
    fix = sub.add_parser(
        "repair", help="recover the complete messages of a truncated bag (after SIGKILL)"
    )
    fix.add_argument("bag", type=Path, help="rosbag2 directory or .mcap file")
    fix.add_argument(
        "-o",
        "--output",
        type=Path,
        default=None,
        help="new bag directory (default <bag>_repaired)",
    )


def run(args: argparse.Namespace) -> int:
    if args.action == "info":
        with Bag(args.bag) as bag:
            print(format_info(bag))
        return 0
    output = args.output or args.bag.with_name(args.bag.name.removesuffix(".mcap") + "_repaired")
    report = repair(args.bag, output)
    for scan in report.scans:
        state = "complete" if scan.complete else f"truncated: {scan.problem}"
        print(f"{scan.path}: {scan.messages} messages recovered ({state})")
    for topic, count in sorted(report.topics.items()):
        print(f"  {topic}: {count}")
    print(f"wrote {report.messages} messages to {report.output}")
    return 0
