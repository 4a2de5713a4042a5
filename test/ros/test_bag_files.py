"""Bag writing, reading and repair: bags written into tmp_path, read back by two readers.

The writer is the recorder's ``SplitBagWriter`` (rosbags ``Writer``, MCAP, metadata v9); the
independent readers are rosbags' ``AnyReader`` and ``mcap_ros2``. Also reads the rosbag2-written
bags of ``shared/data/bags`` (whose metadata.yaml QoS make rosbags read 0 messages when opened
as directories) and checks truncated files and unknown types.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.writer import Writer as McapWriter
from mcap_ros2.reader import read_ros2_messages
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import Image
from std_msgs.msg import String

from seeknet_core.errors import UserError
from seeknet_ros import bag as bagmod
from seeknet_ros.record import SplitBagWriter, merge_metadata

SHARED_BAGS = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "bags"
RESOURCES = SHARED_BAGS / "rosbag2_resources"


def _image(i: int) -> Image:
    msg = Image()
    msg.header.stamp.sec = 100 + i
    msg.header.frame_id = "camera_optical"
    msg.height, msg.width, msg.encoding, msg.step = 4, 6, "rgb8", 18
    msg.data = np.full((4, 6, 3), i, np.uint8).tobytes()
    return msg


def _write_bag(path: Path, n: int, max_bytes: int = 0, flush_each: bool = False) -> None:
    writer = SplitBagWriter(path, max_bytes=max_bytes, max_duration_ns=0)
    writer.add_topic("/robot_0/camera/image_raw", "sensor_msgs/msg/Image", [])
    writer.add_topic("/chatter", "std_msgs/msg/String", [])
    for i in range(n):
        writer.write("/robot_0/camera/image_raw", 1_000 + 10 * i, serialize_message(_image(i)))
        writer.write("/chatter", 1_005 + 10 * i, serialize_message(String(data=f"msg-{i:04d}")))
        if flush_each:
            writer.flush()
    writer.close()


def test_written_bag_reads_back_with_rosbags_and_mcap_ros2(tmp_path):
    out = tmp_path / "bag"
    _write_bag(out, 12)
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["message_count"] == 24
    assert info["relative_file_paths"] == ["bag_0.mcap"]
    # rosbags on the directory (metadata.yaml consistent with the MCAP)
    with AnyReader([out]) as reader:
        rows = [(c.topic, t, reader.deserialize(d, c.msgtype)) for c, t, d in reader.messages()]
    images = [m for topic, _, m in rows if topic == "/robot_0/camera/image_raw"]
    assert [int(m.header.stamp.sec) for m in images] == list(range(100, 112))
    assert bytes(images[5].data) == bytes([5]) * 72
    # mcap_ros2, an independent decoder of the same file
    decoded = list(read_ros2_messages(str(out / "bag_0.mcap"), topics=["/chatter"]))
    assert [m.ros_msg.data for m in decoded] == [f"msg-{i:04d}" for i in range(12)]
    assert [m.log_time_ns for m in decoded] == [1_005 + 10 * i for i in range(12)]


def test_split_by_size_lists_every_file_and_keeps_every_message(tmp_path):
    out = tmp_path / "split"
    _write_bag(out, 30, max_bytes=600)
    info = bagmod.read_metadata(out / "metadata.yaml")
    files = info["relative_file_paths"]
    assert len(files) > 2 and all((out / f).is_file() for f in files)
    assert sum(f["message_count"] for f in info["files"]) == 60 == info["message_count"]
    counts = {
        e["topic_metadata"]["name"]: e["message_count"] for e in info["topics_with_message_count"]
    }
    assert counts == {"/robot_0/camera/image_raw": 30, "/chatter": 30}
    with bagmod.Bag(out) as bag:
        stamps = [m.timestamp for m in bag.messages()]
    assert stamps == sorted(stamps) and len(stamps) == 60
    with AnyReader([out]) as reader:
        assert sum(1 for _ in reader.messages()) == 60


def test_merge_metadata_of_an_empty_part_keeps_start_and_duration():
    full = {
        "starting_time": {"nanoseconds_since_epoch": 50},
        "duration": {"nanoseconds": 10},
        "message_count": 2,
        "relative_file_paths": ["a.mcap"],
        "files": [{"path": "a.mcap"}],
        "topics_with_message_count": [
            {"topic_metadata": {"name": "/x", "type": "t/msg/T"}, "message_count": 2}
        ],
    }
    empty = {
        **full,
        "starting_time": {"nanoseconds_since_epoch": 2**63 - 1},
        "duration": {"nanoseconds": 0},
        "message_count": 0,
        "relative_file_paths": ["b.mcap"],
        "files": [{"path": "b.mcap"}],
        "topics_with_message_count": [
            {"topic_metadata": {"name": "/x", "type": "t/msg/T"}, "message_count": 0}
        ],
    }
    merged = merge_metadata([full, empty])
    assert merged["starting_time"]["nanoseconds_since_epoch"] == 50
    assert merged["duration"]["nanoseconds"] == 10
    assert merged["relative_file_paths"] == ["a.mcap", "b.mcap"]
    assert merged["topics_with_message_count"][0]["message_count"] == 2


@pytest.mark.parametrize(
    ("name", "counts"),
    [
        ("talker", {"/topic": 10, "/rosout": 10, "/parameter_events": 0}),
        ("convert_a", {"a_empty": 100, "b_basictypes": 50}),
        ("cdr_test", {"/test_topic": 3, "/array_topic": 4}),
    ],
)
def test_reads_rosbag2_written_bags(name, counts):
    with bagmod.Bag(RESOURCES / name) as bag:
        assert {t: s.count for t, s in bag.topics.items()} == counts
        seen: dict[str, int] = {}
        for message in bag.messages():
            seen[message.topic] = seen.get(message.topic, 0) + 1
            decoded = bag.deserialize(message)  # test_msgs: from the schemas in the MCAP
            assert decoded is not None
    assert seen == {t: c for t, c in counts.items() if c}


def test_talker_bag_content_and_qos():
    with bagmod.Bag(RESOURCES / "talker") as bag:
        strings = [bag.deserialize(m).data for m in bag.messages(["/topic"])]
        rosout = bag.topics["/rosout"]
    assert strings == [f"Hello, world! {i}" for i in range(10)]
    assert rosout.reliable and rosout.transient_local  # durability 1 in the v4 metadata


def test_plain_mcap_without_metadata(tmp_path):
    shutil.copy(RESOURCES / "talker" / "talker.mcap", tmp_path / "talker.mcap")
    with bagmod.Bag(tmp_path / "talker.mcap") as bag:
        assert bag.message_count == 20
    with bagmod.Bag(tmp_path) as bag:  # a directory of .mcap files, no metadata.yaml
        assert sum(1 for _ in bag.messages()) == 20


def test_missing_paths_give_clear_errors(tmp_path):
    with pytest.raises(UserError, match="no such bag"):
        bagmod.Bag(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError, match=r"no metadata\.yaml and no \.mcap"):
        bagmod.Bag(tmp_path / "empty")
    (tmp_path / "x.mcap").write_bytes(b"not an mcap file at all" * 4)
    with pytest.raises(UserError, match="bad magic"):
        bagmod.Bag(tmp_path / "x.mcap")


def _unique_offset(data: bytes, marker: bytes) -> int:
    assert data.count(marker) == 1
    return data.index(marker)


def test_truncated_file_gives_a_clear_error_and_repair_recovers_complete_messages(tmp_path):
    out = tmp_path / "bag"
    _write_bag(out, 10)  # one uncompressed chunk holds everything
    mcap_file = out / "bag_0.mcap"
    data = mcap_file.read_bytes()
    # Cut inside the message record that carries "msg-0006": /chatter keeps 0..5, images 0..6.
    cut = _unique_offset(data, b"msg-0006")
    mcap_file.write_bytes(data[:cut])
    with pytest.raises(UserError, match=r"truncated or damaged.*seeknet bag repair"):
        bagmod.Bag(out)
    report = bagmod.repair(out, tmp_path / "fixed")
    assert report.topics == {"/robot_0/camera/image_raw": 7, "/chatter": 6}
    assert not report.scans[0].complete
    fixed = tmp_path / "fixed"
    assert bagmod.read_metadata(fixed / "metadata.yaml")["message_count"] == 13
    decoded = list(read_ros2_messages(str(fixed / "fixed.mcap"), topics=["/chatter"]))
    assert [m.ros_msg.data for m in decoded] == [f"msg-{i:04d}" for i in range(6)]
    with AnyReader([fixed]) as reader:
        images = [
            reader.deserialize(d, c.msgtype)
            for c, _, d in reader.messages()
            if c.topic == "/robot_0/camera/image_raw"
        ]
    assert [bytes(m.data)[:1] for m in images] == [bytes([i]) for i in range(7)]


def _top_level_records(data: bytes) -> list[tuple[int, int]]:
    """(opcode, offset) of each top-level MCAP record (an independent, minimal parse)."""
    records, pos = [], 8
    while pos + 9 <= len(data):
        opcode, length = data[pos], int.from_bytes(data[pos + 1 : pos + 9], "little")
        records.append((opcode, pos))
        pos += 9 + length
    return records


def test_repair_of_flushed_chunks_cut_inside_a_chunk_header(tmp_path):
    out = tmp_path / "bag"
    _write_bag(out, 8, flush_each=True)  # one chunk per (image, string) pair
    mcap_file = out / "bag_0.mcap"
    data = mcap_file.read_bytes()
    chunks = [offset for opcode, offset in _top_level_records(data) if opcode == 0x06]
    assert len(chunks) == 8
    mcap_file.write_bytes(data[: chunks[5] + 20])  # pairs 0..4 are complete, pair 5 is not
    report = bagmod.repair(out, tmp_path / "fixed")
    assert report.topics == {"/robot_0/camera/image_raw": 5, "/chatter": 5}
    with bagmod.Bag(tmp_path / "fixed") as bag:
        assert bag.message_count == 10


def test_repair_of_an_unfinished_recording_directory(tmp_path):
    # What a SIGKILLed recorder leaves: the file in progress inside <bag>/<bag>_0/, no metadata.
    out = tmp_path / "bag"
    _write_bag(out, 4)
    unfinished = out / "bag_0"
    unfinished.mkdir()
    (out / "bag_0.mcap").rename(unfinished / "bag_0.mcap")
    (out / "metadata.yaml").unlink()
    report = bagmod.repair(out, tmp_path / "fixed")
    assert report.messages == 8 and report.scans[0].complete


def test_unknown_message_type_is_named(tmp_path):
    path = tmp_path / "unknown.mcap"
    with path.open("wb") as f:
        writer = McapWriter(f)
        writer.start(profile="ros2")
        # A schema that names its type but carries no definition (empty encoding and data).
        schema = writer.register_schema("my_pkg/msg/Mystery", "", b"")
        channel = writer.register_channel("/mystery", "cdr", schema)
        writer.add_message(channel, 5, b"\x00\x01\x00\x00", 5)
        writer.finish()
    with bagmod.Bag(path) as bag:
        assert not bag.topics["/mystery"].has_definition
        message = next(bag.messages())
        with pytest.raises(UserError, match="my_pkg/msg/Mystery"):
            bag.deserialize(message)
    with pytest.raises(UserError, match=r"my_pkg/msg/Mystery.*not installed"):
        bagmod.ros_message_class("my_pkg/msg/Mystery", "/mystery")


def test_ros_message_class_of_a_standard_type():
    assert bagmod.ros_message_class("sensor_msgs/msg/Image", "x") is Image


def test_bag_info_cli(tmp_path, capsys):
    from seeknet_ros.cli import main

    assert main(["bag", "info", str(RESOURCES / "talker")]) == 0
    out = capsys.readouterr().out
    assert "Messages:   20" in out and "/rosout" in out and "reliable, transient_local" in out
    assert main(["bag", "info", str(tmp_path / "none")]) == 2


def test_jazzy_typestore_is_the_rosbags_one():
    assert "sensor_msgs/msg/Image" in bagmod.jazzy_typestore().fielddefs
    assert (
        get_typestore(Stores.ROS2_JAZZY).hash_rihs01("std_msgs/msg/String").startswith("RIHS01_")
    )


def test_split_by_duration(tmp_path):
    writer = SplitBagWriter(tmp_path / "d", max_bytes=0, max_duration_ns=1_000_000_000)
    writer.add_topic("/chatter", "std_msgs/msg/String", [])
    for i in range(30):  # 0.0 .. 2.9 s
        writer.write("/chatter", i * 100_000_000, serialize_message(String(data=str(i))))
    writer.close()
    info = bagmod.read_metadata(tmp_path / "d" / "metadata.yaml")
    assert [f["message_count"] for f in info["files"]] == [10, 10, 10]
    with bagmod.Bag(tmp_path / "d") as bag:
        assert [bag.deserialize(m).data for m in bag.messages()] == [str(i) for i in range(30)]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("rosbag2_bagfile_information: 5\n", "must be a mapping"),
        ("rosbag2_bagfile_information:\n  relative_file_paths: 5\n", "must be a list"),
    ],
)
def test_metadata_of_the_wrong_shape_is_a_user_error(tmp_path, text, message):
    (tmp_path / "metadata.yaml").write_text(text)
    with pytest.raises(UserError, match=message):
        bagmod.read_metadata(tmp_path / "metadata.yaml")
    (tmp_path / "metadata.yaml").write_bytes(bytes(range(256)))
    with pytest.raises(UserError, match="not a text"):
        bagmod.read_metadata(tmp_path / "metadata.yaml")


def test_a_repair_that_recovers_nothing_leaves_no_bag_behind(tmp_path):
    (tmp_path / "random.mcap").write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(UserError, match="no complete message could be recovered"):
        bagmod.repair(tmp_path / "random.mcap", tmp_path / "fixed")
    assert not (tmp_path / "fixed").exists()  # so the same command can run again
