"""Segmentation speed at 320x240, end to end through the node's processing function.

``seeknet_ros.segmentation_node.segment_message`` on ``sensor_msgs/Image`` rgb8 frames: decode,
letterbox, inference, Box2Pix assembly, amodal masks, and encoding of the label image, the
mask stack and the detections table (no debug image). The frames are rendered by the simulator
(held-out scenario families 5 and 6). The OpenCV HOG people detector runs through the same
function on the same frames in the same run; the eager-PyTorch engine is timed too, to justify
the onnxruntime default. Prints one JSON line with ``fps`` (default engine) and ``hog_fps``,
and the machine's load averages.

    .venv/bin/python bench/perception_speed.py [--frames 40] [--repeats 3] [--threads 1]
"""

from __future__ import annotations

import argparse
import json
import os
import time

from seeknet_core.perception.datasets.synthetic import SyntheticConfig, render_frames
from seeknet_core.perception.hog import HogDetector
from seeknet_core.perception.inference import Segmenter
from seeknet_core.perception.model import SegmenterConfig
from seeknet_ros.conversions import array_to_image, make_header
from seeknet_ros.segmentation_node import segment_message


def frames_per_second(detector, messages, repeats: int) -> float:
    for msg in messages[:3]:  # warm-up (allocations, ONNX graph optimisation)
        segment_message(detector, msg, debug=False)
    start = time.perf_counter()
    for _ in range(repeats):
        for msg in messages:
            segment_message(detector, msg, debug=False)
    return repeats * len(messages) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--checkpoint", default="", help="default: the packaged checkpoint")
    args = parser.parse_args()
    config = SyntheticConfig(families=(5, 6), frames=args.frames, frames_per_episode=4)
    messages = [
        array_to_image(frame.rgb, make_header(0.1 * i, "camera_optical"), "rgb8")
        for i, (frame, *_) in enumerate(render_frames(config, seed=11))
    ]
    segmenters = {
        backend: Segmenter(
            SegmenterConfig(checkpoint=args.checkpoint, backend=backend, threads=args.threads)
        )
        for backend in ("onnx", "torch")
    }
    default = SegmenterConfig().backend
    rates = {b: frames_per_second(s, messages, args.repeats) for b, s in segmenters.items()}
    hog_fps = frames_per_second(HogDetector(), messages, 1)
    cfg = segmenters[default].config
    print(
        json.dumps(
            {
                "fps": round(rates[default], 1),
                "hog_fps": round(hog_fps, 1),
                "fps_onnx": round(rates["onnx"], 1),
                "fps_torch": round(rates["torch"], 1),
                "backend": default,
                "threads": args.threads,
                "image": [320, 240],
                "input": [cfg.input_width, cfg.input_height],
                "frames": len(messages) * args.repeats,
                "cpus": os.cpu_count(),
                # 1, 5 and 15 minute load averages at the end: the machine is shared, and the
                # rate depends on how much of a core the benchmark got.
                "load_average": [round(v, 2) for v in os.getloadavg()],
            }
        )
    )


if __name__ == "__main__":
    main()
