"""``seeknet perceive <bag> -o <bag>``: segmentation and tracking over a recorded bag, offline.

Runs as fast as the CPU allows, and writes a new bag with every original message plus, for
each camera, the perception topics that the live nodes publish, computed by the live nodes'
own code with their own parameters:

- segmentation: a ``SegmentationNode`` is created and configured (it reads its parameters,
  loads its checkpoint) and each image goes through ``segment_message``, the node's processing
  function, giving ``seeknet/instances``, ``seeknet/amodal_masks`` and ``seeknet/detections``;
- tracking: a real ``TrackingNode`` runs in this process under a private namespace
  (``/seeknet_perceive_<pid>/<robot>``, so a live graph on the same ROS domain is not
  disturbed); each frame's segmentation outputs, the image and the bag's ``odom`` are published
  to it and the run waits for its ``seeknet/tracks``, ``seeknet/track_labels`` and
  ``seeknet/track_markers`` of that stamp before the next frame (lock-step: nothing is dropped
  for lack of time, which the live node would drop when the CPU is short).

A camera is any ``sensor_msgs/msg/Image`` topic ending in ``camera/image_raw`` (or those given
with ``--image-topic``); its robot namespace is what precedes that suffix. Perception topics
already in the input bag for that namespace are replaced; the live ``seeknet/debug_image`` is
left out (no overlay is drawn offline). Each output message has the bag timestamp of its
source image, and each output topic the QoS the live node's publisher offers.

Parameters: ``--segmentation-params`` and ``--tracking-params`` are ROS parameter files (default
``config/segmentation.yaml`` and ``config/tracking.yaml``, as in the launch files).

A run that fails before the nodes run leaves no output; one that stops part-way (an error, a
damaged input, Ctrl-C) closes the output as a valid bag of what it processed and says so on
stderr: a rerun needs a new ``-o`` or the partial bag deleted.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from seeknet_core.config import load_yaml
from seeknet_core.errors import UserError
from seeknet_ros.bag import Bag, BagMessage

IMAGE_SUFFIX = "camera/image_raw"
IMAGE_TYPE = "sensor_msgs/msg/Image"
SEGMENTATION_TOPICS = {
    "seeknet/instances": "sensor_msgs/msg/Image",
    "seeknet/amodal_masks": "sensor_msgs/msg/Image",
    "seeknet/detections": "sensor_msgs/msg/PointCloud2",
}
TRACKING_TOPICS = {
    "seeknet/tracks": "sensor_msgs/msg/PointCloud2",
    "seeknet/track_labels": "sensor_msgs/msg/Image",
    "seeknet/track_markers": "visualization_msgs/msg/MarkerArray",
}
# The live segmentation node's overlay: not made here, and not copied beside the offline results.
DROPPED_TOPICS = ("seeknet/debug_image",)
FRAME_TIMEOUT = 5.0  # seconds to wait for the tracking node's outputs of one frame


@dataclass
class PerceiveStats:
    """What a perceive run did."""

    frames: int = 0
    seconds: float = 0.0
    copied: int = 0
    frames_without_tracks: int = 0
    malformed: int = 0
    per_camera: dict[str, int] = field(default_factory=dict)


def camera_namespaces(topics: dict[str, Any], selected: Sequence[str] = ()) -> dict[str, str]:
    """Image topic -> robot namespace ('' for the root), for the cameras of a bag.

    Raises:
        UserError: a selected topic is missing or not an image; the bag has no camera.
    """
    if selected:
        for topic in selected:
            if topic not in topics or topics[topic].msgtype != IMAGE_TYPE:
                raise UserError(f"--image-topic {topic}: not a {IMAGE_TYPE} topic of the bag")
        chosen = list(selected)
    else:
        chosen = [
            t for t, s in topics.items() if s.msgtype == IMAGE_TYPE and t.endswith(IMAGE_SUFFIX)
        ]
    if not chosen:
        raise UserError(
            f"the bag has no {IMAGE_TYPE} topic ending in {IMAGE_SUFFIX}; use --image-topic"
        )
    return {
        t: t[: -len(IMAGE_SUFFIX)].rstrip("/") if t.endswith(IMAGE_SUFFIX) else t.rsplit("/", 1)[0]
        for t in chosen
    }


class _CameraPipeline:
    """One camera: its segmentation node (for the model) and tracking node, and a collector."""

    def __init__(self, context, namespace: str, private: str, seg_args, track_args) -> None:
        from nav_msgs.msg import Odometry
        from rclpy.lifecycle import TransitionCallbackReturn
        from rclpy.node import Node
        from rclpy.qos import QoSProfile
        from sensor_msgs.msg import Image, PointCloud2
        from visualization_msgs.msg import MarkerArray

        from seeknet_ros.segmentation_node import SegmentationNode
        from seeknet_ros.tracking_node import TrackingNode

        self.namespace = namespace
        inner = f"{private}{namespace}" if namespace else private
        self.segmentation = SegmentationNode(context=context, namespace=inner, cli_args=seg_args)
        if self.segmentation.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            self.segmentation.destroy_node()
            raise UserError(
                f"{namespace or '/'}: the segmentation node failed to configure (see its log)"
            )
        self.tracking = TrackingNode(context=context, namespace=inner, cli_args=track_args)
        self.feeder = Node("seeknet_perceive_feeder", context=context, namespace=inner)
        reliable = QoSProfile(depth=100)
        self.pubs = {
            "image": self.feeder.create_publisher(Image, "camera/image_raw", reliable),
            "odom": self.feeder.create_publisher(Odometry, "odom", reliable),
            **{
                topic: self.feeder.create_publisher(
                    PointCloud2 if "detections" in topic else Image, topic, reliable
                )
                for topic in SEGMENTATION_TOPICS
            },
        }
        self.outputs: dict[str, dict[tuple[int, int], Any]] = {t: {} for t in TRACKING_TOPICS}
        classes = {"seeknet/tracks": PointCloud2, "seeknet/track_labels": Image,
                   "seeknet/track_markers": MarkerArray}  # fmt: skip
        for topic, cls in classes.items():
            self.feeder.create_subscription(
                cls, topic, lambda m, t=topic: self._collect(t, m), reliable
            )
        # The feeder hears its own odom too: once it has, the tracking node's copy is ready.
        self.odom_echo: tuple[int, int] | None = None
        self.feeder.create_subscription(Odometry, "odom", self._on_odom_echo, reliable)

    def _on_odom_echo(self, msg) -> None:
        self.odom_echo = (msg.header.stamp.sec, msg.header.stamp.nanosec)

    def send_odom(self, executor, msg) -> None:
        """Publish odometry and spin until the nodes of this pipeline have taken it."""
        stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        self.pubs["odom"].publish(msg)
        deadline = time.monotonic() + FRAME_TIMEOUT
        while self.odom_echo != stamp and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        for _ in range(4):  # the tracking node's callback is ready at the same time
            executor.spin_once(timeout_sec=0.0)

    def _collect(self, topic: str, msg) -> None:
        header = msg.markers[0].header if topic == "seeknet/track_markers" else msg.header
        self.outputs[topic][(header.stamp.sec, header.stamp.nanosec)] = msg

    def spun_nodes(self):
        return (self.tracking, self.feeder)

    def subscribers_ready(self) -> bool:
        """True once the tracking node subscribes to every input its parameters ask for."""
        needed = ["seeknet/detections", "seeknet/instances", "odom"]
        if self.tracking.get_parameter("use_image").value:
            needed.append("image")
        if self.tracking.get_parameter("tracker.mask_source").value == "amodal":
            needed.append("seeknet/amodal_masks")
        # odom: the feeder's own echo subscription counts too, so ask for two.
        return all(
            self.pubs[k].get_subscription_count() >= (2 if k == "odom" else 1) for k in needed
        )

    def all_nodes(self):
        return (self.feeder, self.tracking, self.segmentation)


def _topic(namespace: str, relative: str) -> str:
    return f"{namespace}/{relative}" if namespace else f"/{relative}"


def check_params_file(path: Path) -> None:
    """A UserError unless ``path`` is a ROS parameter file (node -> ``ros__parameters`` ->
    mapping), which rcl would otherwise refuse with a bare RCLInvalidROSArgsError."""
    if not path.is_file():
        raise UserError(f"{path}: no such parameter file")

    def parameters_below(entry) -> bool:  # a node's entry, or a namespace of such entries
        if not isinstance(entry, dict) or not entry:
            return False
        if "ros__parameters" in entry:
            return isinstance(entry["ros__parameters"], dict)
        return all(parameters_below(value) for value in entry.values())

    data = load_yaml(path)
    if "ros__parameters" in data or not parameters_below(data):
        raise UserError(
            f"{path}: not a ROS parameter file (expected node name -> ros__parameters -> "
            "parameters, as config/segmentation.yaml)"
        )


def perceive(
    source: str | Path,
    output: str | Path,
    image_topics: Sequence[str] = (),
    segmentation_params: str | Path | None = None,
    tracking_params: str | Path | None = None,
) -> PerceiveStats:
    """Run segmentation and tracking over ``source``; write ``output`` (see module docstring)."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from rclpy.serialization import deserialize_message
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import Image

    from seeknet_ros.demo import config_dir
    from seeknet_ros.qos import OUTPUT_QOS
    from seeknet_ros.record import SplitBagWriter, rosbags_qos
    from seeknet_ros.segmentation_node import segment_message
    from seeknet_ros.spinning import release_context

    source, output = Path(source), Path(output)
    if output.exists():  # before the nodes start, not after
        raise UserError(f"{output}: exists already; choose a new bag directory with -o")
    seg_file = (
        Path(segmentation_params) if segmentation_params else config_dir() / "segmentation.yaml"
    )
    track_file = Path(tracking_params) if tracking_params else config_dir() / "tracking.yaml"
    for path in (seg_file, track_file):
        check_params_file(path)
    with Bag(source) as bag:
        topics = bag.topics
    cameras = camera_namespaces(topics, image_topics)
    replaced = {
        _topic(ns, rel)
        for ns in cameras.values()
        for rel in (*SEGMENTATION_TOPICS, *TRACKING_TOPICS, *DROPPED_TOPICS)
    }
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    private = f"/seeknet_perceive_{os.getpid()}"
    pipelines: dict[str, _CameraPipeline] = {}
    stats = PerceiveStats()
    executor = SingleThreadedExecutor(context=context)
    writer = None  # created once the nodes run: a node that fails to start leaves no bag
    try:
        for topic, ns in cameras.items():
            pipelines[topic] = _CameraPipeline(
                context, ns, private,
                ["--ros-args", "--params-file", str(seg_file)],
                ["--ros-args", "--params-file", str(track_file)],
            )  # fmt: skip
            for node in pipelines[topic].spun_nodes():
                executor.add_node(node)
        deadline = time.monotonic() + 10.0
        while not all(p.subscribers_ready() for p in pipelines.values()):
            if time.monotonic() > deadline:
                raise UserError("the in-process tracking node did not match its inputs in 10 s")
            executor.spin_once(timeout_sec=0.05)
        writer = SplitBagWriter(output, 0, 0)
        for name, summary in topics.items():
            if name not in replaced:
                writer.add_topic(name, summary.msgtype, list(summary.qos))
        # What the live publishers offer: the segmentation node's OUTPUT_QOS and the tracking
        # node's reliable depth 10.
        offered = {
            **{rel: rosbags_qos(OUTPUT_QOS) for rel in SEGMENTATION_TOPICS},
            **{rel: rosbags_qos(QoSProfile(depth=10)) for rel in TRACKING_TOPICS},
        }
        for ns in cameras.values():
            for rel, msgtype in {**SEGMENTATION_TOPICS, **TRACKING_TOPICS}.items():
                writer.add_topic(_topic(ns, rel), msgtype, [offered[rel]])
        odom_topics = {
            _topic(ns, "odom"): p for p, ns in ((pipelines[t], n) for t, n in cameras.items())
        }
        started = time.monotonic()
        with Bag(source) as bag:
            for message in bag.messages():
                if message.topic in replaced:
                    continue
                writer.write(message.topic, message.timestamp, message.data)
                stats.copied += 1
                if (
                    message.topic in odom_topics
                    and topics[message.topic].msgtype == "nav_msgs/msg/Odometry"
                ):
                    odom_topics[message.topic].send_odom(
                        executor, deserialize_message(message.data, Odometry)
                    )
                pipeline = pipelines.get(message.topic)
                if pipeline is None:
                    continue
                image = deserialize_message(message.data, Image)
                try:
                    out = segment_message(pipeline.segmentation.segmenter, image, debug=False)
                except (ValueError, UserError):
                    stats.malformed += 1  # the live node logs and drops it the same way
                    continue
                _process_frame(pipeline, executor, writer, message, image, out, stats)
                stats.per_camera[message.topic] = stats.per_camera.get(message.topic, 0) + 1
        stats.seconds = time.monotonic() - started
    except BaseException:
        if writer is not None:
            print(
                f"seeknet perceive: kept {output}: the partial output, {stats.frames} frames "
                "processed before the stop (delete it to run the same command again)",
                file=sys.stderr,
            )
        raise
    finally:
        release_context(context, executor, [n for p in pipelines.values() for n in p.all_nodes()])
        if writer is not None:
            writer.close()
    return stats


def _process_frame(pipeline, executor, writer, message: BagMessage, image, out, stats) -> None:
    from rclpy.serialization import serialize_message

    ns = pipeline.namespace
    segmented = {
        "seeknet/instances": out.instances,
        "seeknet/amodal_masks": out.amodal_masks,
        "seeknet/detections": out.detections,
    }
    for rel, msg in segmented.items():
        writer.write(_topic(ns, rel), message.timestamp, serialize_message(msg))
    pipeline.pubs["image"].publish(image)
    for rel, msg in segmented.items():
        pipeline.pubs[rel].publish(msg)
    stamp = (image.header.stamp.sec, image.header.stamp.nanosec)
    deadline = time.monotonic() + FRAME_TIMEOUT
    while time.monotonic() < deadline:
        if all(stamp in pipeline.outputs[t] for t in TRACKING_TOPICS):
            break
        executor.spin_once(timeout_sec=0.01)
    stats.frames += 1
    if not all(stamp in pipeline.outputs[t] for t in TRACKING_TOPICS):
        stats.frames_without_tracks += 1
    for rel in TRACKING_TOPICS:
        msg = pipeline.outputs[rel].pop(stamp, None)
        if msg is not None:
            writer.write(_topic(ns, rel), message.timestamp, serialize_message(msg))
    for rel in TRACKING_TOPICS:  # outputs of older stamps can no longer be matched
        for old in [s for s in pipeline.outputs[rel] if s < stamp]:
            del pipeline.outputs[rel][old]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=Path, help="input: rosbag2 directory or .mcap file")
    parser.add_argument("-o", "--output", type=Path, required=True, help="bag directory to create")
    parser.add_argument(
        "--image-topic", nargs="+", default=[], help="camera topics (default: */camera/image_raw)"
    )
    parser.add_argument("--segmentation-params", type=Path, default=None, help="ROS params file")
    parser.add_argument("--tracking-params", type=Path, default=None, help="ROS params file")


def run(args: argparse.Namespace) -> int:
    stats = perceive(
        args.bag, args.output, args.image_topic, args.segmentation_params, args.tracking_params
    )
    rate = stats.frames / stats.seconds if stats.seconds else 0.0
    print(
        f"seeknet perceive: {stats.frames} frames in {stats.seconds:.1f} s ({rate:.1f} frames/s), "
        f"{stats.copied} original messages copied, {stats.malformed} malformed images dropped, "
        f"{stats.frames_without_tracks} frames without tracking output -> {args.output}"
    )
    for topic, frames in stats.per_camera.items():
        print(f"  {topic}: {frames} frames")
    return 0
