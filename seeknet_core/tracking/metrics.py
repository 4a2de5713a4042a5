"""Multi-object tracking metrics: CLEAR-MOT (MOTA), identity (IDF1), id switches and HOTA.

MOTA, MOTP, IDF1 and the counts come from ``motmetrics`` (py-motmetrics; Bernardin &
Stiefelhagen 2008 for CLEAR-MOT, Ristani et al. 2016 for IDF1). Its ``iou_matrix`` breaks on
numpy 2, so the distance matrices passed to it are computed here (``1 - IoU``, NaN below the
IoU threshold). HOTA is written here from its published definition (Luiten et al., "HOTA: A
Higher Order Metric for Evaluating Multi-Object Tracking", IJCV 2021): for each localisation
threshold alpha in 0.05, 0.10, ..., 0.95, ``HOTA_a = sqrt(DetA_a * AssA_a)`` with
``DetA = TP / (TP + FN + FP)`` and ``AssA = mean over TPs c of TPA(c) / (TPA(c) + FNA(c) +
FPA(c))``; HOTA is the mean over alpha. Matching maximises the similarity weighted by each
pair's association score over the whole sequence, the way the paper's reference code does.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import motmetrics as mm
import numpy as np
from scipy.optimize import linear_sum_assignment

from seeknet_core.tracking.association import iou_matrix

# Localisation thresholds of HOTA (Luiten et al. 2021, section 5).
HOTA_ALPHAS = np.arange(0.05, 0.96, 0.05)

MOTMETRICS_NAMES = {
    "num_frames": "frames",
    "mota": "mota",
    "motp": "motp",
    "idf1": "idf1",
    "idp": "idp",
    "idr": "idr",
    "num_switches": "id_switches",
    "num_false_positives": "false_positives",
    "num_misses": "misses",
    "num_objects": "gt_objects",
    "num_unique_objects": "gt_people",
    "mostly_tracked": "mostly_tracked",
    "mostly_lost": "mostly_lost",
    "num_fragmentations": "fragmentations",
}


@dataclass
class FrameTruth:
    """Ground truth and tracker output of one frame (boxes ``(x_min, y_min, x_max, y_max)``).

    ``ignore_boxes`` are people that should not count either way (e.g. almost fully hidden):
    tracker boxes that match one of them are removed before scoring, as MOTChallenge does with
    distractor classes.
    """

    gt_ids: np.ndarray  # (G,) int
    gt_boxes: np.ndarray  # (G, 4) pixels
    track_ids: np.ndarray  # (T,) int
    track_boxes: np.ndarray  # (T, 4) pixels
    ignore_boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))


def _drop_ignored(frame: FrameTruth, iou_threshold: float) -> tuple[np.ndarray, np.ndarray]:
    track_ids = np.asarray(frame.track_ids).reshape(-1)
    track_boxes = np.asarray(frame.track_boxes, dtype=np.float64).reshape(-1, 4)
    ignore = np.asarray(frame.ignore_boxes, dtype=np.float64).reshape(-1, 4)
    if not len(ignore) or not len(track_ids):
        return track_ids, track_boxes
    # Tracker boxes explained by a real person are kept; only the rest may match an ignored one.
    gt_iou = iou_matrix(frame.gt_boxes, track_boxes)
    explained = np.zeros(len(track_ids), dtype=bool)
    if gt_iou.size:
        rows, cols = linear_sum_assignment(-gt_iou)
        explained[cols[gt_iou[rows, cols] >= iou_threshold]] = True
    free = np.flatnonzero(~explained)
    iou = iou_matrix(ignore, track_boxes[free])
    drop = np.zeros(len(track_ids), dtype=bool)
    if iou.size:
        rows, cols = linear_sum_assignment(-iou)
        drop[free[cols[iou[rows, cols] >= iou_threshold]]] = True
    return track_ids[~drop], track_boxes[~drop]


def clear_identity_metrics(
    sequences: dict[str, list[FrameTruth]], iou_threshold: float = 0.5
) -> dict[str, dict[str, float]]:
    """MOTA, MOTP, IDF1, id switches and counts per sequence and ``"overall"`` (motmetrics).

    Args:
        sequences: name -> frames.
        iou_threshold: smallest IoU for a tracker box to count as a person (MOTChallenge: 0.5).

    Returns:
        name -> metric -> value; MOTP is ``1 - mean IoU`` of the matches (motmetrics' convention
        for IoU distances).
    """
    accumulators, names = [], []
    for name, frames in sequences.items():
        acc = mm.MOTAccumulator(auto_id=True)
        for frame in frames:
            track_ids, track_boxes = _drop_ignored(frame, iou_threshold)
            distance = 1.0 - iou_matrix(frame.gt_boxes, track_boxes)
            distance[distance > 1.0 - iou_threshold] = np.nan
            acc.update(
                [int(i) for i in np.asarray(frame.gt_ids).reshape(-1)],
                [int(i) for i in track_ids],
                distance,
            )
        accumulators.append(acc)
        names.append(name)
    host = mm.metrics.create()
    summary = host.compute_many(
        accumulators,
        metrics=[*MOTMETRICS_NAMES, "num_detections"],
        names=names,
        generate_overall=True,
    )
    results = {
        ("overall" if row == "OVERALL" else str(row)): {
            MOTMETRICS_NAMES[k]: float(summary.loc[row, k]) for k in MOTMETRICS_NAMES
        }
        for row in summary.index
    }
    # motmetrics' overall MOTP is NaN as soon as one sequence has no match (0 * NaN); it is the
    # match-weighted mean of the sequences' MOTP.
    matches = summary["num_detections"].drop("OVERALL")
    motp = summary["motp"].drop("OVERALL")
    used = matches > 0
    if used.any():
        results["overall"]["motp"] = float(
            (motp[used] * matches[used]).sum() / matches[used].sum()
        )
    return results


@dataclass
class _HotaCounts:
    tp: np.ndarray  # (A,) per alpha
    fn: np.ndarray
    fp: np.ndarray
    ass_sum: np.ndarray  # sum over TPs of the association accuracy of their pair
    loc_sum: np.ndarray  # sum over TPs of their IoU

    def add(self, other: _HotaCounts) -> _HotaCounts:
        return _HotaCounts(
            self.tp + other.tp,
            self.fn + other.fn,
            self.fp + other.fp,
            self.ass_sum + other.ass_sum,
            self.loc_sum + other.loc_sum,
        )

    def scores(self) -> dict[str, float]:
        det_a = self.tp / np.maximum(self.tp + self.fn + self.fp, 1.0)
        ass_a = self.ass_sum / np.maximum(self.tp, 1.0)
        loc_a = np.where(self.tp > 0, self.loc_sum / np.maximum(self.tp, 1.0), 1.0)
        hota_a = np.sqrt(det_a * ass_a)
        return {
            "hota": float(hota_a.mean()),
            "deta": float(det_a.mean()),
            "assa": float(ass_a.mean()),
            "loca": float(loc_a.mean()),
            "hota_050": float(hota_a[np.argmin(np.abs(HOTA_ALPHAS - 0.5))]),
        }


def _hota_counts(frames: list[FrameTruth], iou_threshold: float) -> _HotaCounts:
    n_alpha = len(HOTA_ALPHAS)
    cleaned = [(f, *_drop_ignored(f, iou_threshold)) for f in frames]
    gt_index = {
        int(i): k
        for k, i in enumerate(
            np.unique(
                np.concatenate(
                    [np.asarray(f.gt_ids).reshape(-1) for f in frames] + [np.zeros(0, int)]
                )
            )
        )
    }
    tr_index = {
        int(i): k
        for k, i in enumerate(
            np.unique(np.concatenate([ids for _, ids, _ in cleaned] + [np.zeros(0, int)]))
        )
    }
    n_gt, n_tr = len(gt_index), len(tr_index)
    gt_count, tr_count = np.zeros(n_gt), np.zeros(n_tr)
    potential = np.zeros((n_gt, n_tr))
    per_frame = []
    for frame, track_ids, track_boxes in cleaned:
        g = np.array([gt_index[int(i)] for i in np.asarray(frame.gt_ids).reshape(-1)], dtype=int)
        t = np.array([tr_index[int(i)] for i in track_ids], dtype=int)
        similarity = iou_matrix(frame.gt_boxes, track_boxes)
        per_frame.append((g, t, similarity))
        gt_count[g] += 1
        tr_count[t] += 1
        if similarity.size:
            # Each frame's similarity, normalised so one gt/tracker pair sums to at most 1.
            union = similarity.sum(1, keepdims=True) + similarity.sum(0, keepdims=True)
            normalised = similarity / np.maximum(union - similarity, np.finfo(float).eps)
            potential[np.ix_(g, t)] += normalised
    alignment = potential / np.maximum(gt_count[:, None] + tr_count[None, :] - potential, 1e-12)

    tp, fn, fp = np.zeros(n_alpha), np.zeros(n_alpha), np.zeros(n_alpha)
    loc_sum = np.zeros(n_alpha)
    match_count = np.zeros((n_alpha, n_gt, n_tr))
    for g, t, similarity in per_frame:
        if not len(g) or not len(t):
            fn += len(g)
            fp += len(t)
            continue
        score = alignment[np.ix_(g, t)] * similarity
        rows, cols = linear_sum_assignment(-score)
        for a, alpha in enumerate(HOTA_ALPHAS):
            ok = similarity[rows, cols] >= alpha - np.finfo(float).eps
            r, c = rows[ok], cols[ok]
            tp[a] += len(r)
            fn[a] += len(g) - len(r)
            fp[a] += len(t) - len(r)
            loc_sum[a] += similarity[r, c].sum()
            match_count[a, g[r], t[c]] += 1
    accuracy = match_count / np.maximum(
        gt_count[None, :, None] + tr_count[None, None, :] - match_count, 1.0
    )
    ass_sum = (match_count * accuracy).sum(axis=(1, 2))
    return _HotaCounts(tp, fn, fp, ass_sum, loc_sum)


def hota_metrics(
    sequences: dict[str, list[FrameTruth]], iou_threshold: float = 0.5
) -> dict[str, dict[str, float]]:
    """HOTA, DetA, AssA, LocA (means over alpha) and HOTA at alpha 0.5, per sequence and overall.

    Ids are per sequence; ``"overall"`` sums the TP/FN/FP counts of all sequences and weights
    each sequence's association and localisation by its TPs (as the reference code combines
    sequences). ``iou_threshold`` only decides which tracker boxes an ignore box removes.
    """
    results: dict[str, dict[str, float]] = {}
    total: _HotaCounts | None = None
    for name, frames in sequences.items():
        counts = _hota_counts(frames, iou_threshold)
        results[name] = counts.scores()
        total = counts if total is None else total.add(counts)
    if total is not None:
        results["overall"] = total.scores()
    return results


def tracking_metrics(
    sequences: dict[str, list[FrameTruth]], iou_threshold: float = 0.5
) -> dict[str, dict[str, float]]:
    """Every metric of this module, per sequence and overall, plus id switches per 100 frames."""
    clear = clear_identity_metrics(sequences, iou_threshold)
    hota = hota_metrics(sequences, iou_threshold)
    merged = {}
    for name, values in clear.items():
        row = {**values, **hota.get(name, {})}
        row["id_switches_per_100_frames"] = 100.0 * row["id_switches"] / max(row["frames"], 1.0)
        merged[name] = row
    return merged
