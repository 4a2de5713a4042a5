"""Test node: publishes a 4x6 rgb8 sensor_msgs/Image on ``camera/image_raw`` at 20 Hz.

Each image's ``header.frame_id`` carries its sequence number so that a test can tell which
frames a recorder kept. Parameter ``crash_after`` (seconds, 0 = never) makes it exit with
code 3, for respawn tests.
"""

import sys
import time

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import Image


class ImageTalker(Node):
    def __init__(self) -> None:
        super().__init__("image_talker")
        self.crash_after = self.declare_parameter("crash_after", 0.0).value
        self.publisher = self.create_publisher(Image, "camera/image_raw", 10)
        self.sequence = 0
        self.started = time.monotonic()
        self.pixels = np.zeros((4, 6, 3), np.uint8)
        self.create_timer(0.05, self.tick)

    def tick(self) -> None:
        if self.crash_after and time.monotonic() - self.started > self.crash_after:
            sys.exit(3)
        msg = Image(height=4, width=6, encoding="rgb8", step=18)
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = str(self.sequence)
        self.pixels[:] = self.sequence % 256
        msg.data = self.pixels.tobytes()
        self.publisher.publish(msg)
        self.sequence += 1


def main() -> None:
    rclpy.init(args=sys.argv)
    node = ImageTalker()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
