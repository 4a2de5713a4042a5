"""A debug picture of a segmentation result: tinted visible masks, amodal outlines, boxes."""

from __future__ import annotations

import colorsys

import cv2
import numpy as np


def instance_colours(n: int) -> np.ndarray:
    """``(n, 3)`` uint8 RGB colours, distinct hues spaced by the golden ratio."""
    hues = (np.arange(n) * 0.618033988749895) % 1.0
    return np.array(
        [[int(255 * c) for c in colorsys.hsv_to_rgb(h, 0.85, 1.0)] for h in hues], np.uint8
    ).reshape(-1, 3)


def draw_overlay(image: np.ndarray, result) -> np.ndarray:
    """Draw a ``SegmentationResult`` on its ``(H, W, 3)`` uint8 RGB image (returns a copy).

    Visible pixels are tinted with the detection's colour, the amodal mask is outlined, and
    the amodal box is drawn with the confidence and the visible-fraction estimate.
    """
    out = image.copy() if image.ndim == 3 else np.repeat(image[:, :, None], 3, axis=2)
    n = len(result.detections)
    if n == 0:
        return out
    colours = instance_colours(n)
    labels = result.instance_labels
    tinted = labels > 0
    out[tinted] = (
        0.45 * out[tinted] + 0.55 * colours[labels[tinted].astype(np.int64) - 1]
    ).astype(np.uint8)
    for k, det in enumerate(result.detections):
        colour = tuple(int(c) for c in colours[k])
        contours, _ = cv2.findContours(
            result.amodal_masks[k].astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
        )
        cv2.drawContours(out, contours, -1, colour, 1)
        p0 = (round(float(det["x_min"])), round(float(det["y_min"])))
        p1 = (round(float(det["x_max"])), round(float(det["y_max"])))
        cv2.rectangle(out, p0, p1, colour, 1)
        text = f"{det['score']:.2f} v{det['visible_fraction']:.2f}"
        cv2.putText(out, text, (p0[0], max(p0[1] - 3, 9)), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                    colour, 1, cv2.LINE_AA)  # fmt: skip
    return out


def main(argv: list[str] | None = None) -> int:
    """``python -m seeknet_core.perception.overlay IMAGE OUT.png``: segment an image file and
    write the image beside its overlay."""
    import argparse

    from seeknet_core.perception.inference import Segmenter
    from seeknet_core.perception.model import SegmenterConfig

    parser = argparse.ArgumentParser(description="segment an image file, write the overlay")
    parser.add_argument("image", help="input image file (any size)")
    parser.add_argument("out", help="output PNG: input and overlay side by side")
    parser.add_argument("--checkpoint", default="", help="default: the packaged checkpoint")
    parser.add_argument("--score-threshold", type=float, default=SegmenterConfig().score_threshold)
    parser.add_argument("--max-side", type=int, default=320, help="each panel's longer side")
    args = parser.parse_args(argv)
    bgr = cv2.imread(args.image, cv2.IMREAD_COLOR)
    if bgr is None:
        print(f"{args.image}: missing or unreadable image")
        return 2
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    segmenter = Segmenter(
        SegmenterConfig(checkpoint=args.checkpoint, score_threshold=args.score_threshold)
    )
    result = segmenter(rgb)
    panel = np.concatenate([rgb, draw_overlay(rgb, result)], axis=1)
    scale = args.max_side / max(rgb.shape[:2])
    panel = cv2.resize(panel, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    cv2.imwrite(args.out, cv2.cvtColor(panel, cv2.COLOR_RGB2BGR))
    scores = [round(float(s), 3) for s in result.detections["score"]]
    print(f"{len(result.detections)} detections, scores {scores}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
