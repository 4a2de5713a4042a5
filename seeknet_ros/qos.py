"""Input subscriptions whose reliability follows the topic's publishers, and the output QoS.

A best-effort publisher reaches only best-effort subscribers, so the usual way to accept any
camera or LiDAR driver is to subscribe best effort (sensor-data QoS). But a best-effort
subscription also turns a *reliable* publisher's stream best effort, and Fast DDS sends a
sample larger than its 512 KB shared-memory segment over UDP in fragments: best effort, most of
those samples are lost (a 640x480 rgb8 image, a mask stack of a few people). So, as rosbag2's
recorder does, an input subscribes reliable when every publisher of its topic offers reliable,
and best effort otherwise, and follows the publishers as they come and go.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

Reliability = Literal["auto", "reliable", "best_effort"]
RELIABILITIES = ("auto", "reliable", "best_effort")
# Newest-first inputs: a few samples of history are enough (the nodes keep the newest).
INPUT_DEPTH = 5
RECHECK_PERIOD = 1.0  # seconds between looks at the publishers of an "auto" input
# What the perception nodes publish: reliable, which reliable and best-effort subscribers
# both accept, and which keeps large samples whole for reliable ones.
OUTPUT_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)


def input_qos(reliability: ReliabilityPolicy, depth: int = INPUT_DEPTH) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability)


def publishers_reliability(node: Node, topic: str) -> ReliabilityPolicy | None:
    """RELIABLE if all the topic's publishers offer reliable, BEST_EFFORT if any does not, None
    without publishers."""
    offered = [
        info.qos_profile.reliability
        for info in node.get_publishers_info_by_topic(node.resolve_topic_name(topic))
    ]
    if not offered:
        return None
    if all(r == ReliabilityPolicy.RELIABLE for r in offered):
        return ReliabilityPolicy.RELIABLE
    return ReliabilityPolicy.BEST_EFFORT


class MatchedSubscription:
    """A subscription of ``node`` to ``topic`` with the reliability ``reliability`` asks for:
    ``"auto"`` follows the publishers (module docstring), re-checked every
    ``RECHECK_PERIOD`` s; ``"reliable"`` / ``"best_effort"`` fix it. ``destroy()`` removes it
    and its timer."""

    def __init__(
        self,
        node: Node,
        msg_type: Any,
        topic: str,
        callback: Callable[[Any], None],
        reliability: Reliability = "auto",
        depth: int = INPUT_DEPTH,
    ) -> None:
        if reliability not in RELIABILITIES:
            raise ValueError(f"reliability must be one of {RELIABILITIES}, got {reliability!r}")
        self._node, self._type, self._topic, self._callback = node, msg_type, topic, callback
        self._depth = depth
        self._timer = None
        self.subscription = None
        if reliability == "auto":
            self._follow_publishers()
            self._timer = node.create_timer(RECHECK_PERIOD, self._follow_publishers)
        else:
            fixed = {"reliable": ReliabilityPolicy.RELIABLE}.get(
                reliability, ReliabilityPolicy.BEST_EFFORT
            )
            self._subscribe(fixed)

    @property
    def reliability(self) -> ReliabilityPolicy:
        return self.subscription.qos_profile.reliability

    def _subscribe(self, reliability: ReliabilityPolicy) -> None:
        if self.subscription is not None:
            self._node.destroy_subscription(self.subscription)
        self.subscription = self._node.create_subscription(
            self._type, self._topic, self._callback, input_qos(reliability, self._depth)
        )

    def _follow_publishers(self) -> None:
        wanted = publishers_reliability(self._node, self._topic)
        if wanted is None:  # none (yet, or a driver restarting): keep what it had
            if self.subscription is not None:
                return
            wanted = ReliabilityPolicy.BEST_EFFORT  # hears whichever kind comes first
        if self.subscription is not None and self.reliability == wanted:
            return
        if self.subscription is not None:
            self._node.get_logger().info(
                f"{self._topic}: its publishers offer {wanted.name.lower()}: subscribing so"
            )
        self._subscribe(wanted)

    def destroy(self) -> None:
        if self._timer is not None:
            self._node.destroy_timer(self._timer)
            self._timer = None
        if self.subscription is not None:
            self._node.destroy_subscription(self.subscription)
            self.subscription = None
