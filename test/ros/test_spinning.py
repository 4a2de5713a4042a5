"""The start-up / spin guard shared by the console scripts."""

from __future__ import annotations

import pytest
import rclpy
from rclpy.context import Context

from seeknet_ros.spinning import stopping_on_signal


def test_an_rcl_error_after_a_signal_is_a_clean_stop_but_not_before():
    context = Context()
    rclpy.init(context=context)
    try:
        with pytest.raises(RuntimeError, match="a bug"):
            with stopping_on_signal(context):
                raise RuntimeError("a bug: the context is still ok")
        rclpy.shutdown(context=context)  # what rclpy's SIGINT/SIGTERM handler does
        with stopping_on_signal(context):
            # the rosout publish of a node's start-up log line, racing that shutdown
            raise RuntimeError("Failed to publish log message to rosout: context is invalid")
    finally:
        rclpy.try_shutdown(context=context)
        context.destroy()
