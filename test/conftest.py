"""Session-wide test environment: DDS on loopback and a ROS domain of this session's own.

Set before anything imports rclpy, so every in-process node and every child process the tests
start inherits them.
"""

import gc
import os
import random

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
if "SEEKNET_TEST_DOMAIN_ID" in os.environ:
    os.environ["ROS_DOMAIN_ID"] = os.environ["SEEKNET_TEST_DOMAIN_ID"]
else:
    # Domains 1-100 are valid with localhost discovery; the pid spreads parallel sessions.
    os.environ["ROS_DOMAIN_ID"] = str(random.Random(os.getpid()).randint(1, 100))


@pytest.fixture(autouse=True)
def collect_ros_leftovers(request):
    """Garbage-collect after each in-process ROS test (test/ros), where no rcl call is running.

    An rclpy object that a test leaves to the collector (a node, a context) would otherwise be
    destroyed at some allocation of a later test, possibly in the middle of an rcl call, which
    can hang (docs/system.md). The package's nodes and contexts free themselves at once; this
    is the safety net for the tests' own objects. What survives is frozen out of later
    collections, so each one scans only what the last test made (a full collection of this
    process, torch and all, takes about 0.2 s).
    """
    yield
    if request.node.path.parent.name == "ros":
        gc.collect()
        gc.freeze()
