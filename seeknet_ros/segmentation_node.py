"""The segmentation node ``seeknet_segmentation``: camera images in, amodal people out.

A lifecycle node (ros2/demos ``lifecycle_py`` pattern): parameters are declared in
``__init__``, the model is loaded in ``on_configure`` (a missing or corrupt checkpoint fails the
transition with a clear log; nothing is downloaded), the subscription and the worker thread
start in ``on_activate``. There is no lifecycle manager in this installation, so ``main()``
configures and activates the node itself unless ``autostart`` is false.

Subscribes (relative names):

- ``camera/image_raw`` (sensor_msgs/Image, ``rgb8``, ``bgr8`` or ``mono8``; other encodings are
  logged and dropped), depth 5, reliable when every publisher of the topic offers reliable and
  best effort otherwise (``image_reliability``, ``seeknet_ros.qos``: a best-effort stream
  loses most images above 512 KB). The callback only stores the newest frame; a worker
  thread processes it. A frame replaced before it was processed is dropped and counted
  (``stale``).

Publishes (reliable, depth 5), each with the header (stamp and frame) of the source image:

- ``seeknet/instances`` (sensor_msgs/Image ``mono16``): detection index + 1 per visible pixel,
  0 = background, at the source image's size;
- ``seeknet/amodal_masks`` (sensor_msgs/Image ``mono8``, height ``N * H``): the N amodal masks
  (0 or 255) stacked in detection-index order (docs/DESIGN.md); masks may overlap;
- ``seeknet/detections`` (sensor_msgs/PointCloud2 table of ``DETECTION_DTYPE``: x_min, y_min,
  x_max, y_max (amodal box, source pixels), score, visible_fraction, index);
- ``seeknet/debug_image`` (sensor_msgs/Image ``rgb8``): the overlay, only while subscribed.

Parameters: the fields of ``SegmenterConfig`` (``checkpoint``, ``input_width``,
``input_height``, ``score_threshold``, ``nms_threshold``, ``min_mask_pixels``,
``max_detections``, ``backend``, ``threads``), ``image_reliability`` and ``autostart`` (see
config/segmentation.yaml).
"""

from __future__ import annotations

import dataclasses
import sys
import threading
from dataclasses import dataclass

from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import Image, PointCloud2

from seeknet_core.config import ConfigError, help_field
from seeknet_core.errors import UserError
from seeknet_core.perception.inference import Segmenter
from seeknet_core.perception.model import SegmenterConfig
from seeknet_core.perception.overlay import draw_overlay
from seeknet_ros.conversions import (
    array_to_image,
    image_to_array,
    labels_to_image,
    masks_to_image,
    records_to_table,
)
from seeknet_ros.lifecycle import ManagedNode, run_lifecycle_node
from seeknet_ros.params import declare_config, guard_config_changes, read_config
from seeknet_ros.qos import OUTPUT_QOS, MatchedSubscription, Reliability

INPUT_ENCODINGS = ("rgb8", "bgr8", "mono8")


@dataclass(frozen=True)
class SegmentationNodeConfig(SegmenterConfig):
    """The segmenter's settings plus the node's own."""

    image_reliability: Reliability = help_field(
        "auto",
        "camera/image_raw subscription: auto (reliable when all its publishers are), reliable, "
        "best_effort",
    )
    autostart: bool = help_field(
        True, "configure and activate at start-up (there is no lifecycle manager here)"
    )


@dataclass
class SegmentationMessages:
    """The messages of one processed frame (``debug`` is None unless asked for)."""

    instances: Image
    amodal_masks: Image
    detections: PointCloud2
    debug: Image | None


def segment_message(segmenter: Segmenter, msg: Image, debug: bool) -> SegmentationMessages:
    """The node's processing function: decode, segment, encode, all with ``msg.header``.

    Raises:
        ValueError: an encoding other than rgb8/bgr8/mono8, or a malformed image.
    """
    if msg.encoding not in INPUT_ENCODINGS:
        raise ValueError(
            f"unsupported encoding {msg.encoding!r} (expected one of {', '.join(INPUT_ENCODINGS)})"
        )
    image = image_to_array(msg)
    result = segmenter(image)
    header = msg.header
    return SegmentationMessages(
        instances=labels_to_image(result.instance_labels, header),
        amodal_masks=masks_to_image(result.amodal_masks, header),
        detections=records_to_table(result.detections, header),
        debug=(array_to_image(draw_overlay(image, result), header, "rgb8") if debug else None),
    )


class SegmentationNode(ManagedNode):
    """Lifecycle node running the amodal segmenter; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__("seeknet_segmentation", **kwargs)
        declare_config(self, SegmentationNodeConfig)
        guard_config_changes(self, SegmentationNodeConfig, self.is_unconfigured, self.RECONFIGURE)
        self.segmenter: Segmenter | None = None
        self.counts = {"processed": 0, "stale": 0, "malformed": 0}
        self._subscription = None
        self.outputs: dict[str, object] = {}  # name -> publisher, created in on_configure
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._pending: Image | None = None
        self._worker: threading.Thread | None = None
        self._running = False

    # ------------------------------------------------------------------ lifecycle

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            config = read_config(self, SegmentationNodeConfig)
            fields = {f.name for f in dataclasses.fields(SegmenterConfig)}
            segmenter_config = SegmenterConfig(**{name: getattr(config, name) for name in fields})
            self.segmenter = Segmenter(segmenter_config)
        except (ConfigError, UserError, ValueError) as exc:
            self.get_logger().error(f"configure failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        qos = OUTPUT_QOS
        self.image_reliability = config.image_reliability
        self.outputs = {
            "instances": self.create_publisher(Image, "seeknet/instances", qos),
            "amodal_masks": self.create_publisher(Image, "seeknet/amodal_masks", qos),
            "detections": self.create_publisher(PointCloud2, "seeknet/detections", qos),
            "debug": self.create_publisher(Image, "seeknet/debug_image", qos),
        }
        cfg = self.segmenter.config
        self.get_logger().info(
            f"loaded {self.segmenter.checkpoint} ({cfg.backend}, input "
            f"{cfg.input_width}x{cfg.input_height}, {cfg.threads} thread(s))"
        )
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._subscription = MatchedSubscription(
            self, Image, "camera/image_raw", self._on_image, self.image_reliability
        )
        self._running = True
        self._worker = threading.Thread(target=self._work, name="segmentation", daemon=True)
        self._worker.start()
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop()
        for publisher in self.outputs.values():
            self.destroy_publisher(publisher)
        self.outputs = {}
        self.segmenter = None
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop()
        return TransitionCallbackReturn.SUCCESS

    def _stop(self) -> None:
        if self._subscription is not None:
            self._subscription.destroy()
            self._subscription = None
        self._running = False
        self._wake.set()
        if self._worker is not None:
            self._worker.join()
            self._worker = None
        with self._lock:
            self._pending = None

    def destroy_node(self) -> None:
        self._stop()
        super().destroy_node()

    # ------------------------------------------------------------------ data path

    def _on_image(self, msg: Image) -> None:
        with self._lock:
            if self._pending is not None:
                self.counts["stale"] += 1
            self._pending = msg
        self._wake.set()

    def _work(self) -> None:
        while self._running:
            self._wake.wait(timeout=0.1)
            self._wake.clear()
            with self._lock:
                msg, self._pending = self._pending, None
            if msg is None or not self._running:
                continue
            try:
                self.process(msg)
            except Exception:
                # SIGINT/SIGTERM shut the context down while this thread was publishing:
                # stop quietly; any other failure is a bug and is raised.
                if self.context.ok():
                    raise
                return

    def process(self, msg: Image) -> None:
        """Segment one image message and publish the results (malformed input is dropped)."""
        debug = self.outputs["debug"].get_subscription_count() > 0
        try:
            out = segment_message(self.segmenter, msg, debug)
        except (ValueError, UserError) as exc:
            self.counts["malformed"] += 1
            self.get_logger().warning(
                f"dropped image ({self.counts['malformed']} so far): {exc}",
                throttle_duration_sec=5.0,
            )
            return
        self.outputs["instances"].publish(out.instances)
        self.outputs["amodal_masks"].publish(out.amodal_masks)
        self.outputs["detections"].publish(out.detections)
        if out.debug is not None:
            self.outputs["debug"].publish(out.debug)
        self.counts["processed"] += 1
        if self.counts["stale"]:
            self.get_logger().info(
                f"processed {self.counts['processed']} frames, dropped {self.counts['stale']} "
                "stale ones (newest frame only)",
                throttle_duration_sec=10.0,
            )


def main(args: list[str] | None = None) -> int:
    return run_lifecycle_node(SegmentationNode, args)


if __name__ == "__main__":
    sys.exit(main())
