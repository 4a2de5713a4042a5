"""End-to-end latency: a camera frame's stamp -> the cmd_vel it caused, all nodes as processes.

Starts ``config/launch/sim_single.yaml`` (``--robots 2``: ``sim_multi.yaml``) through the
launcher (simulator, segmentation, tracking, policy: one process each, DDS on loopback) and a
probe node in this process that sends each robot its goal and listens, per robot, to
``camera/image_raw``, ``seeknet/tracks`` and ``cmd_vel``.

Matching (``cmd_vel`` is a Twist, it has no header): every perception and tracking output
carries the camera image's stamp ``S``, so the probe knows when frame ``S``'s tracks reached the
policy's input (``W_tracks(S)``, their arrival at the probe). The cmd_vel caused by ``S`` is
the first one that arrives after ``W_tracks(S)`` and before the next frame's tracks; frames
with none (the policy skipped them) are counted in ``frames_without_cmd``. The latency is that
cmd_vel's arrival minus ``W_image(S)``, the arrival of the camera image with stamp ``S`` at
the probe: publish-to-receive transport of the image is not counted, the rest (segmentation,
tracking, policy, three DDS hops) is.

Prints one JSON line: ``p50_ms``, ``p95_ms`` (over all robots' frames), ``fps`` (tracked
frames per second per robot, sustained over the measurement), ``robots``, and
``frames``/``frames_without_cmd``; ``perception_p50_ms`` is the image -> tracks part alone.
Target (issue 6): p95 <= 100 ms at 10 Hz with one robot.

    .venv/bin/python bench/latency.py [--robots 2] [--seconds 20]

``--segmentation-checkpoint`` / ``--policy-checkpoint`` replace the packaged defaults (e.g. an
untrained network of the default architecture, to time the graph before training finished).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import sys
import threading
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # before rclpy is imported

from seeknet_ros.spinning import BackgroundNode


class Probe(BackgroundNode):
    """Arrival times (monotonic s) of images and tracks by stamp, and of cmd_vel, per robot."""

    def __init__(self, goals: list) -> None:
        from geometry_msgs.msg import Twist
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import Image, PointCloud2

        from seeknet_ros.demo import send_goals

        super().__init__("seeknet_latency_probe")
        self.lock = threading.Lock()
        self.measuring = False
        n = len(goals)
        self.images: list[dict[int, float]] = [{} for _ in range(n)]
        self.tracks: list[dict[int, float]] = [{} for _ in range(n)]
        self.commands: list[list[float]] = [[] for _ in range(n)]
        self._keep = send_goals(self.node, goals)
        for i in range(n):
            ns = f"/robot_{i}"
            self.node.create_subscription(
                Image, f"{ns}/camera/image_raw", self._stamped(self.images[i]),
                qos_profile_sensor_data,
            )  # fmt: skip
            self.node.create_subscription(
                PointCloud2, f"{ns}/seeknet/tracks", self._stamped(self.tracks[i]), 50
            )
            self.node.create_subscription(
                Twist, f"{ns}/cmd_vel", lambda _m, i=i: self._command(i), 50
            )
        self.start()

    def _stamped(self, table: dict[int, float]):
        def callback(msg) -> None:
            now = time.monotonic()
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            with self.lock:
                if self.measuring:
                    table.setdefault(stamp, now)

        return callback

    def _command(self, index: int) -> None:
        now = time.monotonic()
        with self.lock:
            self.commands[index].append(now)
            if not self.measuring:
                del self.commands[index][:-1]  # keep the latest only, to know cmd_vel flows


def frame_latencies(
    images: dict[int, float], tracks: dict[int, float], commands: list[float]
) -> tuple[list[float], int]:
    """Latency (s) per frame with a caused cmd_vel, and the number of frames without one."""
    import bisect

    stamps = sorted(s for s in tracks if s in images)
    latencies, without = [], 0
    commands = sorted(commands)
    for k, stamp in enumerate(stamps):
        start = tracks[stamp]
        end = tracks[stamps[k + 1]] if k + 1 < len(stamps) else float("inf")
        j = bisect.bisect_right(commands, start)
        if j < len(commands) and commands[j] < end:
            latencies.append(commands[j] - images[stamp])
        else:
            without += 1
    return latencies, without


def main() -> int:
    import numpy as np

    from seeknet_ros.demo import (
        checkpoint_params,
        demo_description,
        missing_nodes,
        scenario_goals,
    )
    from seeknet_ros.launch import Launcher

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robots", type=int, default=1, choices=(1, 2))
    parser.add_argument("--seconds", type=float, default=20.0, help="measurement, wall seconds")
    parser.add_argument("--scenario", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--segmentation-checkpoint", type=Path, default=None)
    parser.add_argument("--policy-checkpoint", type=Path, default=None)
    args = parser.parse_args()
    params = checkpoint_params(args.segmentation_checkpoint, args.policy_checkpoint)
    missing = {
        m: why for m, why in missing_nodes().items() if "checkpoint" not in params.get(m, {})
    }
    if missing:
        reasons = "; ".join(f"{exe}: {why}" for exe, why in missing.items())
        print(json.dumps({"error": f"cannot run: {reasons}", "robots": args.robots}))
        return 1
    description, base_dir = demo_description(
        args.robots, args.scenario, args.seed, None, [], params
    )
    log = io.StringIO()
    probe = Probe(scenario_goals(args.scenario, args.seed, args.robots))
    launcher = Launcher(description, base_dir, stream=log)
    try:
        launcher.start()
        flowing = launcher.wait_until(lambda: all(probe.commands), timeout=120.0)
        if not flowing:
            print(log.getvalue()[-4000:], file=sys.stderr)
            print(json.dumps({"error": "no cmd_vel within 120 s", "robots": args.robots}))
            return 1
        launcher.wait_until(lambda: False, timeout=3.0)  # warm-up
        with probe.lock:
            probe.measuring = True
            for commands in probe.commands:
                commands.clear()
        started = time.monotonic()
        launcher.wait_until(lambda: False, timeout=args.seconds)
        with probe.lock:
            probe.measuring = False
            elapsed = time.monotonic() - started
            data = [
                (dict(probe.images[i]), dict(probe.tracks[i]), list(probe.commands[i]))
                for i in range(args.robots)
            ]
    finally:
        probe.close()
        launcher.stop()
    latencies, without, frames, perception = [], 0, 0, []
    for images, tracks, commands in data:
        values, skipped = frame_latencies(images, tracks, commands)
        latencies += values
        without += skipped
        frames += len(tracks)
        perception += [tracks[s] - images[s] for s in tracks if s in images]
    if not latencies:
        print(
            json.dumps({"error": "no frame could be matched to a cmd_vel", "robots": args.robots})
        )
        return 1
    ms = np.array(latencies) * 1e3
    print(
        json.dumps(
            {
                "p50_ms": round(float(np.percentile(ms, 50)), 1),
                "p95_ms": round(float(np.percentile(ms, 95)), 1),
                "fps": round(frames / elapsed / args.robots, 2),
                "robots": args.robots,
                "frames": frames,
                "frames_without_cmd": without,
                # image -> its tracks at the probe: segmentation, tracking and two DDS hops
                "perception_p50_ms": round(float(np.percentile(perception, 50)) * 1e3, 1),
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
