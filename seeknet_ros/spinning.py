"""Stopping a node cleanly on Ctrl-C / SIGTERM, shared by every console script."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException


@contextlib.contextmanager
def stopping_on_signal(context: Context | None = None) -> Iterator[None]:
    """Treat a stop by SIGINT/SIGTERM inside the block (start-up and spin) as clean.

    rclpy's signal handlers shut the context down; whatever rcl call was running then (a take,
    a publish, a rosout log line of a node still starting) raises ``RuntimeError``. Raised after
    the context went down it is a clean stop; raised while the context is ok it is a bug and
    propagates. ``context``: the one the signal shuts down (default: rclpy's global one).
    """
    try:
        yield
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok(context=context):
            raise
