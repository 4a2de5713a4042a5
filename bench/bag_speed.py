"""Bag throughput: recording over DDS, and offline perception of a recorded bag.

Prints one JSON line:

- ``record_mb_per_s``: payload megabytes (1e6 bytes) per second that ``seeknet_record`` wrote
  while a separate process published ``--width`` x ``--height`` rgb8 images (reliable QoS) as
  fast as it could; with ``recorded_fraction`` (recorded / published) beside it, since a
  recorder that falls behind loses messages rather than slowing the publisher;
- ``perceive_fps``: camera frames per second of ``seeknet perceive`` over a bag of the
  simulator's default scenario (``--sim-seconds`` of simulated time recorded first), or null
  with ``perceive_error`` saying why when the perception nodes are not installed.

All processes are started through ``seeknet_ros.launch.Launcher``, DDS on loopback.

    .venv/bin/python bench/bag_speed.py [--seconds 5] [--width 640 --height 480]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
HERE = Path(__file__).resolve()


def publisher_main(args: argparse.Namespace) -> int:
    """Child mode: publish images as fast as possible for ``args.seconds`` once matched."""
    import numpy as np
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import Image

    rclpy.init()
    node = Node("bag_speed_publisher")
    publisher = node.create_publisher(Image, "/bench/image", QoSProfile(depth=100))
    deadline = time.monotonic() + 30.0
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)  # let the recorder's reader finish matching
    msg = Image(height=args.height, width=args.width, encoding="rgb8", step=3 * args.width)
    pixels = np.random.default_rng(0).integers(0, 256, (args.height, args.width, 3), np.uint8)
    msg.data = pixels.tobytes()
    count = 0
    end = time.monotonic() + args.seconds
    while time.monotonic() < end:
        msg.header.frame_id = str(count)
        publisher.publish(msg)
        count += 1
    print(f"published {count}", flush=True)
    time.sleep(2.0)  # reliable delivery of the tail
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def measure_record(args: argparse.Namespace, tmp: Path) -> dict:
    from seeknet_ros.bag import Bag
    from seeknet_ros.launch import LaunchDescription, Launcher, NodeEntry

    out = tmp / "record_bench"
    log = io.StringIO()
    description = LaunchDescription(
        nodes=(
            NodeEntry(
                name="record",
                executable="seeknet_record",
                arguments=("-o", str(out), "/bench/image", "--discovery-period", "0.2"),
            ),
            NodeEntry(
                name="publisher",
                executable=sys.executable,
                arguments=(
                    str(HERE),
                    "--publisher",
                    "--seconds",
                    str(args.seconds),
                    "--width",
                    str(args.width),
                    "--height",
                    str(args.height),
                ),
            ),
        )
    )
    with Launcher(description, HERE.parent, stream=log) as launcher:
        publisher = launcher.process("publisher")
        launcher.wait_until(lambda: publisher.returncode is not None, args.seconds + 60)
    if "published " not in log.getvalue():
        raise SystemExit(f"the publisher did not finish; its log:\n{log.getvalue()}")
    published = int(log.getvalue().split("published ")[1].split()[0])
    with Bag(out) as bag:
        stamps, size = [], 0
        for message in bag.messages():
            stamps.append(message.timestamp)
            size += len(message.data)
    span = (max(stamps) - min(stamps)) * 1e-9
    return {
        "record_mb_per_s": round(size / span / 1e6, 1),
        "recorded_fraction": round(len(stamps) / published, 3),
        "record_messages": len(stamps),
        "record_image": f"{args.width}x{args.height} rgb8",
    }


def measure_perceive(args: argparse.Namespace, tmp: Path) -> dict:
    from seeknet_ros.demo import missing_nodes

    given = {"seeknet_segmentation"} if args.segmentation_checkpoint else set()
    missing = {
        exe: why
        for exe, why in missing_nodes().items()
        if exe in ("seeknet_segmentation", "seeknet_tracking") and exe not in given
    }
    if missing:
        reasons = "; ".join(f"{exe}: {why}" for exe, why in missing.items())
        return {"perceive_fps": None, "perceive_error": reasons}
    from seeknet_ros.demo import config_dir
    from seeknet_ros.launch import LaunchDescription, Launcher, NodeEntry
    from seeknet_ros.perceive import perceive

    bag = tmp / "sim_bag"
    log = io.StringIO()
    description = LaunchDescription(
        nodes=(
            NodeEntry(name="sim", executable="seeknet_sim", parameters=("sim.yaml",)),
            NodeEntry(
                name="record",
                executable="seeknet_record",
                arguments=("-o", str(bag), "/robot_0/camera/image_raw", "/robot_0/odom"),
            ),
        )
    )
    with Launcher(description, config_dir(), stream=log) as launcher:
        launcher.wait_until(lambda: "recording /robot_0/camera/image_raw" in log.getvalue(), 60)
        time.sleep(args.sim_seconds)
    seg_params = None
    if args.segmentation_checkpoint:
        seg_params = tmp / "segmentation.yaml"
        seg_params.write_text(
            "/**/seeknet_segmentation:\n  ros__parameters:\n"
            f"    checkpoint: {args.segmentation_checkpoint.resolve()}\n"
        )
    stats = perceive(bag, tmp / "perceived", segmentation_params=seg_params)
    return {
        "perceive_fps": round(stats.frames / stats.seconds, 1),
        "perceive_frames": stats.frames,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="publishing time, seconds")
    parser.add_argument("--width", type=int, default=640, help="image width, pixels")
    parser.add_argument("--height", type=int, default=480, help="image height, pixels")
    parser.add_argument(
        "--sim-seconds", type=float, default=8.0, help="wall seconds of simulator bag to perceive"
    )
    parser.add_argument(
        "--segmentation-checkpoint",
        type=Path,
        default=None,
        help="segmenter checkpoint for perceive instead of the packaged default",
    )
    parser.add_argument("--publisher", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.publisher:
        return publisher_main(args)
    with tempfile.TemporaryDirectory(prefix="seeknet_bag_speed_") as tmp:
        result = measure_record(args, Path(tmp))
        result.update(measure_perceive(args, Path(tmp)))
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
