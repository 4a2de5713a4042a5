"""Nodes and private contexts are freed when destroyed, not at a later garbage collection.

A participant or rcl node left to the collector is destroyed at whatever allocation triggers
it, in the middle of another node's rcl call; one such collection hung a whole CI run. With
the collector off, whatever is still visible in the ROS graph after ``destroy_node`` or
``close`` is what only the collector would have freed.
"""

from __future__ import annotations

import gc
import threading

import pytest
from rclpy.lifecycle import LifecycleNode
from rclpy.node import Node

from seeknet_ros.lifecycle import ManagedNode
from seeknet_ros.spinning import BackgroundNode


@pytest.fixture
def no_collection():
    gc.collect()
    gc.disable()
    yield
    gc.enable()


def _names(observer: Node) -> set[str]:
    return set(observer.get_node_names())


@pytest.mark.parametrize("cls, freed", [(ManagedNode, True), (LifecycleNode, False)])
def test_a_destroyed_lifecycle_node_leaves_the_graph_only_if_managed(
    ros_context, executor, spin, no_collection, cls, freed
):
    observer = Node("lifecycle_test_observer", context=ros_context)
    executor.add_node(observer)
    name = f"lifecycle_test_{cls.__name__.lower()}"
    node = cls(name, context=ros_context)
    assert spin(executor, lambda: name in _names(observer))
    node.destroy_node()
    assert spin(executor, lambda: name not in _names(observer), timeout=3.0) is freed
    del node
    gc.collect()  # rclpy's own LifecycleNode goes with the collection
    assert spin(executor, lambda: name not in _names(observer))


def test_background_node_spins_and_close_frees_node_and_context(
    ros_context, executor, spin, no_collection
):
    from std_msgs.msg import String

    observer = Node("background_test_observer", context=ros_context)
    executor.add_node(observer)
    background = BackgroundNode("background_test_node")
    heard: list[str] = []
    background.node.create_subscription(
        String, "background_test", lambda m: heard.append(m.data), 10
    )
    background.start()
    publisher = observer.create_publisher(String, "background_test", 10)
    assert spin(executor, lambda: publisher.get_subscription_count() == 1)
    publisher.publish(String(data="hello"))
    assert spin(executor, lambda: heard == ["hello"])
    background.close()
    assert "background_test_node" not in {t.name for t in threading.enumerate()}
    assert spin(executor, lambda: "background_test_node" not in _names(observer), timeout=3.0)
