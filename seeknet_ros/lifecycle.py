"""Running a lifecycle node without a lifecycle manager (there is none in this distribution)."""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.signals import SignalHandlerOptions

from seeknet_core.config import ConfigError

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
SPIN_PERIOD = 0.1  # seconds: how soon a stop signal is acted on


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
    """Create the node and spin it until Ctrl-C / SIGTERM, then take it through its lifecycle
    shutdown transition while the context is still up (the policy node stops the robot there:
    rclpy's own signal handler would shut the context down first, and nothing could be sent).

    With the node's ``autostart`` parameter true it is configured and activated first; a failed
    configure (e.g. a missing checkpoint, logged by the node) returns exit code 1.
    """
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in STOP_SIGNALS}
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = executor = None
    try:
        try:
            node = make_node()
        except ConfigError as exc:  # a parameter file's value of the wrong type
            print(f"{Path(sys.argv[0]).name}: bad parameter: {exc}", file=sys.stderr)
            return 2
        if node.get_parameter("autostart").value and not stop.is_set():
            if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                return 1
            node.trigger_activate()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set():  # the handler runs between two waits
            executor.spin_once(timeout_sec=SPIN_PERIOD)
        node.trigger_shutdown()
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
