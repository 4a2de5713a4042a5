"""Stopping a node cleanly on Ctrl-C / SIGTERM, shared by every console script; a node spun on
a thread of its own; freeing a private context at once."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterable, Iterator

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node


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


@contextlib.contextmanager
def sigint_like_sigterm() -> Iterator[None]:
    """Inside the block, SIGINT stops rclpy as SIGTERM does, without ``KeyboardInterrupt``.

    Enter it before ``rclpy.init``: with SIGINT ignored at the Python level, rclpy's handler
    (which calls the handler it replaced only when that is a function) just shuts the context
    down, and the spin ends between two callbacks. A ``KeyboardInterrupt`` would land anywhere:
    half-way through a callback (a bag's file split), or, raised by a second SIGINT (``timeout
    -s INT`` signals the child, then its process group), half-way through the clean-up after
    the spin. A SIGINT before ``rclpy.init`` has installed its handler (well under a
    millisecond) is lost. Main thread only; the previous handler is back after the block.
    """
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def release_context(context: Context, executor: Executor, nodes: Iterable[Node]) -> None:
    """Destroy ``nodes`` and ``executor``, shut ``context`` down and free its DDS participant now.

    For a context that a process makes for itself beside others (``perceive``, the demo's
    monitor, tests). Left to the garbage collector, the participant lives on and is destroyed
    at some later allocation, in the middle of whatever rcl call runs then (see
    ``ManagedNode``); the executor's guard conditions and every node keep it in use until
    they are destroyed. A thread spinning ``executor`` must have stopped first.
    """
    executor.shutdown()
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown(context=context)
    context.destroy()


class BackgroundNode:
    """A node in a context of its own, spun on a daemon thread beside the caller's work (the
    demo's monitor, the probes of the latency bench and the graph test).

    Create its entities on ``self.node``, then ``start()``; ``close()`` stops the thread and
    frees the node, the executor and the participant at once. rclpy installs no signal
    handlers for this context: Ctrl-C reaches the caller as ``KeyboardInterrupt``.
    """

    def __init__(self, name: str) -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _spin(self) -> None:
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            pass  # close() shut the context down

    def close(self) -> None:
        rclpy.try_shutdown(context=self.context)  # ends the thread's loop
        self._thread.join(timeout=2.0)
        release_context(self.context, self.executor, [self.node])
