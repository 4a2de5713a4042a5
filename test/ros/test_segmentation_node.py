"""The segmentation node in-process: image in -> labels, amodal masks, detections out."""

from __future__ import annotations

import numpy as np
import pytest
import rclpy
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image, PointCloud2

from seeknet_core.records import DETECTION_DTYPE
from seeknet_ros import conversions
from seeknet_ros.segmentation_node import SegmentationNode


@pytest.fixture
def checkpoint(tiny_segmenter):
    return tiny_segmenter


class Probe:
    def __init__(self, context) -> None:
        self.node = rclpy.create_node("segmentation_test_probe", context=context)
        qos = qos_profile_sensor_data
        self.image = self.node.create_publisher(Image, "camera/image_raw", qos)
        self.instances, self.masks, self.detections, self.debug = [], [], [], []
        self.node.create_subscription(Image, "seeknet/instances", self.instances.append, qos)
        self.node.create_subscription(Image, "seeknet/amodal_masks", self.masks.append, qos)
        self.node.create_subscription(
            PointCloud2, "seeknet/detections", self.detections.append, qos
        )

    def watch_debug(self) -> None:
        self.node.create_subscription(
            Image, "seeknet/debug_image", self.debug.append, qos_profile_sensor_data
        )

    def complete(self, n: int = 1) -> bool:
        return min(len(self.instances), len(self.masks), len(self.detections)) >= n


def _node(context, checkpoint, **params) -> SegmentationNode:
    overrides = [
        Parameter("checkpoint", value=str(checkpoint)),
        Parameter("score_threshold", value=0.0),
        Parameter("backend", value="onnx"),
    ]
    overrides += [Parameter(k, value=v) for k, v in params.items()]  # fmt: skip
    return SegmentationNode(context=context, parameter_overrides=overrides)


def _image(height=120, width=160, seconds=3.5):
    rng = np.random.default_rng(1)
    pixels = rng.integers(0, 255, (height, width, 3), dtype=np.uint8)
    header = conversions.make_header(seconds, "robot_0/camera_optical")
    return conversions.array_to_image(pixels, header, "rgb8"), pixels, header


def test_image_in_labels_masks_detections_out_with_the_same_stamp(
    ros_context, executor, spin, checkpoint
):
    node = _node(ros_context, checkpoint)
    assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
    probe = Probe(ros_context)
    executor.add_node(node)
    executor.add_node(probe.node)
    assert spin(executor, lambda: probe.image.get_subscription_count() > 0)
    msg, pixels, header = _image()
    probe.image.publish(msg)
    assert spin(executor, probe.complete, timeout=20.0)
    labels_msg, masks_msg, table_msg = probe.instances[0], probe.masks[0], probe.detections[0]
    for out in (labels_msg, masks_msg, table_msg):
        assert out.header.stamp == header.stamp and out.header.frame_id == header.frame_id
    labels = conversions.image_to_labels(labels_msg)
    assert labels.shape == (120, 160) and labels.dtype == np.uint16
    detections = conversions.table_to_records(table_msg, DETECTION_DTYPE)
    n = len(detections)
    assert n > 0 and detections["index"].tolist() == list(range(n))
    assert labels.max() <= n
    masks = conversions.image_to_masks(masks_msg, 120)
    assert masks.shape == (n, 120, 160)
    assert not np.any((labels == 1) & ~masks[0])  # visible pixels are part of the amodal mask
    assert probe.debug == []  # nobody subscribed: no debug image

    # A debug image appears once someone subscribes; bgr8 and mono8 work too.
    probe.watch_debug()
    assert spin(executor, lambda: node.outputs["debug"].get_subscription_count() > 0)
    bgr = conversions.array_to_image(pixels, conversions.make_header(4.0, "cam"), "bgr8")
    probe.image.publish(bgr)
    assert spin(executor, lambda: len(probe.debug) >= 1 and probe.complete(2), timeout=20.0)
    assert probe.debug[0].encoding == "rgb8" and probe.debug[0].height == 120
    mono = conversions.array_to_image(pixels[..., 0], conversions.make_header(5.0, "cam"), "mono8")
    probe.image.publish(mono)
    assert spin(executor, lambda: probe.complete(3), timeout=20.0)

    # Malformed and unsupported images are dropped without killing the node.
    bad = _image(seconds=6.0)[0]
    bad.data = bytes(10)
    probe.image.publish(bad)
    assert spin(executor, lambda: node.counts["malformed"] >= 1, timeout=20.0)
    depth = conversions.array_to_image(
        np.zeros((120, 160), np.uint16), conversions.make_header(7.0, "cam"), "mono16"
    )
    probe.image.publish(depth)
    assert spin(executor, lambda: node.counts["malformed"] >= 2, timeout=20.0)
    probe.image.publish(_image(seconds=8.0)[0])
    assert spin(executor, lambda: probe.complete(4), timeout=20.0)
    assert probe.instances[-1].header.stamp.sec == 8
    assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS


def test_missing_or_corrupt_checkpoint_fails_configure(ros_context, tmp_path, checkpoint):
    node = _node(ros_context, tmp_path / "nothing.pt")
    assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
    node.destroy_node()
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a checkpoint")
    corrupt.with_suffix(".json").write_text(checkpoint.with_suffix(".json").read_text())
    node = _node(ros_context, corrupt)
    assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
    node.destroy_node()
    node = _node(ros_context, checkpoint, input_width=100)  # not a multiple of 32
    assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
    # Set at run time, the same value is refused at once, with the reason.
    refused = node.set_parameters([Parameter("input_width", value=100)])[0]
    assert not refused.successful and "32" in refused.reason
    node.destroy_node()
    node = _node(ros_context, checkpoint, image_reliability="sometimes")
    assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
    node.destroy_node()
