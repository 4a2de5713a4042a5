"""The recorder node in-process: QoS matching, discovery of late topics, every message kept."""

from __future__ import annotations

import errno
import math
import signal
import subprocess

import numpy as np
import pytest
import rclpy
from mcap_ros2.reader import read_ros2_messages
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import String

from seeknet_core.config import ConfigError
from seeknet_ros import bag as bagmod
from seeknet_ros.record import RecordConfig, Recorder, record, subscription_qos

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_subscription_qos_follows_the_publishers():
    reliable = QoSProfile(depth=10)
    best_effort = qos_profile_sensor_data
    assert subscription_qos([reliable], 5).reliability == ReliabilityPolicy.RELIABLE
    assert subscription_qos([reliable, best_effort], 5).reliability == (
        ReliabilityPolicy.BEST_EFFORT
    )
    assert subscription_qos([LATCHED], 5).durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert subscription_qos([LATCHED, reliable], 5).durability == DurabilityPolicy.VOLATILE


def test_records_best_effort_images_latched_strings_and_late_topics(
    tmp_path, ros_context, executor, spin
):
    talker = Node("bag_test_talker", namespace="robot_0", context=ros_context)
    image_pub = talker.create_publisher(Image, "camera/image_raw", qos_profile_sensor_data)
    latched_pub = talker.create_publisher(String, "mission", LATCHED)
    latched_pub.publish(String(data="latched before the recorder started"))
    out = tmp_path / "rec"
    config = RecordConfig(
        output=str(out),
        topics=("camera/image_raw", "mission", "late"),
        discovery_period=0.1,
    )
    recorder = Recorder(config, namespace="robot_0", context=ros_context)
    executor.add_node(talker)
    executor.add_node(recorder)
    assert spin(executor, lambda: len(recorder.subscriptions_by_topic) == 2, timeout=10.0)
    late_pub = talker.create_publisher(String, "late", 10)
    assert spin(executor, lambda: "/robot_0/late" in recorder.subscriptions_by_topic, 10.0)
    # Let the new subscriptions match before publishing; then count what arrives.
    assert spin(
        executor,
        lambda: image_pub.get_subscription_count() >= 1 and late_pub.get_subscription_count() >= 1,
        10.0,
    )
    frame = np.arange(4 * 6 * 3, dtype=np.uint8).reshape(4, 6, 3)
    for i in range(20):
        msg = Image(height=4, width=6, encoding="rgb8", step=18, data=frame.tobytes())
        msg.header.stamp.sec = i
        image_pub.publish(msg)
        late_pub.publish(String(data=f"late {i}"))
        spin(executor, lambda: False, timeout=0.01)
    counts = recorder.bag.counts
    assert spin(
        executor,
        lambda: counts["/robot_0/late"] == 20 and counts["/robot_0/camera/image_raw"] >= 15,
        10.0,
    )
    executor.remove_node(recorder)
    summary = recorder.close()
    recorder.destroy_node()
    assert str(out) in summary
    with bagmod.Bag(out) as bag:
        topics = bag.topics
        assert not topics["/robot_0/camera/image_raw"].reliable  # best-effort publisher kept
        assert topics["/robot_0/mission"].transient_local
        late = [bag.deserialize(m).data for m in bag.messages(["/robot_0/late"])]
    assert late == [f"late {i}" for i in range(20)]
    mission = list(read_ros2_messages(str(out / "rec_0.mcap"), topics=["/robot_0/mission"]))
    assert [m.ros_msg.data for m in mission] == ["latched before the recorder started"]
    images = list(
        read_ros2_messages(str(out / "rec_0.mcap"), topics=["/robot_0/camera/image_raw"])
    )
    assert len(images) == counts["/robot_0/camera/image_raw"]
    assert bytes(images[0].ros_msg.data) == frame.tobytes()


def test_record_config_errors_name_the_field():
    with pytest.raises(ConfigError, match="topics: name the topics"):
        RecordConfig(output="x")
    with pytest.raises(ConfigError, match="exclude: invalid regular expression"):
        RecordConfig(output="x", all_topics=True, exclude="(")
    with pytest.raises(ConfigError, match="max_bag_size"):
        RecordConfig(output="x", all_topics=True, max_bag_size=-1)
    with pytest.raises(ConfigError, match=r"topics: Invalid topic name.*'bad topic!!'"):
        RecordConfig(output="x", topics=("bad topic!!",))
    for period in (math.nan, math.inf, 1e12):
        with pytest.raises(ConfigError, match="discovery_period / flush_period"):
            RecordConfig(output="x", all_topics=True, discovery_period=period)


def test_all_topics_with_exclude(tmp_path, ros_context, executor, spin):
    talker = Node("bag_test_all", namespace="robot_9", context=ros_context)
    keep = talker.create_publisher(String, "keep", 10)
    talker.create_publisher(String, "skip_me", 10)
    config = RecordConfig(
        output=str(tmp_path / "all"), all_topics=True, exclude="skip_me", discovery_period=0.1
    )
    recorder = Recorder(config, context=ros_context)
    executor.add_node(talker)
    executor.add_node(recorder)
    assert spin(executor, lambda: "/robot_9/keep" in recorder.subscriptions_by_topic, 10.0)
    assert spin(executor, lambda: keep.get_subscription_count() >= 1, 10.0)
    keep.publish(String(data="kept"))
    assert spin(executor, lambda: recorder.bag.counts["/robot_9/keep"] == 1, 10.0)
    assert "/robot_9/skip_me" not in recorder.subscriptions_by_topic
    executor.remove_node(recorder)
    recorder.close()
    recorder.destroy_node()
    with bagmod.Bag(tmp_path / "all") as bag:
        assert "/robot_9/skip_me" not in bag.topics
        assert [bag.deserialize(m).data for m in bag.messages(["/robot_9/keep"])] == ["kept"]


@pytest.mark.timeout(60)
def test_a_second_sigint_while_the_bag_closes_leaves_it_whole(
    tmp_path, ros_context, executor, spin, cli_process
):
    """``timeout -s INT`` signals the recorder and then its process group: the second SIGINT
    landed inside the close and left the last file unfinished, missing from metadata.yaml."""
    talker = Node("bag_test_twice", context=ros_context)
    pub = talker.create_publisher(String, "/bag_test/twice", 10)
    sent = iter(range(10**6))
    talker.create_timer(0.01, lambda: pub.publish(String(data=str(next(sent)))))
    executor.add_node(talker)
    out = tmp_path / "rec"
    process = cli_process("record", "-o", str(out), "/bag_test/twice", "--max-bag-duration",
                          "0.3", stderr=subprocess.PIPE)  # fmt: skip
    assert spin(executor, lambda: len(list(out.glob("rec_*.mcap"))) >= 2, timeout=30.0)
    process.send_signal(signal.SIGINT)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=30)
    assert process.returncode == 0 and "wrote" in err, err
    info = bagmod.read_metadata(out / "metadata.yaml")
    assert sorted(info["relative_file_paths"]) == sorted(p.name for p in out.rglob("*.mcap"))
    with bagmod.Bag(out) as bag:
        received = [int(bag.deserialize(m).data) for m in bag.messages()]
    assert len(received) == info["message_count"] > 0
    assert received == list(range(received[0], received[0] + len(received)))


@pytest.mark.parametrize("messages", [0, 2])
def test_a_recording_that_fails_keeps_its_bag_only_if_it_holds_messages(
    tmp_path, monkeypatch, capsys, messages
):
    def failing_spin(recorder):
        recorder.bag.add_topic("/chatter", "std_msgs/msg/String", [])
        for i in range(messages):
            recorder.bag.write("/chatter", i, serialize_message(String(data=f"m{i}")))
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(rclpy, "spin", failing_spin)
    out = tmp_path / "rec"
    with pytest.raises(OSError):
        record(RecordConfig(output=str(out), topics=("/chatter",)))
    err = capsys.readouterr().err
    if messages:
        assert f"kept {out}: 2 messages" in err
        with bagmod.Bag(out) as bag:
            assert [bag.deserialize(m).data for m in bag.messages()] == ["m0", "m1"]
    else:
        assert f"removed {out}" in err
        assert not out.exists()  # the same command runs again


def test_a_recorder_that_fails_to_start_leaves_no_bag(tmp_path, monkeypatch):
    def failing_timer(*args, **kwargs):
        raise RuntimeError("no timer")

    monkeypatch.setattr(Recorder, "create_timer", failing_timer)
    out = tmp_path / "rec"
    with pytest.raises(RuntimeError, match="no timer"):
        record(RecordConfig(output=str(out), topics=("/chatter",)))
    assert not out.exists()
