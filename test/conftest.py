"""Session-wide test environment: DDS on loopback and a ROS domain of this session's own.

Set before anything imports rclpy, so every in-process node and every child process the tests
start inherits them.
"""

import os
import random

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
if "SEEKNET_TEST_DOMAIN_ID" in os.environ:
    os.environ["ROS_DOMAIN_ID"] = os.environ["SEEKNET_TEST_DOMAIN_ID"]
else:
    # Domains 1-100 are valid with localhost discovery; the pid spreads parallel sessions.
    os.environ["ROS_DOMAIN_ID"] = str(random.Random(os.getpid()).randint(1, 100))
