"""In-process ROS test helpers: one rclpy context per session and a spin-until helper."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor


@pytest.fixture(scope="session")
def ros_context():
    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)
    context.destroy()  # its DDS participant ends here, not at the interpreter's exit


@pytest.fixture
def executor(ros_context):
    ex = SingleThreadedExecutor(context=ros_context)
    yield ex
    for node in list(ex.get_nodes()):
        ex.remove_node(node)
        node.destroy_node()
    ex.shutdown()


def spin_until(executor, condition: Callable[[], bool], timeout: float = 5.0) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout`` seconds pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=0.02)
    return condition()


@pytest.fixture
def spin():
    return spin_until


@pytest.fixture
def cli_process():
    """Start ``seeknet <args>`` as a child process (text pipes as asked); killed at teardown if
    the test left it running."""
    started: list[subprocess.Popen] = []

    def start(*args: str, **pipes) -> subprocess.Popen:
        process = subprocess.Popen([sys.executable, "-m", "seeknet_ros.cli", *args], text=True,
                                   **pipes)  # fmt: skip
        started.append(process)
        return process

    yield start
    for process in started:
        if process.poll() is None:
            process.kill()
            process.wait()
