"""``seeknet eval-perception``: amodal recognition metrics on a synthetic dataset folder.

The SeekNet paper ("Metrics") reports classification accuracy Acc_cls and segmentation accuracy
as mean IoU on the first frame of detection, after Yang et al. 2019 (Embodied Amodal
Recognition), where both are measured per target object. With one class (person) we define,
over every frame of the evaluation set:

- **evaluated people**: ground-truth people with at least ``min_visible_pixels`` visible pixels
  (people with fewer, but some, are "don't care": a detection on them is neither right nor
  wrong; fully hidden people are not counted).
- **matching**: detections at the operating score threshold, in descending score, each take the
  unmatched ground-truth person of highest amodal-box IoU if that IoU >= 0.5 (PASCAL VOC rule).
- **Acc_cls**: matched evaluated people / evaluated people (a person counts as correctly
  recognised when a person detection covers its amodal box). ``precision`` = matched detections
  / detections (don't-care matches excluded) is reported beside it so false alarms are visible.
- **visible mIoU / amodal mIoU**: mean over evaluated people of the IoU between the matched
  detection's visible (amodal) mask and the true one; a missed person contributes 0.
- **AP50**: PASCAL VOC all-point interpolated average precision of the amodal boxes at IoU 0.5,
  over all detections down to score 0.05.
- **Acc_cls by visibility**: Acc_cls of the evaluated people with true visible fraction in
  [0, 0.3), [0.3, 0.6), [0.6, 1]; with the mean confidence (0 when missed) of each bucket and the
  Spearman rank correlation (ties at their average rank) between visible fraction and
  confidence, over the detected people and over all evaluated people (missed = 0).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import rankdata

from seeknet_core.config import load_json_object, non_negative_int, unit_interval
from seeknet_core.errors import UserError, check_output_file
from seeknet_core.perception.assembly import box_iou
from seeknet_core.perception.datasets.common import Sample

PERSON_MATCH_DTYPE = np.dtype(
    [
        ("person_id", "<u4"),
        ("visible_fraction", "<f4"),  # ground truth
        ("distance", "<f4"),  # metres
        ("bearing", "<f4"),  # radians, left positive
        ("evaluated", "?"),  # False: don't care (too few visible pixels)
        ("detected", "?"),
        ("score", "<f4"),  # confidence of the matched detection, 0 if missed
        ("box_iou", "<f4"),
        ("visible_iou", "<f4"),
        ("amodal_iou", "<f4"),
        ("detection_index", "<i4"),  # -1 if missed
    ]
)
BUCKETS = ((0.0, 0.3), (0.3, 0.6), (0.6, 1.0 + 1e-6))
BUCKET_NAMES = ("lt_0.3", "0.3_0.6", "gt_0.6")


def _mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.count_nonzero(a | b)
    return float(np.count_nonzero(a & b) / union) if union else 0.0


def greedy_match(
    det_boxes: np.ndarray, det_scores: np.ndarray, gt_boxes: np.ndarray, iou_threshold: float
) -> np.ndarray:
    """VOC matching: ``(D,)`` int64 ground-truth index of each detection, -1 if none."""
    match = np.full(len(det_boxes), -1, np.int64)
    if len(det_boxes) == 0 or len(gt_boxes) == 0:
        return match
    iou = box_iou(det_boxes, gt_boxes)
    taken = np.zeros(len(gt_boxes), bool)
    for d in np.argsort(-np.asarray(det_scores), kind="stable"):
        candidates = np.where(taken, -1.0, iou[d])
        g = int(np.argmax(candidates))
        if candidates[g] >= iou_threshold:
            match[d] = g
            taken[g] = True
    return match


def match_people(
    result, sample: Sample, people: np.ndarray, min_visible_pixels: int = 16,
    iou_threshold: float = 0.5,
) -> np.ndarray:  # fmt: skip
    """Match a segmentation result to one frame's ground truth, person by person.

    Args:
        result: a ``SegmentationResult`` (detections, instance_labels, amodal_masks).
        sample: the frame's sample (boxes, instance_labels index + 1, amodal masks).
        people: ``(G,)`` GT_PERSON_DTYPE rows in the sample's order.
        min_visible_pixels: fewer visible pixels make a person "don't care".
        iou_threshold: amodal-box IoU for a match.

    Returns:
        ``(G,)`` PERSON_MATCH_DTYPE rows.
    """
    g = len(sample.boxes)
    out = np.zeros(g, PERSON_MATCH_DTYPE)
    out["detection_index"] = -1
    if g == 0:
        return out
    out["person_id"] = people["person_id"]
    out["visible_fraction"] = people["visible_fraction"]
    out["distance"] = people["distance"]
    out["bearing"] = people["bearing"]
    visible_counts = np.bincount(sample.instance_labels.ravel(), minlength=g + 1)[1 : g + 1]
    out["evaluated"] = visible_counts >= min_visible_pixels
    det = result.detections
    det_boxes = np.stack([det["x_min"], det["y_min"], det["x_max"], det["y_max"]], 1)
    match = greedy_match(det_boxes, det["score"], sample.boxes, iou_threshold)
    for d in np.flatnonzero(match >= 0):
        k = int(match[d])
        out["detected"][k] = True
        out["score"][k] = det["score"][d]
        out["detection_index"][k] = d
        out["box_iou"][k] = box_iou(det_boxes[d : d + 1], sample.boxes[k : k + 1])[0, 0]
        out["visible_iou"][k] = _mask_iou(
            result.instance_labels == d + 1, sample.instance_labels == k + 1
        )
        if sample.amodal_masks is not None:
            out["amodal_iou"][k] = _mask_iou(result.amodal_masks[d], sample.amodal_masks[k])
    return out


def average_precision(scores: np.ndarray, true_positive: np.ndarray, n_positives: int) -> float:
    """PASCAL VOC all-point interpolated AP from detection scores and TP flags."""
    if n_positives == 0:
        return float("nan")
    order = np.argsort(-np.asarray(scores), kind="stable")
    tp = np.asarray(true_positive, float)[order]
    cum_tp = np.cumsum(tp)
    recall = cum_tp / n_positives
    precision = cum_tp / np.arange(1, len(tp) + 1)
    mrec = np.concatenate([[0.0], recall, [1.0]])
    mpre = np.concatenate([[0.0], precision, [0.0]])
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    steps = np.flatnonzero(mrec[1:] != mrec[:-1])
    return float(np.sum((mrec[steps + 1] - mrec[steps]) * mpre[steps + 1]))


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman rank correlation with tied values given their average rank; NaN when fewer
    than 3 values or one side is constant.

    Ties matter here: about half the detected people are fully visible (visible fraction
    exactly 1), and ranking them in input order instead biases the correlation.
    """
    if len(x) < 3:
        return float("nan")
    rx, ry = rankdata(x), rankdata(y)
    if rx.std() == 0 or ry.std() == 0:
        return float("nan")
    return float(np.corrcoef(rx, ry)[0, 1])


class MetricAccumulator:
    """Collects per-frame matches and AP entries; ``summary()`` gives the metrics above."""

    def __init__(self, min_visible_pixels: int = 16, iou_threshold: float = 0.5) -> None:
        self.min_visible_pixels = min_visible_pixels
        self.iou_threshold = iou_threshold
        self.matches: list[np.ndarray] = []
        self.detections = 0
        self.true_detections = 0
        self.dont_care_detections = 0
        self.ap_scores: list[np.ndarray] = []
        self.ap_tp: list[np.ndarray] = []
        self.frames = 0

    def add(self, result, sample: Sample, people: np.ndarray, scored_boxes: np.ndarray) -> None:
        """One frame: its operating-point result and its ``(K, 5)`` low-threshold boxes."""
        self.frames += 1
        m = match_people(result, sample, people, self.min_visible_pixels, self.iou_threshold)
        self.matches.append(m)
        self.detections += len(result.detections)
        self.true_detections += int(np.count_nonzero(m["detected"] & m["evaluated"]))
        self.dont_care_detections += int(np.count_nonzero(m["detected"] & ~m["evaluated"]))
        match = greedy_match(
            scored_boxes[:, :4], scored_boxes[:, 4], sample.boxes, self.iou_threshold
        )
        evaluated = m["evaluated"]
        keep = match < 0  # false positives count; matches to don't-care people do not
        keep[~keep] = evaluated[match[~keep]]
        self.ap_scores.append(scored_boxes[keep, 4])
        self.ap_tp.append(match[keep] >= 0)

    def summary(self) -> dict:
        m = np.concatenate(self.matches) if self.matches else np.zeros(0, PERSON_MATCH_DTYPE)
        ev = m[m["evaluated"]]
        n = len(ev)

        def pct(x: float) -> float:
            return round(100.0 * float(x), 2)

        out = {
            "frames": self.frames,
            "people": n,
            "acc_cls": pct(ev["detected"].mean()) if n else None,
            "precision": (
                pct(self.true_detections / max(self.detections - self.dont_care_detections, 1))
                if self.detections
                else None
            ),
            "visible_miou": pct(ev["visible_iou"].mean()) if n else None,
            "amodal_miou": pct(ev["amodal_iou"].mean()) if n else None,
            "ap50": pct(
                average_precision(
                    np.concatenate(self.ap_scores) if self.ap_scores else np.zeros(0),
                    np.concatenate(self.ap_tp) if self.ap_tp else np.zeros(0, bool),
                    n,
                )
            ),
        }
        for (lo, hi), name in zip(BUCKETS, BUCKET_NAMES, strict=True):
            sel = ev[(ev["visible_fraction"] >= lo) & (ev["visible_fraction"] < hi)]
            out[f"acc_cls_{name}"] = pct(sel["detected"].mean()) if len(sel) else None
            out[f"confidence_{name}"] = round(float(sel["score"].mean()), 4) if len(sel) else None
            out[f"people_{name}"] = len(sel)
        hit = ev[ev["detected"]]
        out["spearman_visible_fraction_confidence"] = round(
            spearman(hit["visible_fraction"], hit["score"]), 4
        )
        # Over every evaluated person, a missed one with confidence 0: what the embodied part
        # sees (a person it cannot find is as good as a person of confidence 0).
        out["spearman_visible_fraction_confidence_all"] = round(
            spearman(ev["visible_fraction"], ev["score"]), 4
        )
        # Undefined values (no positives, fewer than 3 hits) are null, not NaN, in the JSON.
        return {
            k: None if isinstance(v, float) and not np.isfinite(v) else v for k, v in out.items()
        }


def evaluate(detector, frames, min_visible_pixels: int = 16, progress=None) -> dict:
    """Metrics of ``detector`` (a Segmenter or HogDetector) over ``SyntheticFrame`` items."""
    acc = MetricAccumulator(min_visible_pixels)
    for frame in frames:
        sample = frame.sample
        result, scored = detector.result_and_boxes(sample.image, 0.05)
        acc.add(result, sample, frame.people, scored)
        if progress is not None:
            progress(1)
    return acc.summary()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, help="synthetic dataset folder (meta.json)")
    parser.add_argument(
        "--families", type=int, nargs="*", default=[5, 6], choices=range(1, 7), metavar="FAMILY",
        help="scenario families to evaluate (default: the held-out 5 6)",
    )  # fmt: skip
    parser.add_argument(
        "--detectors", nargs="+", choices=["segmenter", "hog"], default=["segmenter"],
        help="what to evaluate: the segmenter and/or the OpenCV HOG baseline",
    )  # fmt: skip
    parser.add_argument("--checkpoint", default="", help="checkpoint .pt (default: packaged)")
    parser.add_argument(
        "--backend", choices=["onnx", "torch"], default="onnx",
        help="segmenter inference: onnxruntime (default, faster) or eager torch",
    )  # fmt: skip
    parser.add_argument(
        "--score-threshold", type=unit_interval, default=None,
        help="segmenter operating threshold (default: SegmenterConfig's)",
    )  # fmt: skip
    parser.add_argument("--max-frames", type=non_negative_int, default=0, help="0 = all frames")
    parser.add_argument(
        "--min-visible-pixels", type=non_negative_int, default=16,
        help="people with fewer visible pixels are don't-care (default: 16)",
    )  # fmt: skip
    parser.add_argument("--out", default="", help="write the metrics as JSON to this file")
    parser.add_argument(
        "--merge", default="",
        help="a JSON report of an earlier run on the same frames: its detectors not evaluated "
        "now (e.g. the checkpoint-independent HOG baseline) are copied into this report",
    )  # fmt: skip
    parser.add_argument(
        "--card", action="store_true", help="also store the report in the checkpoint's card"
    )


def run(args: argparse.Namespace) -> int:
    from itertools import islice

    from tqdm import tqdm

    from seeknet_core.perception.datasets.synthetic import SyntheticDataset
    from seeknet_core.perception.hog import HogDetector
    from seeknet_core.perception.inference import Segmenter, card_path
    from seeknet_core.perception.model import SegmenterConfig

    families = tuple(args.families) if args.families else None
    dataset = SyntheticDataset(args.data, families)
    if args.out:
        check_output_file(args.out)  # before the evaluation, not after it
    earlier = (
        load_json_object(args.merge, "an eval-perception --out report") if args.merge else None
    )
    limit = args.max_frames or None
    threshold = (
        SegmenterConfig().score_threshold
        if args.score_threshold is None
        else (args.score_threshold)
    )
    command = "seeknet eval-perception " + shlex.join(sys.argv[2:])
    detectors: dict = {}
    if "segmenter" in args.detectors:
        detectors["segmenter"] = Segmenter(
            SegmenterConfig(
                checkpoint=args.checkpoint, backend=args.backend, score_threshold=threshold
            )
        )
    if "hog" in args.detectors:
        detectors["hog"] = HogDetector()
    report: dict = {
        "data": str(args.data),
        "data_meta": dataset.describe(),
        "families": list(families or []),
        "max_frames": args.max_frames,
        "min_visible_pixels": args.min_visible_pixels,
    }
    for name, detector in detectors.items():
        start = time.monotonic()
        frames = islice(iter(dataset), limit)
        with tqdm(desc=f"eval {name}", unit="frame", total=limit) as bar:
            metrics = evaluate(detector, frames, args.min_visible_pixels, bar.update)
        metrics["seconds"] = round(time.monotonic() - start, 1)
        if name == "segmenter":
            metrics["score_threshold"] = threshold
            metrics["nms_threshold"] = detector.config.nms_threshold  # linear Soft-NMS IoU
        metrics["command"] = command
        report[name] = metrics
        print(json.dumps({"detector": name, **metrics}))
    if earlier is not None:
        for key in ("data_meta", "families", "max_frames", "min_visible_pixels"):
            if earlier.get(key) != report[key]:
                raise UserError(f"{args.merge}: {key} differs from this run; cannot merge")
        for name in ("segmenter", "hog"):
            if name in earlier and name not in report:
                if not isinstance(earlier[name], dict):
                    raise UserError(f"{args.merge}: its {name} entry is not a metrics object")
                report[name] = earlier[name]
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    if args.card:
        if "segmenter" not in detectors:
            raise UserError("--card needs the segmenter among --detectors")
        card_file = card_path(detectors["segmenter"].checkpoint)
        card = json.loads(card_file.read_text())
        name = "families_" + "_".join(str(f) for f in report["families"])
        card.setdefault("metrics", {})[name] = report
        card_file.write_text(json.dumps(card, indent=2) + "\n")
    return 0
