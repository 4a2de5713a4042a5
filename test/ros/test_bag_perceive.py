"""``seeknet perceive`` on a bag written here: originals kept, perception topics added.

The segmentation outputs must equal the node's processing function on the same image, and the
tracks must equal a ``Tracker`` fed the same frames directly: the in-process tracking node run
in lock-step neither drops nor reorders a frame.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.interfaces import QosHistory
from sensor_msgs.msg import Image, PointCloud2

from seeknet_core.errors import UserError
from seeknet_core.perception.inference import Segmenter
from seeknet_core.perception.model import SegmenterConfig
from seeknet_core.records import DETECTION_DTYPE, TRACK_DTYPE
from seeknet_core.tracking import Tracker, TrackerConfig
from seeknet_ros.bag import Bag
from seeknet_ros.conversions import image_to_array, image_to_labels, table_to_records
from seeknet_ros.perceive import camera_namespaces, perceive
from seeknet_ros.record import SplitBagWriter

FRAMES = 6


@pytest.fixture
def checkpoint(tiny_segmenter):
    return tiny_segmenter


def _image(i: int) -> Image:
    rng = np.random.default_rng(i)
    pixels = rng.integers(0, 256, (96, 128, 3), np.uint8)
    pixels[20:80, 40 + 3 * i : 70 + 3 * i] = (200, 60, 60)  # a block that moves right
    msg = Image(height=96, width=128, encoding="rgb8", step=384, data=pixels.tobytes())
    msg.header.stamp.sec, msg.header.stamp.nanosec = 50, i * 100_000_000
    msg.header.frame_id = "robot_0/camera_optical"
    return msg


def _input_bag(path):
    writer = SplitBagWriter(path, 0, 0)
    writer.add_topic("/robot_0/camera/image_raw", "sensor_msgs/msg/Image", [])
    writer.add_topic("/robot_0/odom", "nav_msgs/msg/Odometry", [])
    writer.add_topic("/robot_0/seeknet/tracks", "sensor_msgs/msg/PointCloud2", [])  # replaced
    writer.add_topic("/robot_0/seeknet/debug_image", "sensor_msgs/msg/Image", [])  # dropped
    for i in range(FRAMES):
        t = 1_000_000_000 + i * 100_000_000
        odom = Odometry()
        odom.header.stamp.sec, odom.header.stamp.nanosec = 50, i * 100_000_000
        odom.pose.pose.position.x = 0.05 * i
        odom.pose.pose.orientation.w = 1.0
        writer.write("/robot_0/odom", t - 1, serialize_message(odom))
        writer.write("/robot_0/camera/image_raw", t, serialize_message(_image(i)))
        writer.write("/robot_0/seeknet/tracks", t + 1, serialize_message(PointCloud2()))
        writer.write("/robot_0/seeknet/debug_image", t + 1, serialize_message(Image()))
    writer.close()


def _params(tmp_path, checkpoint):
    seg = tmp_path / "seg.yaml"
    seg.write_text(
        "/**/seeknet_segmentation:\n  ros__parameters:\n"
        f"    checkpoint: {checkpoint}\n    score_threshold: 0.0\n    backend: torch\n"
    )
    track = tmp_path / "track.yaml"
    track.write_text("/**/seeknet_tracking:\n  ros__parameters:\n    queue_size: 5\n")
    return seg, track


@pytest.mark.timeout(120)
def test_perceive_adds_the_live_nodes_outputs(tmp_path, checkpoint):
    _input_bag(tmp_path / "in")
    seg, track = _params(tmp_path, checkpoint)
    stats = perceive(tmp_path / "in", tmp_path / "out", (), seg, track)
    assert stats.frames == FRAMES and stats.frames_without_tracks == 0
    with Bag(tmp_path / "out") as bag:
        topics = bag.topics
        out = {}
        for m in bag.messages():
            out.setdefault(m.topic, []).append(m)
    counts = {t: s.count for t, s in topics.items()}
    assert counts["/robot_0/camera/image_raw"] == FRAMES == counts["/robot_0/odom"]
    assert "/robot_0/seeknet/debug_image" not in counts  # the live overlay is not copied
    # Each output topic offers what the live node's publisher does: reliable, volatile,
    # keep-last 5 (segmentation) or 10 (tracking).
    for rel, depth in (("instances", 5), ("amodal_masks", 5), ("detections", 5), ("tracks", 10),
                       ("track_labels", 10), ("track_markers", 10)):  # fmt: skip
        summary = topics[f"/robot_0/seeknet/{rel}"]
        assert summary.count == FRAMES, rel
        assert [(q.history, q.depth) for q in summary.qos] == [(QosHistory.KEEP_LAST, depth)]
        assert summary.reliable and not summary.transient_local, rel
    # Timestamps: each output carries its source image's bag time and header stamp.
    image_times = [m.timestamp for m in out["/robot_0/camera/image_raw"]]
    assert [m.timestamp for m in out["/robot_0/seeknet/tracks"]] == image_times
    # Segmentation equals the node's function; tracks equal a Tracker fed the same frames.
    segmenter = Segmenter(SegmenterConfig(checkpoint=str(checkpoint), score_threshold=0.0,
                                          backend="torch"))  # fmt: skip
    tracker = Tracker(TrackerConfig())
    total_detections = 0
    for k, message in enumerate(out["/robot_0/camera/image_raw"]):
        image = deserialize_message(message.data, Image)
        result = segmenter(image_to_array(image))
        detections = table_to_records(
            deserialize_message(out["/robot_0/seeknet/detections"][k].data, PointCloud2),
            DETECTION_DTYPE,
        )
        np.testing.assert_array_equal(detections, result.detections)
        labels = image_to_labels(
            deserialize_message(out["/robot_0/seeknet/instances"][k].data, Image)
        )
        np.testing.assert_array_equal(labels, result.instance_labels)
        total_detections += len(detections)
        expected = tracker.update(
            result.detections, result.instance_labels, None, image_to_array(image),
            (0.05 * k, 0.0, 0.0),
        )  # fmt: skip
        tracks_msg = deserialize_message(out["/robot_0/seeknet/tracks"][k].data, PointCloud2)
        assert tracks_msg.header.stamp == image.header.stamp
        np.testing.assert_array_equal(table_to_records(tracks_msg, TRACK_DTYPE), expected.tracks)
    assert total_detections > 0  # the comparison compared something


@pytest.mark.timeout(120)
def test_perceive_frees_its_nodes_on_return(tmp_path, checkpoint, ros_context, executor, spin):
    """With the collector off, none of the pipeline's nodes is left in the graph afterwards."""
    import gc

    from rclpy.node import Node

    observer = Node("perceive_test_observer", context=ros_context)
    executor.add_node(observer)
    _input_bag(tmp_path / "in")
    seg, track = _params(tmp_path, checkpoint)
    private = f"/seeknet_perceive_{os.getpid()}"

    def pipeline_nodes():
        return [
            (ns, name) for name, ns in observer.get_node_names_and_namespaces()
            if ns.startswith(private)
        ]  # fmt: skip

    gc.collect()
    gc.disable()
    try:
        perceive(tmp_path / "in", tmp_path / "out", (), seg, track)
        assert spin(executor, lambda: not pipeline_nodes(), timeout=3.0), pipeline_nodes()
    finally:
        gc.enable()


@pytest.mark.timeout(120)
def test_a_node_that_cannot_start_leaves_no_output_bag(tmp_path, checkpoint):
    _input_bag(tmp_path / "in")
    _, track = _params(tmp_path, checkpoint)
    seg = tmp_path / "bad_seg.yaml"
    seg.write_text(
        "/**/seeknet_segmentation:\n  ros__parameters:\n"
        f"    checkpoint: {checkpoint}\n    max_detections: many\n"
    )
    with pytest.raises(UserError, match="max_detections"):
        perceive(tmp_path / "in", tmp_path / "out", (), seg, track)
    assert not (tmp_path / "out").exists()  # the same command runs again once fixed
    flat = tmp_path / "flat.yaml"  # parameters without their node and ros__parameters keys
    flat.write_text(f"checkpoint: {checkpoint}\n")
    with pytest.raises(UserError, match="not a ROS parameter file"):
        perceive(tmp_path / "in", tmp_path / "out", (), flat, track)


@pytest.mark.timeout(120)
def test_a_run_stopped_part_way_keeps_a_valid_partial_bag_and_says_so(
    tmp_path, checkpoint, monkeypatch, capsys
):
    import seeknet_ros.perceive as perceive_module

    _input_bag(tmp_path / "in")
    seg, track = _params(tmp_path, checkpoint)
    process = perceive_module._process_frame

    def fail_on_the_third(pipeline, executor, writer, message, image, out, stats):
        if stats.frames == 2:
            raise UserError("the disk filled up")
        process(pipeline, executor, writer, message, image, out, stats)

    monkeypatch.setattr(perceive_module, "_process_frame", fail_on_the_third)
    with pytest.raises(UserError, match="disk filled up"):
        perceive(tmp_path / "in", tmp_path / "out", (), seg, track)
    err = capsys.readouterr().err
    assert f"kept {tmp_path / 'out'}: the partial output, 2 frames" in err
    with Bag(tmp_path / "out") as bag:  # closed: metadata and an indexed MCAP
        counts = {t: s.count for t, s in bag.topics.items()}
    assert counts["/robot_0/seeknet/tracks"] == 2 and counts["/robot_0/camera/image_raw"] == 3


def test_camera_namespaces():
    class S:
        def __init__(self, t):
            self.msgtype = t

    topics = {
        "/robot_0/camera/image_raw": S("sensor_msgs/msg/Image"),
        "/camera/image_raw": S("sensor_msgs/msg/Image"),
        "/robot_0/ground_truth/instances": S("sensor_msgs/msg/Image"),
        "/robot_0/odom": S("nav_msgs/msg/Odometry"),
    }
    assert camera_namespaces(topics) == {
        "/robot_0/camera/image_raw": "/robot_0",
        "/camera/image_raw": "",
    }
    with pytest.raises(UserError, match="not a sensor_msgs/msg/Image"):
        camera_namespaces(topics, ["/robot_0/odom"])
    with pytest.raises(UserError, match="no sensor_msgs/msg/Image topic"):
        camera_namespaces({"/robot_0/odom": S("nav_msgs/msg/Odometry")})
