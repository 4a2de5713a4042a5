"""Large images across processes: a reliable 640x480 camera reaches the segmentation node whole.

Fast DDS sends a sample larger than its 512 KB shared-memory segment over UDP in fragments;
delivered best effort, most such samples were lost (4 of 30 frames of a reliable 640x480
camera gave detections when the node subscribed with sensor-data QoS). The node now subscribes
reliable when the camera's publishers are (``seeknet_ros.qos``), and its outputs are reliable.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from seeknet_ros.spinning import BackgroundNode

pytestmark = pytest.mark.slow
FRAMES = 12


class Camera(BackgroundNode):
    """A typical driver (reliable publisher) and a reliable listener of the node's outputs."""

    def __init__(self) -> None:
        from rclpy.qos import QoSProfile
        from sensor_msgs.msg import Image, PointCloud2

        super().__init__("large_image_camera")
        self.lock = threading.Lock()
        reliable = QoSProfile(depth=10)
        self.publisher = self.node.create_publisher(Image, "/cam/camera/image_raw", reliable)
        self.received: dict[str, set[int]] = {"detections": set(), "amodal_masks": set()}
        for name, msg_type in (("detections", PointCloud2), ("amodal_masks", Image)):
            self.node.create_subscription(
                msg_type, f"/cam/seeknet/{name}", self._keep(name), reliable
            )
        self.start()

    def _keep(self, name: str):
        def callback(msg) -> None:
            with self.lock:
                self.received[name].add(msg.header.stamp.sec)

        return callback

    def subscribed_reliably(self) -> bool:
        from rclpy.qos import ReliabilityPolicy

        infos = self.node.get_subscriptions_info_by_topic("/cam/camera/image_raw")
        return bool(infos) and all(
            i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos
        )


def test_a_reliable_640x480_camera_loses_no_frame(tiny_segmenter):
    from sensor_msgs.msg import Image

    node = subprocess.Popen(
        [sys.executable, "-m", "seeknet_ros.segmentation_node", "--ros-args",
         "-r", "__ns:=/cam", "-p", f"checkpoint:={tiny_segmenter}", "-p", "score_threshold:=0.0"],
        env=dict(os.environ),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    camera = Camera()
    try:
        deadline = time.monotonic() + 60.0
        while not camera.subscribed_reliably():
            assert node.poll() is None, node.stderr.read()
            assert time.monotonic() < deadline, "the node never subscribed reliable"
            time.sleep(0.2)
        pixels = np.random.default_rng(0).integers(0, 256, (480, 640, 3), np.uint8)
        for i in range(FRAMES):
            msg = Image(height=480, width=640, encoding="rgb8", step=640 * 3)
            msg.header.stamp.sec, msg.header.frame_id = 100 + i, "cam"
            msg.data = pixels.tobytes()  # 921,600 bytes: above the 512 KB segment
            camera.publisher.publish(msg)
            time.sleep(0.4)  # time to process each: newest-frame-only drops none
        time.sleep(2.0)
        with camera.lock:
            received = {name: len(stamps) for name, stamps in camera.received.items()}
        assert received == {"detections": FRAMES, "amodal_masks": FRAMES}
    finally:
        camera.close()
        node.terminate()
        node.wait(timeout=20)
