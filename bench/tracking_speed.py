"""Tracker speed: full updates per second with 20 and with 50 people, on one core.

Prints one JSON line:

- ``updates_per_s_20`` / ``updates_per_s_50``: ``Tracker.update`` calls per second with the
  default tracker (box IoU and the soft-binned HSV appearance cue; label image and RGB frame
  320 x 240, the simulator's camera) for 20 / 50 people walking across the image, occluding
  one another;
- ``updates_per_s_20_with_masks`` / ``..._50_with_masks``: the same with the visible-mask
  overlap cue on as well (``mask_weight`` 1; off by default, see docs/tracking.md);
- ``updates_per_s_20_boxes_only`` / ``..._50_boxes_only``: the same tracker on boxes alone;
- ``sort_updates_per_s_20`` / ``sort_updates_per_s_50``: the IoU-only SORT baseline;
- ``association_ms_50``: mean milliseconds of one frame's cost matrix and Hungarian
  assignment at 50 people (every live track against every detection, re-identification on).

The frames are rendered before timing (``seeknet_core.tracking.synthetic``). Time is the
process's CPU time (``time.process_time``) with every library held to one thread, i.e. updates
per second of one core, which a machine shared with other jobs does not distort the way wall
time does; each figure is the best of ``--repeats`` passes over ``--frames`` frames.

    .venv/bin/python bench/tracking_speed.py [--frames 200] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import time

# One core: no BLAS or OpenCV worker threads.
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from seeknet_core.tracking import SortTracker, Tracker, TrackerConfig  # noqa: E402
from seeknet_core.tracking.association import ColourHistograms, assign  # noqa: E402
from seeknet_core.tracking.synthetic import render_people  # noqa: E402
from seeknet_core.tracking.tracker import _Cues  # noqa: E402


def make_frames(people: int, frames: int, rng: np.random.Generator) -> list:
    """People walking left and right (bouncing at the borders) at depths 4-14 m."""
    depth = rng.uniform(4.0, 14.0, people)
    height = 400.0 / depth
    width = 0.36 * height
    start = rng.uniform(20.0, 300.0, people)
    speed = rng.normal(0.0, 2.5, people)
    top = 120.0 - 0.45 * height + rng.normal(0.0, 20.0, people)
    colours = rng.integers(0, 256, (people, 3)).astype(np.uint8)
    out = []
    for f in range(frames):
        cx = 20.0 + np.abs((start - 20.0 + speed * f) % 560.0 - 280.0)
        boxes = np.stack([cx - width / 2, top, cx + width / 2, top + height], axis=1)
        out.append(render_people(boxes, colours, depth, scores=np.full(people, 0.9)))
    return out


def rate(make_tracker, frames: list, full: bool, repeats: int) -> float:
    best = 0.0
    for _ in range(repeats):
        tracker = make_tracker()
        start = time.process_time()
        for frame in frames:
            if full:
                tracker.update(frame.detections, frame.labels, None, frame.image)
            else:
                tracker.update(frame.detections)
        best = max(best, len(frames) / (time.process_time() - start))
    return best


def association_ms(frames: list, repeats: int) -> float:
    """Mean time of one fused cost matrix + Hungarian solve on a warmed-up tracker's state."""
    tracker = Tracker()
    for frame in frames[:-1]:
        tracker.update(frame.detections, frame.labels, None, frame.image)
    last = frames[-1]
    boxes = np.stack([last.detections[k] for k in ("x_min", "y_min", "x_max", "y_max")], 1)
    histograms, pixels = ColourHistograms(tracker.config.appearance_bins)(
        last.image, last.labels, last.detections["index"] + 1
    )
    cues = _Cues(boxes, None, histograms, pixels >= tracker.config.appearance_min_pixels)
    view = tracker._view()
    every_track = np.arange(len(tracker._tracks))
    rows = np.arange(len(boxes))
    best = float("inf")
    for _ in range(repeats):
        start = time.process_time()
        for _ in range(50):
            assign(tracker._fused_cost(view, every_track, rows, cues, allow_reid=True))
        best = min(best, (time.process_time() - start) / 50 * 1e3)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    result: dict[str, float] = {}
    for people in (20, 50):
        frames = make_frames(people, args.frames, rng)
        result[f"updates_per_s_{people}"] = round(rate(Tracker, frames, True, args.repeats), 1)
        result[f"updates_per_s_{people}_with_masks"] = round(
            rate(lambda: Tracker(TrackerConfig(mask_weight=1.0)), frames, True, args.repeats), 1
        )
        result[f"updates_per_s_{people}_boxes_only"] = round(
            rate(Tracker, frames, False, args.repeats), 1
        )
        result[f"sort_updates_per_s_{people}"] = round(
            rate(SortTracker, frames, False, args.repeats), 1
        )
        if people == 50:
            result["association_ms_50"] = round(association_ms(frames, args.repeats), 3)
        result[f"detections_per_frame_{people}"] = round(
            float(np.mean([len(f.detections) for f in frames])), 1
        )
    print(json.dumps(result))


if __name__ == "__main__":
    main()
