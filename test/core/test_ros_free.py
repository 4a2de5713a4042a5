"""The ROS-free packages import with rclpy and every ROS interface package blocked.

Modules are discovered with ``pkgutil.walk_packages``, so a module added later is covered
without editing this test. Node modules (``*_node``, e.g. ``sim_bridge.sim_node``) are the only
ones allowed to import rclpy (docs/DESIGN.md) and are skipped.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

# Runs in a fresh interpreter: block the ROS packages first, then import every module.
_SCRIPT = textwrap.dedent(
    """
    import importlib, importlib.abc, json, pkgutil, sys, traceback

    ROS_PREFIXES = ("rclpy", "rcl_", "rosidl", "rmw", "rpyutils", "ament_index_python")
    ROS_NAMES = {"builtin_interfaces", "rosgraph_msgs", "std_srvs", "unique_identifier_msgs"}

    def is_ros(name):
        top = name.partition(".")[0]
        return (
            top in ROS_NAMES or top.startswith(ROS_PREFIXES)
            or top.endswith("_msgs") or top.endswith("_srvs") or top.endswith("_interfaces")
        )

    class BlockRos(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if is_ros(name):
                raise ModuleNotFoundError(f"{name} is blocked (ROS-free import test)", name=name)
            return None

    sys.modules["rclpy"] = None
    sys.meta_path.insert(0, BlockRos())

    probes = {}
    for probe in ("rclpy", "sensor_msgs.msg", "std_srvs.srv", "builtin_interfaces.msg"):
        try:
            importlib.import_module(probe)
            probes[probe] = "imported"
        except ImportError:
            probes[probe] = "blocked"

    imported, failed, skipped = [], {}, []
    for package_name in ("seeknet_core", "sim_bridge"):
        package = importlib.import_module(package_name)
        names = [package_name] + [
            info.name
            for info in pkgutil.walk_packages(
                package.__path__, package_name + ".", onerror=lambda name: None
            )
        ]
        for name in names:
            if name.rpartition(".")[2].endswith("_node"):
                skipped.append(name)
                continue
            try:
                importlib.import_module(name)
                imported.append(name)
            except BaseException:
                failed[name] = traceback.format_exc(limit=6)
    print(json.dumps({"probes": probes, "imported": imported, "failed": failed,
                      "skipped": skipped}))
    """
)


def test_core_and_simulator_import_without_ros():
    result = subprocess.run(
        [sys.executable, "-c", _SCRIPT],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert set(report["probes"].values()) == {"blocked"}, report["probes"]
    assert not report["failed"], "\n".join(
        f"{name} needs ROS:\n{trace}" for name, trace in report["failed"].items()
    )
    # The walk found the known modules (so an empty discovery cannot pass silently).
    for name in ("seeknet_core.config", "seeknet_core.records", "sim_bridge.entities"):
        assert name in report["imported"]
    assert "sim_bridge.sim_node" not in report["imported"]
