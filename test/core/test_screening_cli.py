"""``seeknet screening`` end to end on a short run (ground-truth detections, no checkpoints)."""

import csv
import json
import pickle

import numpy as np
import yaml

from seeknet_core.evaluation.harness import EvalConfig
from seeknet_core.evaluation.methods import Pipeline
from seeknet_ros.cli import main
from sim_bridge.scenarios import build_scenario


def test_short_screening_run_writes_summary_curves_and_figure(tmp_path):
    config = tmp_path / "screening.yaml"
    config.write_text(yaml.safe_dump({
        "methods": ["Passive", "ShortestPath"], "robots": [1, 2], "families": [5],
        "episodes_per_family": 2, "duration": 2.0, "report_times": [1.0, 2.0],
    }))  # fmt: skip
    out = tmp_path / "results"
    assert main(["screening", "--config", str(config), "--out", str(out),
                 "--detector", "ground-truth"]) == 0  # fmt: skip
    rows = list(csv.DictReader((out / "screening.csv").open()))
    assert [(r["method"], r["robots"]) for r in rows] == [
        ("Passive", "1"),
        ("Passive", "2"),
        ("ShortestPath", "1"),
        ("ShortestPath", "2"),
    ]
    for row in rows:
        assert row["episodes"] == "2"
        assert 0.0 <= float(row["screened_2s"]) <= 100.0
    curves = list(csv.DictReader((out / "screening_curves.csv").open()))
    assert len(curves) == 4 * 21  # 0..2 s at 0.1 s, per cell
    assert (out / "screening_over_time.png").stat().st_size > 1000
    assert (out / "screening_trajectories.png").stat().st_size > 1000
    run = json.loads((out / "screening_run.json").read_text())
    assert run["detector"] == "ground-truth" and "--detector ground-truth" in run["command"]
    assert "| Passive | 2 | 2 |" in (out / "screening.md").read_text()


def test_unknown_method_is_a_clear_error(tmp_path, capsys):
    config = tmp_path / "screening.yaml"
    config.write_text(yaml.safe_dump({"methods": ["Teleport"], "duration": 1.0,
                                      "report_times": [1.0]}))  # fmt: skip
    code = main(["screening", "--config", str(config), "--out", str(tmp_path),
                 "--detector", "ground-truth"])  # fmt: skip
    assert code == 2
    assert "Teleport" in capsys.readouterr().err


def test_one_and_two_robots_screen_the_same_crowd():
    pipeline = Pipeline(EvalConfig(families=(6,)))
    crowds = []
    for robots in (1, 2):
        runner, view = pipeline.runner("SeekNet", "Passive", screening=True, n_robots=robots,
                                       detector="ground-truth", crowd_robots=2)  # fmt: skip
        assert view is None
        runner.reset(4, 6)
        assert len(runner.env.world.robots) == robots
        crowds.append(np.array([p.position for p in runner.env.world.people]))
    np.testing.assert_allclose(crowds[0], crowds[1])
    expected = np.array([p.position for p in build_scenario(6, 4, n_robots=2).people])
    np.testing.assert_allclose(crowds[0], expected)


def test_a_resumed_run_adds_episodes_to_the_finished_ones(tmp_path):
    config = tmp_path / "screening.yaml"
    config.write_text(yaml.safe_dump({
        "methods": ["Passive"], "robots": [1], "families": [5], "episodes_per_family": 1,
        "duration": 1.0, "report_times": [1.0],
    }))  # fmt: skip
    out = tmp_path / "results"
    command = ["screening", "--config", str(config), "--out", str(out),
               "--detector", "ground-truth"]  # fmt: skip
    assert main(command) == 0
    (stored,) = (out / "screening_cache").rglob("*.pkl")
    key, episode = pickle.loads(stored.read_bytes())
    episode.screened[:] = 1.0  # a value the run never computes: everyone screened at once
    stored.write_bytes(pickle.dumps((key, episode)))
    assert main([*command, "--episodes", "2", "--resume"]) == 0
    (row,) = csv.DictReader((out / "screening.csv").open())
    assert row["episodes"] == "2" and float(row["screened_1s"]) >= 50.0
    assert len(list((out / "screening_cache").rglob("*.pkl"))) == 2
    assert main([*command, "--episodes", "2"]) == 0  # no --resume: both episodes rerun
    (row,) = csv.DictReader((out / "screening.csv").open())
    assert float(row["screened_1s"]) < 50.0


def test_the_recorded_commands_parse_back_to_the_same_options():
    import argparse
    import shlex

    from seeknet_core.evaluation import cli as eval_cli
    from seeknet_core.screening import cli as screening_cli

    cases = (
        (eval_cli, ["--config", "t.yaml", "--out", "r", "--seed", "3", "--episodes", "5",
                    "--workers", "2", "--resume"]),
        (eval_cli, ["--out", "r", "--quick"]),
        (screening_cli, ["--config", "s.yaml", "--policy", "p.pt", "--out", "r",
                         "--detector", "ground-truth", "--seed", "0", "--episodes", "25"]),
    )  # fmt: skip
    for module, argv in cases:
        parser = argparse.ArgumentParser()
        module.add_arguments(parser)
        args = parser.parse_args(argv)
        recorded = shlex.split(module.command_line(args))
        assert recorded[:1] == ["seeknet"]
        assert parser.parse_args(recorded[2:]) == args, recorded


def test_quick_shortens_the_config_files_run_and_keeps_its_families_and_times(tmp_path):
    import argparse

    from seeknet_core.evaluation import cli as eval_cli
    from seeknet_core.screening import cli as screening_cli

    config = tmp_path / "screening.yaml"
    config.write_text(yaml.safe_dump({
        "methods": ["Passive"], "robots": [1], "families": [6], "episodes_per_family": 5,
        "duration": 20.0, "report_times": [0.5, 1.0],
    }))  # fmt: skip
    out = tmp_path / "results"
    assert main(["screening", "--quick", "--config", str(config), "--out", str(out),
                 "--detector", "ground-truth"]) == 0  # fmt: skip
    run = json.loads((out / "screening_run.json").read_text())["config"]
    assert (run["families"], run["report_times"]) == ([6], [0.5, 1.0])
    assert (run["episodes_per_family"], run["duration"]) == (1, 1.0)
    parser = argparse.ArgumentParser()
    screening_cli.add_arguments(parser)
    default = screening_cli.load_config(parser.parse_args(["--quick"]))  # CI's run, as short
    assert (default.families, default.report_times, default.duration) == ((5,), (1.0, 3.0), 3.0)
    assert default.episodes_per_family == 1
    eval_config = tmp_path / "eval.yaml"  # seeknet eval --quick: the same rule
    eval_config.write_text(yaml.safe_dump({"families": [6], "horizons": [0.32]}))
    parser = argparse.ArgumentParser()
    eval_cli.add_arguments(parser)
    quick = eval_cli.load_config(parser.parse_args(["--quick", "--config", str(eval_config)]))
    assert (quick.families, quick.horizons, quick.episodes_per_family) == ((6,), (0.32,), 1)
