"""Table I and Table II from per-episode results: aggregation with CIs, CSV and markdown.

Per-episode metrics are fractions in [0, 1]; tables print percent. Each table row is one
(training, testing) pair: the path whose views trained the perception model and the path the
robot moves along at test time (the paper's "Moving Path" columns).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from seeknet_core.evaluation.stats import PERCENT, Estimate, mean_ci


def horizon_column(seconds: float) -> str:
    """Column of the accuracy after ``seconds`` of movement: 0.08 -> 'acc_80ms', 3 -> 'acc_3s'."""
    milliseconds = round(seconds * 1000.0)
    if milliseconds <= 0:
        raise ValueError(f"horizon must be > 0 s, got {seconds}")
    if milliseconds % 1000 == 0:
        return f"acc_{milliseconds // 1000}s"
    return f"acc_{milliseconds}ms"


def metric_columns(horizons: Sequence[float]) -> list[str]:
    """The Table I metric columns, in order."""
    return ["acc_cls", "miou", "acc_tr", "acc_c19", *(horizon_column(h) for h in horizons)]


# Range of each metric in percent, to clip CIs: all are in [0, 100] except MOTA (Acc_tr), which
# is negative when there are more errors than ground-truth boxes.
COLUMN_BOUNDS = {"acc_tr": (-math.inf, 100.0)}

COLUMN_TITLES = {
    "acc_cls": "Acc_cls",
    "miou": "mIoU",
    "acc_tr": "Acc_tr",
    "acc_c19": "Acc_C19",
}


def column_title(column: str) -> str:
    """Human title of a column: 'acc_cls' -> 'Acc_cls', 'acc_80ms' -> 'after 80 ms'."""
    if column in COLUMN_TITLES:
        return COLUMN_TITLES[column]
    amount = column.removeprefix("acc_")
    if amount.endswith("ms"):
        return f"after {amount[:-2]} ms"
    return f"after {amount[:-1]} s"


def aggregate(
    episodes: Iterable[Mapping[str, Any]], columns: Sequence[str], confidence: float = 0.95
) -> list[dict[str, Any]]:
    """One row per (training, testing) pair: episode count and each column's mean and CI.

    Args:
        episodes: per-episode records with keys ``training``, ``testing`` and ``columns``
            (fractions; NaN where undefined).
        columns: metric keys to aggregate.
        confidence: CI coverage.

    Returns:
        Rows in first-seen pair order, with ``<column>``, ``<column>_lo``, ``<column>_hi`` in
        percent and ``episodes`` (the number of episodes of the pair).
    """
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for episode in episodes:
        groups.setdefault((str(episode["training"]), str(episode["testing"])), []).append(episode)
    rows = []
    for (training, testing), members in groups.items():
        row: dict[str, Any] = {
            "training": training,
            "testing": testing,
            "episodes": len(members),
        }
        for column in columns:
            values = np.array([float(m.get(column, math.nan)) for m in members]) * 100.0
            estimate = mean_ci(values, confidence, COLUMN_BOUNDS.get(column, PERCENT))
            row[column], row[f"{column}_lo"], row[f"{column}_hi"] = (
                estimate.mean,
                estimate.lo,
                estimate.hi,
            )
        rows.append(row)
    return rows


def write_csv(path: Path, rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> None:
    """Write rows with ``training, testing, episodes`` then each column and its CI bounds."""
    fields = ["training", "testing", "episodes"]
    for column in columns:
        fields += [column, f"{column}_lo", f"{column}_hi"]
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _csv_value(row.get(k, "")) for k in fields})


def _csv_value(value: object) -> object:
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.3f}"
    return value


def read_csv(path: Path) -> list[dict[str, Any]]:
    """Rows written by :func:`write_csv`, numbers as floats (NaN for empty cells)."""
    rows = []
    with path.open(newline="") as handle:
        for raw in csv.DictReader(handle):
            row: dict[str, Any] = {}
            for key, value in raw.items():
                if key in ("training", "testing"):
                    row[key] = value
                elif key == "episodes":
                    row[key] = int(value)
                else:
                    row[key] = float(value) if value != "" else math.nan
            rows.append(row)
    return rows


def format_estimate(mean: float, lo: float, hi: float) -> str:
    """'87.5 ± 1.2' (mean ± CI half width), '75.0 [12.9, 100.0]' when the interval was clipped
    to the metric's range (asymmetric), '87.5' without CI, '-' when undefined."""
    if math.isnan(mean):
        return "-"
    if math.isnan(lo) or math.isnan(hi):
        return f"{mean:.1f}"
    if abs((mean - lo) - (hi - mean)) > 0.05:
        return f"{mean:.1f} [{lo:.1f}, {hi:.1f}]"
    return f"{mean:.1f} ± {Estimate(mean, lo, hi, 0).half_width:.1f}"


def markdown_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """Our rows as a markdown table: training, testing, n, then 'mean ± CI half width' cells."""
    header = ["Training", "Testing", "n", *(column_title(c) for c in columns)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = [str(row["training"]), str(row["testing"]), str(row["episodes"])]
        for column in columns:
            cells.append(
                format_estimate(
                    float(row[column]),
                    float(row[f"{column}_lo"]),
                    float(row[f"{column}_hi"]),
                )
            )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def paper_markdown_table(
    paper: Mapping[tuple[str, str], Mapping[str, float | None]], columns: Sequence[str]
) -> str:
    """The paper's rows in the same layout ('-' where it reports nothing)."""
    header = ["Training", "Testing", *(column_title(c) for c in columns)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for (training, testing), values in paper.items():
        cells = [training, testing]
        for column in columns:
            value = values.get(column)
            cells.append("-" if value is None else f"{value:.1f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
