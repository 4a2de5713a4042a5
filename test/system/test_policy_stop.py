"""A stopped policy node leaves the robot standing: its last cmd_vel is zero.

rclpy's signal handler shuts the context down before anything can be sent, so a node stopped
by SIGINT or SIGTERM while driving left its last command on the wire, and a base without a
cmd_vel timeout would have driven on. ``run_lifecycle_node`` now takes the node through its
shutdown transition first, where the policy node publishes zero.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from seeknet_ros import conversions
from seeknet_ros.spinning import BackgroundNode

pytestmark = pytest.mark.slow


class Robot(BackgroundNode):
    """Free space all around, odometry at the origin, a goal 3 m ahead; records cmd_vel."""

    def __init__(self) -> None:
        from geometry_msgs.msg import PoseStamped, Twist
        from nav_msgs.msg import Odometry
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import LaserScan

        super().__init__("policy_stop_robot")
        self.lock = threading.Lock()
        self.commands: list[tuple[float, float]] = []
        self.scan = self.node.create_publisher(LaserScan, "/r/scan", qos_profile_sensor_data)
        self.odom = self.node.create_publisher(Odometry, "/r/odom", 10)
        self.goal = self.node.create_publisher(PoseStamped, "/r/goal_pose", 10)
        self.node.create_subscription(Twist, "/r/cmd_vel", self._on_cmd, 10)
        self.node.create_timer(0.05, self._tick)
        self.start()

    def _on_cmd(self, msg) -> None:
        with self.lock:
            self.commands.append((msg.linear.x, msg.angular.z))

    def _tick(self) -> None:
        now = time.time()
        ranges = np.full(181, 8.0, np.float32)
        self.scan.publish(conversions.array_to_scan(
            ranges, conversions.make_header(now, "laser"), -math.pi / 2, math.pi / 180, 0.05,
            10.0))  # fmt: skip
        header = conversions.make_header(now, "odom")
        self.odom.publish(
            conversions.pose_velocity_to_odometry([0.0, 0.0, 0.0], [0.0, 0.0], header, "base_link")
        )
        goal = self.goal.msg_type(header=header)
        goal.pose = conversions.array_to_pose([3.0, 0.0, 0.0])
        self.goal.publish(goal)

    def last(self) -> tuple[float, float] | None:
        with self.lock:
            return self.commands[-1] if self.commands else None

    def driving(self) -> bool:
        last = self.last()
        return last is not None and last[0] > 0.0


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM])
def test_a_policy_stopped_while_driving_sends_zero_last(stop):
    node = subprocess.Popen(
        [sys.executable, "-m", "seeknet_ros.policy_node", "--ros-args", "-r", "__ns:=/r",
         "-p", "controller:=shortest_path"],
        env=dict(os.environ), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    robot = Robot()
    try:
        deadline = time.monotonic() + 60.0
        while not robot.driving():
            assert node.poll() is None, node.stderr.read()
            assert time.monotonic() < deadline, "the policy never drove"
            time.sleep(0.05)
        node.send_signal(stop)
        _, err = node.communicate(timeout=20)
        time.sleep(0.5)  # the last command's delivery
        assert node.returncode == 0, err
        assert "Traceback" not in err, err
        assert robot.last() == (0.0, 0.0)
    finally:
        robot.close()
        if node.poll() is None:
            node.kill()
            node.wait()
