"""Spinning a node until Ctrl-C / SIGTERM, shared by every console script."""

from __future__ import annotations

import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node


def spin_until_shutdown(node: Node, executor: Executor | None = None) -> None:
    """Spin ``node`` (on ``executor`` if given) until SIGINT/SIGTERM shut the context down.

    A ``RuntimeError`` from a take or publish that raced the signal handler's shutdown is a
    clean stop; one raised while the context is still ok is a bug and propagates.
    """
    try:
        if executor is None:
            rclpy.spin(node)
        else:
            executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():
            raise
