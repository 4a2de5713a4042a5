"""Input subscriptions that follow their publishers' reliability (``seeknet_ros.qos``)."""

from __future__ import annotations

import pytest
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image

from seeknet_ros.qos import MatchedSubscription


def test_auto_follows_the_publishers_and_fixed_modes_stay(ros_context, executor, spin):
    node = rclpy.create_node("qos_test_subscriber", context=ros_context)
    talker = rclpy.create_node("qos_test_publisher", context=ros_context)
    executor.add_node(node)
    executor.add_node(talker)
    received = []
    auto = MatchedSubscription(node, Image, "camera/image_raw", received.append)
    fixed = MatchedSubscription(node, Image, "camera/image_raw", received.append, "reliable")
    assert auto.reliability == ReliabilityPolicy.BEST_EFFORT  # no publisher yet: hears any
    assert fixed.reliability == ReliabilityPolicy.RELIABLE
    reliable = talker.create_publisher(Image, "camera/image_raw", QoSProfile(depth=5))
    assert spin(executor, lambda: auto.reliability == ReliabilityPolicy.RELIABLE, 5.0)
    assert spin(executor, lambda: reliable.get_subscription_count() == 2, 5.0)
    reliable.publish(Image(height=2, width=2, encoding="mono8", step=2, data=bytes(4)))
    assert spin(executor, lambda: len(received) == 2, 5.0)  # both subscriptions got it
    talker.destroy_publisher(reliable)  # a driver restarting: the subscription stays reliable
    assert spin(executor, lambda: not node.get_publishers_info_by_topic("/camera/image_raw"), 5.0)
    # Spinning past a re-check (1 s) does not turn it best effort.
    assert not spin(executor, lambda: auto.reliability != ReliabilityPolicy.RELIABLE, 1.5)
    talker.create_publisher(Image, "camera/image_raw", qos_profile_sensor_data)
    assert spin(executor, lambda: auto.reliability == ReliabilityPolicy.BEST_EFFORT, 5.0)
    assert fixed.reliability == ReliabilityPolicy.RELIABLE
    auto.destroy()
    fixed.destroy()
    assert node.get_subscriptions_info_by_topic("/camera/image_raw") == []
    with pytest.raises(ValueError, match="reliability must be one of"):
        MatchedSubscription(node, Image, "camera/image_raw", received.append, "sometimes")
