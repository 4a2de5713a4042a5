"""Table aggregation, CSV round trip, markdown and the generated results page."""

import json
import math

import numpy as np
import pytest

from seeknet_core.errors import UserError
from seeknet_core.evaluation.report import build_report
from seeknet_core.evaluation.tables import (
    aggregate,
    column_title,
    format_estimate,
    horizon_column,
    markdown_table,
    metric_columns,
    read_csv,
    write_csv,
)


def test_horizon_columns_and_titles():
    assert [horizon_column(h) for h in (0.08, 0.16, 0.32, 1.0, 3.0, 5.0)] == [
        "acc_80ms", "acc_160ms", "acc_320ms", "acc_1s", "acc_3s", "acc_5s",
    ]  # fmt: skip
    assert column_title("acc_80ms") == "after 80 ms"
    assert column_title("acc_3s") == "after 3 s"
    assert column_title("miou") == "mIoU"
    with pytest.raises(ValueError):
        horizon_column(0.0)


EPISODES = [
    {"training": "Passive", "testing": "Passive", "acc_cls": 0.5, "miou": 0.7},
    {"training": "Passive", "testing": "Passive", "acc_cls": 1.0, "miou": math.nan},
    {"training": "Passive", "testing": "Passive", "acc_cls": 0.75, "miou": 0.5},
    {"training": "SeekNet", "testing": "SeekNet", "acc_cls": 0.9, "miou": 0.6},
]


def test_aggregate_in_percent_with_t_intervals():
    rows = aggregate(EPISODES, ["acc_cls", "miou"])
    assert [(r["training"], r["testing"], r["episodes"]) for r in rows] == [
        ("Passive", "Passive", 3),
        ("SeekNet", "SeekNet", 1),
    ]
    # acc_cls 50, 100, 75: mean 75, s = 25, t_{0.975,2} = 4.302653 -> half width 62.1037,
    # the upper bound clipped to 100 %.
    assert rows[0]["acc_cls"] == pytest.approx(75.0)
    assert 75.0 - rows[0]["acc_cls_lo"] == pytest.approx(4.302653 * 25 / math.sqrt(3), abs=1e-4)
    assert rows[0]["acc_cls_hi"] == 100.0
    # The NaN episode is left out of mIoU: mean of 70 and 50.
    assert rows[0]["miou"] == pytest.approx(60.0)
    assert math.isnan(rows[1]["acc_cls_lo"])


def test_csv_round_trip_and_markdown(tmp_path):
    rows = aggregate(EPISODES, ["acc_cls", "miou"])
    path = tmp_path / "t.csv"
    write_csv(path, rows, ["acc_cls", "miou"])
    back = read_csv(path)
    assert back[0]["acc_cls"] == pytest.approx(75.0, abs=1e-3)
    assert math.isnan(back[1]["acc_cls_lo"])
    text = markdown_table(back, ["acc_cls", "miou"])
    assert "| Passive | Passive | 3 | 75.0 [12.9, 100.0] | 60.0 [0.0, 100.0] |" in text
    assert "| SeekNet | SeekNet | 1 | 90.0 | 60.0 |" in text
    assert format_estimate(math.nan, 0.0, 1.0) == "-"
    assert format_estimate(50.0, 48.0, 52.0) == "50.0 ± 2.0"


def test_report_is_built_from_files(tmp_path):
    columns = metric_columns((0.08, 1.0))
    episodes = [
        {"training": "Passive", "testing": "Passive", **{c: v for c in columns}}
        for v in (0.6, 0.8)
    ]
    write_csv(tmp_path / "table1.csv", aggregate(episodes, columns), columns)
    run = {
        "command": "seeknet eval --seed 3",
        "wall_time_s": 12.0,
        "episodes_per_cell": 2,
        "families": [5, 6],
        "seeds": "0-0",
        "columns": columns,
        "quick": True,
    }
    (tmp_path / "run.json").write_text(json.dumps(run))
    text = build_report(tmp_path, tmp_path / "docs" / "results.md")
    assert "seeknet eval --seed 3" in text
    assert "| Passive | Passive | 2 | 70.0 [0.0, 100.0] |" in text
    assert "87.5" in text  # the paper's Passive/Passive Acc_cls beside ours
    assert "Acc_cls: ours 70.0 across rows, the paper's 87.4-87.7." in text
    assert "Fewer episodes than the target" not in text  # a quick run says nothing of it
    run.update(quick=False, command="seeknet eval --out r --episodes 1 --workers 2")
    (tmp_path / "run.json").write_text(json.dumps(run))
    text = build_report(tmp_path, tmp_path / "docs" / "results.md")
    assert "`seeknet eval --out r --episodes 100 --workers 2` runs 200 per cell" in text
    assert "about 0.3 h at this run's rate, 6.0 s per episode over 1 cells" in text
    (tmp_path / "run.json").unlink()
    with pytest.raises(UserError, match=r"run\.json"):
        build_report(tmp_path, tmp_path / "results.md")


def test_mota_intervals_are_not_clipped_at_zero():
    episodes = [{"training": "A", "testing": "B", "acc_tr": v} for v in (-0.2, 0.1, 0.4)]
    row = aggregate(episodes, ["acc_tr"])[0]
    assert row["acc_tr"] == pytest.approx(10.0)
    assert row["acc_tr_lo"] == pytest.approx(10.0 - 4.302653 * 30.0 / math.sqrt(3), abs=1e-3)


def test_aggregate_groups_by_pair_in_first_seen_order():
    episodes = [{"training": t, "testing": "Passive", "acc_cls": 1.0} for t in "BAB"]
    assert [r["training"] for r in aggregate(episodes, ["acc_cls"])] == ["B", "A"]
    assert np.isclose(aggregate(episodes, ["acc_cls"])[0]["acc_cls"], 100.0)


def test_side_by_side_falls_back_to_the_papers_shortestpath_row():
    from seeknet_core.evaluation import paper
    from seeknet_core.evaluation.report import side_by_side

    rows = [
        {"training": "Default", "testing": "Passive", "acc_cls": 61.25, "acc_80ms": math.nan},
        {"training": "SeekNet", "testing": "SeekNet", "acc_cls": 70.0, "acc_80ms": 71.0},
        {"training": "Default", "testing": "Greedy", "acc_cls": 50.0, "acc_80ms": 50.0},
    ]
    text = side_by_side(rows, paper.TABLE1, ["acc_cls", "acc_80ms"])
    assert "| Default/Passive | ShortestPath/Passive | 61.2 / 87.4 | - / 87.6 |" in text
    assert "| SeekNet/SeekNet | SeekNet/SeekNet | 70.0 / 87.6 | 71.0 / 88.3 |" in text
    assert "| Default/Greedy | none | 50.0 / - | 50.0 / - |" in text


def test_best_line_reports_ties_and_overlaps():
    from seeknet_core.evaluation.report import _best_line

    def row(name, mean, lo, hi):
        return {"training": "T", "testing": name, "acc_cls": mean, "acc_cls_lo": lo,
                "acc_cls_hi": hi}  # fmt: skip

    assert "a tie at 50.0 between T/a, T/b" in _best_line(
        [row("a", 50.0, 40, 60), row("b", 50.0, 45, 55)], "acc_cls"
    )
    text = _best_line([row("a", 70.0, 65, 75), row("b", 60.0, 50, 66), row("c", 40.0, 30, 50)],
                      "acc_cls")  # fmt: skip
    assert text == "- Highest Acc_cls: T/a (70.0); its 95% interval overlaps those of T/b."


def test_report_of_a_screening_only_folder_says_the_tables_were_not_run(tmp_path):
    (tmp_path / "screening.md").write_text("| Method | Robots |\n|---|---|\n| Passive | 1 |\n")
    (tmp_path / "screening_run.json").write_text(json.dumps(
        {"command": "seeknet screening --out r", "wall_time_s": 5.0, "detector": "network",
         "dt": 0.1}
    ))  # fmt: skip
    text = build_report(tmp_path, tmp_path / "docs" / "results.md")
    assert "Tables I and II were not run" in text
    assert "seeknet screening --out r" in text and "| Passive | 1 |" in text
