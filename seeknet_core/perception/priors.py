"""Prior boxes: the relative-change distance d_change, k-means priors under it, prior matching.

The SeekNet paper ("SSD Adaptation and Instance Segmentation") replaces IoU by the relative
change between a prior box and a ground-truth box,

    d_change = sqrt(dy_tl^2 / h_GT + dx_tl^2 / w_GT + dy_br^2 / h_GT + dx_br^2 / w_GT),

with dx, dy the absolute differences of the top-left (tl) and bottom-right (br) corners and
w_GT, h_GT the ground-truth width and height. It is implemented exactly as printed: the squared
pixel differences are divided by the (unsquared) size, so d_change is in sqrt(pixels) and, for
the same relative error, grows like sqrt(size); small, incomplete boxes are matched more
loosely than large ones, which is the paper's motivation for leaving IoU.

The same distance clusters the training boxes into the priors (k-means as in YOLO9000, Redmon
and Farhadi 2017, section 2 "Dimension Clusters", with d_change in place of 1 - IoU) and matches
priors to ground truth during training.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from seeknet_core.config import non_negative_int, positive_int
from seeknet_core.errors import UserError, check_output_file


def d_change(boxes_a: np.ndarray, boxes_gt: np.ndarray) -> np.ndarray:
    """Pairwise relative-change distance between boxes and ground-truth boxes.

    Args:
        boxes_a: ``(N, 4)`` boxes (x_min, y_min, x_max, y_max), pixels (priors or predictions).
        boxes_gt: ``(M, 4)`` ground-truth boxes, same layout; width and height must be > 0.

    Returns:
        ``(N, M)`` float64 distances, sqrt(pixels).
    """
    a = np.asarray(boxes_a, dtype=np.float64).reshape(-1, 4)[:, None, :]
    g = np.asarray(boxes_gt, dtype=np.float64).reshape(-1, 4)[None, :, :]
    w = np.maximum(g[..., 2] - g[..., 0], 1e-6)
    h = np.maximum(g[..., 3] - g[..., 1], 1e-6)
    d = (a - g) ** 2
    return np.sqrt(d[..., 1] / h + d[..., 0] / w + d[..., 3] / h + d[..., 2] / w)


def _centred(sizes: np.ndarray) -> np.ndarray:
    """(N, 2) (width, height) -> (N, 4) boxes centred on the origin."""
    half = 0.5 * np.asarray(sizes, dtype=np.float64)
    return np.concatenate([-half, half], axis=1)


def kmeans_priors(
    sizes: np.ndarray, k: int, rng: np.random.Generator, iterations: int = 100
) -> np.ndarray:
    """k prior sizes from box sizes by k-means under d_change (boxes aligned at their centres).

    For centred boxes d_change^2 = (w_p - w)^2 / (2 w) + (h_p - h)^2 / (2 h), so the centroid
    that minimises the members' summed squared distance is the harmonic mean of their widths
    and of their heights; that is the update step. Seeding is k-means++ (Arthur and Vassilvitskii
    2007) under the same distance.

    Args:
        sizes: ``(N, 2)`` ground-truth (width, height), pixels, N >= k, all > 0.
        k: number of priors (the paper uses 21).
        rng: random generator for the seeding.
        iterations: maximum Lloyd iterations.

    Returns:
        ``(k, 2)`` float32 prior (width, height), sorted by area.

    Raises:
        UserError: too few boxes or non-positive sizes.
    """
    sizes = np.asarray(sizes, dtype=np.float64).reshape(-1, 2)
    if len(sizes) < k:
        raise UserError(f"k-means needs at least k={k} boxes, got {len(sizes)}")
    if np.any(sizes <= 0):
        raise UserError("box sizes must be positive (width, height) in pixels")
    boxes = _centred(sizes)
    centres = [sizes[rng.integers(len(sizes))]]
    for _ in range(1, k):
        dist = d_change(_centred(np.array(centres)), boxes).min(axis=0) ** 2
        total = dist.sum()
        if total <= 0:  # fewer distinct sizes than k: duplicate a centre
            centres.append(sizes[rng.integers(len(sizes))])
            continue
        centres.append(sizes[rng.choice(len(sizes), p=dist / total)])
    centroids = np.array(centres)
    for _ in range(iterations):
        assign = np.argmin(d_change(_centred(centroids), boxes), axis=0)
        updated = centroids.copy()
        for j in range(k):
            members = sizes[assign == j]
            if len(members):
                updated[j] = len(members) / np.sum(1.0 / members, axis=0)
        if np.allclose(updated, centroids):
            break
        centroids = updated
    order = np.argsort(centroids[:, 0] * centroids[:, 1])
    return centroids[order].astype(np.float32)


def match_priors(
    anchors: np.ndarray,
    gt_boxes: np.ndarray,
    gt_ignore: np.ndarray,
    positive_threshold: float,
    ignore_threshold: float,
    min_positives: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Assign anchors to ground-truth boxes by d_change instead of IoU.

    An anchor is positive for the ground-truth box it is closest to if that distance is below
    ``positive_threshold``; every box also gets its ``min_positives`` closest anchors (so a box
    no prior fits well is still learned). Anchors closer than ``ignore_threshold`` to any box
    without being positive, and anchors matched to an ignored box (e.g. a person with too few
    visible pixels to be findable), are ignored by the classification loss.

    Args:
        anchors: ``(A, 4)`` anchor boxes, pixels.
        gt_boxes: ``(G, 4)`` ground-truth amodal boxes, pixels.
        gt_ignore: ``(G,)`` bool, True for boxes that must be neither positive nor negative.
        positive_threshold: d_change below which an anchor is positive, sqrt(pixels).
        ignore_threshold: d_change below which a non-positive anchor is ignored, sqrt(pixels).
        min_positives: closest anchors forced positive per (non-ignored) box.

    Returns:
        ``matched (A,) int64``: index of the matched box, -1 negative, -2 ignored;
        ``distance (A,) float64``: d_change to the closest box (inf when G = 0).
    """
    n = len(anchors)
    matched = np.full(n, -1, dtype=np.int64)
    if len(gt_boxes) == 0:
        return matched, np.full(n, np.inf)
    gt_ignore = np.asarray(gt_ignore, dtype=bool)
    dist = d_change(anchors, gt_boxes)  # (A, G)
    best = np.argmin(dist, axis=1)
    best_dist = dist[np.arange(n), best]
    positive = best_dist < positive_threshold
    matched[positive] = best[positive]
    for g in np.flatnonzero(~gt_ignore):
        closest = np.argsort(dist[:, g])[:min_positives]
        matched[closest] = g
    near = (best_dist < ignore_threshold) & (matched < 0)
    matched[near] = -2
    matched[(matched >= 0) & gt_ignore[np.maximum(matched, 0)]] = -2
    return matched, best_dist


def save_priors(path: str | Path, priors: np.ndarray, meta: dict) -> None:
    """Write priors ``(P, 2)`` (width, height in network-input pixels) and provenance as JSON."""
    Path(path).write_text(
        json.dumps({"priors": np.asarray(priors, np.float64).round(2).tolist(), **meta}) + "\n"
    )


def load_priors(path: str | Path) -> np.ndarray:
    """Read priors written by :func:`save_priors` as ``(P, 2)`` float32."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such priors file (run `seeknet compute-priors`)")
    try:
        priors = np.asarray(json.loads(path.read_text())["priors"], dtype=np.float32)
    except (ValueError, KeyError, TypeError) as exc:
        raise UserError(f"{path}: not a priors file: {exc}") from exc
    if priors.ndim != 2 or priors.shape[1] != 2 or np.any(priors <= 0):
        raise UserError(f"{path}: priors must be a list of positive [width, height] pairs")
    return priors


def training_box_sizes(data: str | Path, input_width: int, input_height: int) -> np.ndarray:
    """(N, 2) amodal box (width, height) of the visible people of a synthetic dataset, scaled to
    the network input by the letterbox transform."""
    from seeknet_core.perception.datasets.synthetic import SyntheticDataset
    from seeknet_core.perception.preprocess import Letterbox

    sizes = []
    for frame in SyntheticDataset(data):
        sample = frame.sample
        keep = ~sample.ignore
        h, w = sample.image.shape[:2]
        scale = Letterbox.fit(w, h, input_width, input_height).scale
        boxes = sample.boxes[keep] * scale
        sizes.append(np.stack([boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]], 1))
    out = np.concatenate(sizes) if sizes else np.zeros((0, 2), np.float32)
    return out[(out[:, 0] >= 1.0) & (out[:, 1] >= 1.0)]


def add_arguments(parser) -> None:
    parser.add_argument("--data", required=True, help="synthetic training dataset folder")
    parser.add_argument("--out", required=True, help="priors JSON file to write")
    parser.add_argument("--k", type=positive_int, default=21, help="number of priors (paper: 21)")
    parser.add_argument(
        "--input-width", type=positive_int, default=192, help="network input, pixels"
    )
    parser.add_argument(
        "--input-height", type=positive_int, default=160, help="network input, pixels"
    )
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, help="k-means initialisation seed (default: 0)"
    )


def run(args) -> int:
    check_output_file(args.out)
    sizes = training_box_sizes(args.data, args.input_width, args.input_height)
    priors = kmeans_priors(sizes, args.k, np.random.default_rng(args.seed))
    meta = {
        "data": str(args.data),
        "boxes": len(sizes),
        "input_size": [args.input_width, args.input_height],
        "seed": args.seed,
        "distance": "d_change (SeekNet paper), k-means with harmonic-mean centroids",
    }
    save_priors(args.out, priors, meta)
    print(json.dumps({"out": str(args.out), "k": args.k, "boxes": len(sizes)}))
    return 0
