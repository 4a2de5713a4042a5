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


@pytest.fixture(scope="session")
def tiny_segmenter(tmp_path_factory):
    """A small untrained segmenter checkpoint (128x96 input) that calls every pixel a person,
    so that with score threshold 0 it outputs detections: for tests of the plumbing, not of
    the model."""
    import numpy as np
    import torch

    from seeknet_core.perception.inference import save_checkpoint
    from seeknet_core.perception.model import Box2PixNet, NetworkConfig

    torch.manual_seed(0)
    priors = np.array([[6, 14], [12, 30], [20, 50]] * 7, np.float32)
    net = Box2PixNet(NetworkConfig(width_multiplier=0.25, decoder_channels=8), priors)
    with torch.no_grad():
        net.amodal_template.fill_(1.0)
        net.pixel_head[1].bias.copy_(torch.tensor([0.0, 0.5, 0.0, 0.0]))  # person everywhere
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    save_checkpoint(path, net.eval(), {
        "network": {"width_multiplier": 0.25, "decoder_channels": 8, "num_priors": 21,
                    "offset_scale": 32.0},
        "input_size": [128, 96], "priors": priors.tolist(), "training": {}, "metrics": {},
    })  # fmt: skip
    return path
