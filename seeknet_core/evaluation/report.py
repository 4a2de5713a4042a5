"""``docs/results.md`` generated from a results folder (``seeknet eval --report``), never typed.

Reads what ``seeknet eval`` and ``seeknet screening`` wrote (``run.json``, ``table1.csv``,
``table2.csv``, ``screening.csv``, the PNGs) and writes the markdown page: how the numbers were
made, the metric definitions, our tables with 95% CIs next to the paper's, and where and why
ours differ. Numbers in the prose are computed from the files here, not written by hand.
"""

from __future__ import annotations

import json
import math
import os
import shlex
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from seeknet_core.errors import UserError
from seeknet_core.evaluation import paper
from seeknet_core.evaluation.tables import (
    column_title,
    markdown_table,
    paper_markdown_table,
    read_csv,
)

TARGET_EPISODES_PER_CELL = 200  # issue 7: "at least 200 episodes per cell"

METRIC_DEFINITIONS = """\
All metrics are computed per episode and then averaged over episodes; the ± is the half width
of the 95% Student-t confidence interval over episodes (`seeknet_core/evaluation/stats.py`);
where that interval crosses 0 or 100 % it is clipped and printed as [low, high] instead.
The paper names its metrics but does not define them beyond a sentence ("classification
accuracy (Acc_cls), and segmentation accuracy as mean Intersection-over-Union (IoU) on the first
frame of detection ... tracking accuracy (Acc_tr) ... change in classification accuracy
(Δacc^h)"), so these are our definitions from those words:

- **First frame of detection**: the first camera frame of the episode, before the robot has
  moved (t = 0).
- **Acc_cls**: person classification accuracy on that frame, with the perception package's
  rule (`seeknet_core/perception/evaluate.py`, `match_people`): the evaluated people are those
  with at least 16 visible pixels; detections at the operating threshold (the segmenter's
  default score threshold, `score_threshold` in `config.yaml`), in
  descending score, each take the unmatched person of highest amodal-box IoU if that IoU is
  >= 0.5 (PASCAL VOC); Acc_cls = matched evaluated people / evaluated people.
- **mIoU**: the mean, over the evaluated people of that frame, of the IoU between the matched
  detection's amodal mask and the true amodal mask (a missed person counts 0): the amodal
  segmentation accuracy. The visible-mask mIoU is in `episodes.csv` (`visible_miou`).
- **Acc_tr**: MOTA (CLEAR-MOT multiple object tracking accuracy, `1 - (misses + false
  positives + id switches) / ground-truth boxes` at IoU >= 0.5) of the whole episode, as the
  tracking package defines Acc_tr (`docs/tracking.md`), with the simulator's person ids as
  ground truth (people with visible fraction >= 0.1 count; less-seen people are ignored).
  IDF1 and HOTA are in `episodes.csv`.
- **Accuracy after h of movement** (the paper's Δacc^h columns, 80/160/320 ms, and our extra
  1/3/5 s): the classification accuracy, with the same rule as Acc_cls, of the people seen on
  the first frame (the recognition targets), measured on the frame taken h after the robot
  started moving along the testing path. A target that left the view counts as missed.
  The paper's column title says "change in", but its numbers are accuracies (87-90 %), so we
  report the accuracy and keep the change (accuracy minus Acc_cls) in `episodes.csv`.
  (`seeknet eval-policy`'s `acc_1s`/`acc_3s` in `results/policy_eval.json` measure only the
  weakly detected first-frame people, the policy's targets, so they differ from these.)
- **Acc_C19** (Table II): the fraction of the people of the scene whose screening outcome
  (positive if a cough or flush marker is decided present) is right at the end of the episode;
  a person whose cough or flush was never observed by any screener counts as wrong. See
  `seeknet_core/screening/fusion.py` and `docs/screening.md`.
"""

WHY_DIFFERENT = """\
Why our numbers differ from the paper's:

- **Not their simulator, not their data.** The paper trains perception on OCHuman and JTA
  and runs the policy in Stage; we train and test on our own 2.5D renderer
  (`sim_bridge/camera.py`) with its scenario families 1-4 for training and 5-6 held out. The
  scenes, the people, their occlusions and the image statistics are different, so absolute
  accuracies are not comparable; only the ordering of methods within one table is.
- **Definitions.** The paper does not define its metrics, matching thresholds or episode
  counts; ours are written above. Its Δacc^h numbers are at 80/160/320 ms; at the speeds of
  the action space (v ≤ 1 m/s) the robot moves at most 8/16/32 cm in that time, so within our
  confidence intervals these columns barely differ from the first frame; we add 1/3/5 s.
- **Confidence intervals.** The paper reports single numbers without intervals; where our
  intervals overlap, our data do not order the methods.
- **Training column.** Passive, ShortestPath and SeekNet mean perception models trained on
  views rendered while the robot stood at its start, drove the shortest path to its goal or
  ran the SeekNet policy, on families 1-4, with the same training config, seed and number of
  optimiser steps (table "Perception models" above; a model the run did not have is named in
  its notes); "Default" is the packaged checkpoint, trained on
  `seeknet make-perception-data`'s views (a randomly moving robot turned towards people) for
  longer. The paper trains on OCHuman and JTA, so its Training column changes more than ours
  can: our views along a path differ from each other mostly in viewpoint, not in image source.
- **Budget.** Everything here was trained and run on 2 shared CPU cores; the run's episode
  count and wall time are stated above. The paper trained on two GPUs.
"""


RESUMED_NOTE = " (this invocation only: it resumed an interrupted or shorter run)"


def _load_run(results: Path) -> dict:
    path = results / "run.json"
    if not path.is_file():
        raise UserError(f"{path}: no such file; run `seeknet eval` first (it writes run.json)")
    return json.loads(path.read_text())


def _range(rows: Sequence[Mapping[str, Any]], column: str) -> tuple[float, float]:
    values = [float(r[column]) for r in rows if not math.isnan(float(r[column]))]
    return (min(values), max(values)) if values else (math.nan, math.nan)


def _paper_range(table: Mapping[tuple[str, str], Mapping[str, float | None]], column: str):
    values = [v[column] for v in table.values() if v.get(column) is not None]
    return (min(values), max(values)) if values else (math.nan, math.nan)


def _span(low: float, high: float) -> str:
    return f"{low:.1f}" if round(low, 1) == round(high, 1) else f"{low:.1f}-{high:.1f}"


def _comparison_lines(
    rows: Sequence[Mapping[str, Any]],
    table: Mapping[tuple[str, str], Mapping[str, float | None]],
    columns: Sequence[str],
) -> list[str]:
    lines = []
    for column in columns:
        ours = _range(rows, column)
        theirs = _paper_range(table, column)
        if math.isnan(ours[0]) or math.isnan(theirs[0]):
            continue
        lines.append(
            f"- {column_title(column)}: ours {_span(*ours)} across rows, the paper's "
            f"{_span(*theirs)}."
        )
    return lines


def side_by_side(
    rows: Sequence[Mapping[str, Any]],
    table: Mapping[tuple[str, str], Mapping[str, float | None]],
    columns: Sequence[str],
) -> str:
    """Markdown rows 'ours / paper' per column, matched by (training, testing)."""
    header = ["Ours", "Paper's row", *(column_title(c) for c in columns)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        key = (str(row["training"]), str(row["testing"]))
        if key not in table:
            key = ("ShortestPath", key[1])
        values = table.get(key, {})
        cells = [f"{row['training']}/{row['testing']}", "/".join(key) if values else "none"]
        for column in columns:
            ours = float(row[column])
            theirs = values.get(column)
            cells.append(
                ("-" if math.isnan(ours) else f"{ours:.1f}")
                + " / "
                + ("-" if theirs is None else f"{theirs:.1f}")
            )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _best_line(rows: Sequence[Mapping[str, Any]], column: str) -> str | None:
    """Which row is highest in ``column`` and which rows' intervals overlap it."""
    valid = [r for r in rows if not math.isnan(float(r[column]))]
    if len(valid) < 2:
        return None
    top = max(round(float(r[column]), 1) for r in valid)
    best = [r for r in valid if round(float(r[column]), 1) == top]
    names = ", ".join(f"{r['training']}/{r['testing']}" for r in best)
    if len(best) > 1:
        return f"- Highest {column_title(column)}: a tie at {top:.1f} between {names}."
    lead = best[0]
    overlapping = [
        f"{r['training']}/{r['testing']}"
        for r in valid
        if r is not lead and float(r[f"{column}_hi"]) >= float(lead[f"{column}_lo"])
    ]
    text = f"- Highest {column_title(column)}: {names} ({top:.1f})"
    if overlapping:
        text += "; its 95% interval overlaps those of " + ", ".join(overlapping)
    return text + "."


def _figure(results: Path, docs_dir: Path, name: str, caption: str) -> str | None:
    path = results / name
    if not path.is_file():
        return None
    return f"![{caption}]({os.path.relpath(path, docs_dir)})\n\n*{caption}*"


def command_with_episodes(command: str, per_family: int) -> str:
    """``command`` with ``--episodes`` set to ``per_family`` (added if absent)."""
    parts = shlex.split(command)
    if "--episodes" in parts:
        parts[parts.index("--episodes") + 1] = str(per_family)
    else:
        parts += ["--episodes", str(per_family)]
    return shlex.join(parts)


def _target_lines(run: Mapping[str, Any], cells: int) -> list[str]:
    """Where a full run has fewer episodes per cell than the issue's target: the command that
    runs the target and its time at this run's rate (wall time per episode)."""
    done = int(run["episodes_per_cell"])
    if run.get("quick") or done >= TARGET_EPISODES_PER_CELL:
        return []
    per_family = math.ceil(TARGET_EPISODES_PER_CELL / len(run["families"]))
    hours = run["wall_time_s"] / (done * cells) * TARGET_EPISODES_PER_CELL * cells / 3600.0
    return [
        f"- Fewer episodes than the target: {done} per cell, the issue asks for at least "
        f"{TARGET_EPISODES_PER_CELL}. `{command_with_episodes(run['command'], per_family)}` "
        f"runs {per_family * len(run['families'])} per cell (about {hours:.1f} h at this run's "
        f"rate, {run['wall_time_s'] / (done * cells):.1f} s per episode over {cells} cells)."
    ]


def _models_section(run: Mapping[str, Any]) -> list[str]:
    """The perception model behind each training path (from ``run.json``, read off the
    checkpoints' cards)."""
    models = run.get("perception_models") or []
    if not models:
        return []
    out = ["Perception models (the Training column), from their checkpoint cards:", "",
           "| Training | Checkpoint | Optimiser steps | Training wall time | Frames | Data |",
           "|---|---|---|---|---|---|"]  # fmt: skip
    for m in models:
        wall = "-" if m.get("train_wall_time_s") is None else f"{m['train_wall_time_s']:.0f} s"
        data = f"`{m['data_command']}`" if m.get("data_command") else "-"
        out.append(f"| {m['training']} | `{m['checkpoint']}` | {m.get('steps') or '-'} | {wall} "
                   f"| {m.get('frames') or '-'} | {data} |")  # fmt: skip
    return [*out, ""]


def _tables_section(results: Path, docs_path: Path) -> list[str]:
    """How the tables were made, the metrics, Table I and Table II (from run.json, CSVs)."""
    run = _load_run(results)
    table1_path = results / "table1.csv"
    if not table1_path.is_file():
        raise UserError(f"{table1_path}: no such file; run `seeknet eval` first")
    table1 = read_csv(table1_path)
    table2_path = results / "table2.csv"
    table2 = read_csv(table2_path) if table2_path.is_file() else []
    horizons = [c for c in run["columns"] if c.startswith("acc_") and c[4:5].isdigit()]
    columns1 = ["acc_cls", "miou", "acc_tr", *horizons]
    out = [
        "## How these numbers were made",
        "",
        f"- Command: `{run['command']}`",
        f"- Wall time: {run['wall_time_s']:.0f} s"
        f"{RESUMED_NOTE if run.get('resumed') else ''}"
        f" on {run.get('machine', 'this machine')}; "
        f"finished {run.get('finished', '?')}; git revision `{run.get('git_revision', '?')}`.",
        f"- Episodes: {run['episodes_per_cell']} per (training, testing) cell, held-out scenario "
        f"families {run['families']}, episode seeds {run['seeds']} (fixed); mode: "
        f"{'quick (pipeline check, not numbers)' if run.get('quick') else 'full'}.",
        f"- Config used: `{os.path.relpath(results / 'config.yaml', docs_path.parent)}`.",
        *_target_lines(run, len(table1) + len(table2)),
        "",
    ]
    if run.get("notes"):
        out += ["Notes on this run:", "", *[f"- {n}" for n in run["notes"]], ""]
    out += _models_section(run)
    out += ["## Metrics", "", METRIC_DEFINITIONS, "## Table I: comparison with baselines", ""]
    out += ["Ours (percent, mean ± 95% CI half width, n = episodes):", ""]
    out += [markdown_table(table1, columns1), ""]
    out += ["The paper's Table I (percent, no intervals given):", ""]
    out += [paper_markdown_table(paper.TABLE1, [c for c in columns1 if c in _paper_columns()]), ""]
    out += ["Side by side, ours / the paper's, for the paper's columns (where the paper has no "
            "row with our training path, its ShortestPath-trained row of the same testing path):",
            ""]  # fmt: skip
    out += [side_by_side(table1, paper.TABLE1, [c for c in columns1 if c in _paper_columns()]), ""]
    out += _comparison_lines(table1, paper.TABLE1, columns1)
    out += [line for c in columns1 if (line := _best_line(table1, c))]
    out += [""]
    if table2:
        columns2 = ["acc_cls", "miou", "acc_tr", "acc_c19", *horizons]
        out += ["## Table II: screening for visual markers", "", "Ours:", ""]
        out += [markdown_table(table2, columns2), "", "The paper's Table II:", ""]
        out += [paper_markdown_table(paper.TABLE2, [c for c in columns2 if c in _paper_columns()])]
        out += ["", *_comparison_lines(table2, paper.TABLE2, columns2), ""]
    return out


def _screening_section(results: Path) -> list[str]:
    """The multi-robot screening summary (from screening.md and screening_run.json)."""
    out = ["## Multi-robot screening", ""]
    run_file = results / "screening_run.json"
    if run_file.is_file():
        info = json.loads(run_file.read_text())
        out += [
            f"- Command: `{info['command']}`; wall time {info['wall_time_s']:.0f} s"
            f"{RESUMED_NOTE if info.get('resumed') else ''}"
            f"; people found by the `{info['detector']}` detector; step {info['dt']} s.",
            "",
        ]
    out += [
        "Percent of the crowd screened with confidence > lambda at the given times, and "
        "Acc_C19 at the end (mean ± 95% CI over episodes; every robot count screens the "
        "same crowds):",
        "",
        (results / "screening.md").read_text().strip(),
        "",
    ]
    return out


def build_report(results: Path, docs_path: Path) -> str:
    """The markdown of ``docs/results.md`` from the files in ``results``.

    Tables I and II come from ``seeknet eval``'s files, the screening section from
    ``seeknet screening``'s; a folder with only the latter gets a page that says the tables
    were not run.

    Raises:
        UserError: if ``results`` holds neither ``run.json`` nor ``screening.md``, or
            ``run.json`` without ``table1.csv``.
    """
    has_tables = (results / "run.json").is_file()
    has_screening = (results / "screening.md").is_file()
    if not has_tables and not has_screening:
        _load_run(results)  # raises the run.json error
    out = [
        "# Results: the paper's tables on our simulator",
        "",
        "<!-- Generated by `seeknet eval --report` from the files in "
        f"`{os.path.relpath(results, docs_path.parent)}/`; do not edit by hand. -->",
        "",
    ]
    if has_tables:
        out += _tables_section(results, docs_path)
    else:
        out += [
            "**Tables I and II were not run into this folder** (no `run.json` from "
            "`seeknet eval`); only the screening experiment below was.",
            "",
        ]
    if has_screening:
        out += _screening_section(results)
    out += [WHY_DIFFERENT, "## Figures", ""]
    for name, caption in (
        ("accuracy_over_time.png", "Classification accuracy of the first frame's people over "
         "time, per method, with 95% CI bands"),
        ("trajectories.png", "Trajectories with viewpoints and detection confidences"),
        ("scenarios.png", "The six scenario families (5 and 6 held out)"),
        ("screening_over_time.png", "Fraction of the crowd screened with confidence > lambda"),
        ("screening_trajectories.png", "Two robots sharing the screening of a crowd: robot 1 "
         "blue, robot 2 orange, viewpoints with the mean screening confidence of the people "
         "each robot detects"),
    ):  # fmt: skip
        figure = _figure(results, docs_path.parent, name, caption)
        if figure:
            out += [figure, ""]
    return "\n".join(out).rstrip() + "\n"


def _paper_columns() -> set[str]:
    columns: set[str] = set()
    for table in (paper.TABLE1, paper.TABLE2):
        for values in table.values():
            columns.update(values)
    return columns


def write_report(results: Path, docs_path: Path) -> Path:
    """Write :func:`build_report` to ``docs_path`` and return it."""
    docs_path.parent.mkdir(parents=True, exist_ok=True)
    docs_path.write_text(build_report(results, docs_path))
    return docs_path


README_BEGIN = "<!-- results:begin (generated by seeknet eval --report --readme; do not edit) -->"
README_END = "<!-- results:end -->"


def readme_section(results: Path, docs_path: Path) -> str:
    """The README's results section: Tables I and II side by side with the paper's, from the
    files in ``results`` (intervals and everything else on the page at ``docs_path``)."""
    run = _load_run(results)
    table1 = read_csv(results / "table1.csv")
    table2_path = results / "table2.csv"
    table2 = read_csv(table2_path) if table2_path.is_file() else []
    horizons = [c for c in run["columns"] if c.startswith("acc_") and c[4:5].isdigit()]
    shown = _paper_columns() | {"acc_1s", "acc_3s"}
    columns1 = [c for c in ("acc_cls", "miou", "acc_tr", *horizons) if c in shown]
    out = [
        f"Ours / the paper's, percent; {run['episodes_per_cell']} episodes per cell on the "
        f"held-out families {run['families']} (seeds {run['seeds']}); 95% intervals, the "
        f"command and the metric definitions on [{docs_path.name}]({docs_path.as_posix()}). "
        "Where the paper has no row with our training path, ours sits beside its "
        "ShortestPath-trained row of the same testing path; it has no 1 s and 3 s columns.",
        "",
        "Table I:",
        "",
        side_by_side(table1, paper.TABLE1, columns1),
    ]
    if table2:
        columns2 = ["acc_cls", "miou", "acc_tr", "acc_c19"]
        out += ["", "Table II (screening):", "", side_by_side(table2, paper.TABLE2, columns2)]
    out += ["", "The metrics:", "", METRIC_DEFINITIONS.rstrip()]
    return "\n".join(out)


def update_readme(readme: Path, results: Path, docs_path: Path) -> Path:
    """Replace the text between ``README_BEGIN`` and ``README_END`` in ``readme`` by
    :func:`readme_section` (``docs_path`` relative to the README).

    Raises:
        UserError: the README lacks the two marker lines.
    """
    text = readme.read_text()
    if README_BEGIN not in text or README_END not in text:
        raise UserError(
            f"{readme}: no results section to regenerate; put the lines\n{README_BEGIN}\n"
            f"{README_END}\nwhere it should go"
        )
    head, rest = text.split(README_BEGIN, 1)
    _, tail = rest.split(README_END, 1)
    link = Path(os.path.relpath(docs_path, readme.parent))
    section = readme_section(results, link)
    readme.write_text(f"{head}{README_BEGIN}\n{section}\n{README_END}{tail}")
    return readme
