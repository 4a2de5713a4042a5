"""Running a lifecycle node without a lifecycle manager (there is none in this distribution)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import rclpy
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

from seeknet_core.config import ConfigError
from seeknet_ros.spinning import stopping_on_signal


class ManagedNode(LifecycleNode):
    """A ``LifecycleNode`` whose ``destroy_node`` frees everything it holds, at once.

    rclpy's ``LifecycleNode.destroy_node`` leaves its lifecycle state machine, which holds the
    rcl node and so the context's DDS participant, to the garbage collector. A collection can
    come at any later allocation, in the middle of another node's rcl call: one hung the whole
    test run in CI after the in-process ``perceive`` pipeline had finished (rclpy destroys the
    node's other entities eagerly for the same reason, ros2/build_cop#248).
    """

    # Said when a parameter change is refused because the node is configured.
    RECONFIGURE = "read in configure: deactivate and clean up the node, set it, configure again"

    def destroy_node(self) -> None:
        super().destroy_node()
        self._state_machine.destroy_when_not_in_use()

    def is_unconfigured(self) -> bool:
        """In the lifecycle's unconfigured state (parameters not yet read, or cleaned up)."""
        return self._state_machine.current_state[1] == "unconfigured"


def run_lifecycle_node(make_node: Callable[[], LifecycleNode], args: list[str] | None) -> int:
    """Create the node and spin it until Ctrl-C / SIGTERM.

    With the node's ``autostart`` parameter true it is configured and activated first; a failed
    configure (e.g. a missing checkpoint, logged by the node) returns exit code 1.
    """
    rclpy.init(args=args)
    node = None
    try:
        with stopping_on_signal():  # a signal can land while the node still starts
            try:
                node = make_node()
            except ConfigError as exc:  # a parameter file's value of the wrong type
                print(f"{Path(sys.argv[0]).name}: bad parameter: {exc}", file=sys.stderr)
                return 2
            if node.get_parameter("autostart").value:
                if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                    return 1
                node.trigger_activate()
            rclpy.spin(node)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
