"""Steps per wall second of the ``seeknet_sim`` node, publishing everything, as fast as it can.

Runs the node in-process at ``real_time_factor = 0`` on scenario 1 with 20 Hz physics
(``sim.dt = 0.05``), 10 Hz scans and 10 Hz cameras (320 x 240), for 1 and 2 robots, cameras
off and on, and prints one JSON line: steps per second for each case and the real-time factor
that rate allows (steps/s * dt). Nobody subscribes, so this is the node's own cost (World step,
sensors, message conversion, publishing), not DDS delivery.

    .venv/bin/python bench/sim_node_rate.py [--seconds 5]
"""

from __future__ import annotations

import argparse
import json
import os
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="wall seconds per case")
    args = parser.parse_args()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from sim_bridge.sim_node import SimNode

    dt = 0.05
    context = rclpy.Context()
    rclpy.init(context=context, args=["--ros-args", "--log-level", "warn"])
    result: dict[str, float] = {}
    try:
        for camera in (False, True):
            for robots in (1, 2):
                node = SimNode(
                    context=context,
                    parameter_overrides=[
                        Parameter("real_time_factor", value=0.0),
                        Parameter("robots", value=robots),
                        Parameter("sim.dt", value=dt),
                        Parameter("sim.camera.enabled", value=camera),
                    ],
                )
                executor = SingleThreadedExecutor(context=context)
                executor.add_node(node)
                start_steps, start = node.world.step_count, time.perf_counter()
                while time.perf_counter() - start < args.seconds:
                    executor.spin_once(timeout_sec=0.01)
                rate = (node.world.step_count - start_steps) / (time.perf_counter() - start)
                key = f"steps_per_s_{robots}_robot{'s' if robots > 1 else ''}"
                key += "_cameras" if camera else ""
                result[key] = round(rate, 1)
                result[key.replace("steps_per_s", "real_time_factor")] = round(rate * dt, 1)
                executor.remove_node(node)
                node.destroy_node()
                executor.shutdown()
    finally:
        rclpy.try_shutdown(context=context)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
