"""``seeknet eval --quick`` end to end: every cell runs, every file is written, the page builds.

Quick mode checks the pipeline, not the numbers, so the perception network and the policy are
freshly initialised (untrained) checkpoints written here; nothing is downloaded or trained.
"""

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from seeknet_core.config import from_dict, to_dict
from seeknet_core.evaluation.cli import QUICK, episode_caches
from seeknet_core.evaluation.harness import EpisodeResult, EvalConfig
from seeknet_core.evaluation.report import README_BEGIN, README_END
from seeknet_core.perception.inference import save_checkpoint
from seeknet_core.perception.model import Box2PixNet, NetworkConfig
from seeknet_core.policy.network import PolicyConfig, build_policy, save_policy
from seeknet_ros.cli import main


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory) -> dict[str, str]:
    folder = tmp_path_factory.mktemp("checkpoints")
    torch.manual_seed(0)
    network = NetworkConfig(width_multiplier=0.25, decoder_channels=8, num_priors=21)
    priors = np.stack([np.linspace(8, 120, 21), np.linspace(20, 180, 21)], 1)
    card = {"network": to_dict(network), "priors": priors.tolist(), "input_size": [256, 192]}
    save_checkpoint(folder / "seg_a.pt", Box2PixNet(network, priors), card)
    save_checkpoint(folder / "seg_b.pt", Box2PixNet(network, priors), card)
    policy_config = PolicyConfig(mask_size=32, human_channels=(4, 8, 8, 8), z_img_dim=32)
    save_policy(build_policy(policy_config), policy_config, folder / "policy.pt", {})
    return {
        "perception_passive": str(folder / "seg_a.pt"),
        "perception_shortestpath": str(folder / "seg_b.pt"),
        "perception_seeknet": str(folder / "seg_b.pt"),
        "policy_checkpoint": str(folder / "policy.pt"),
    }


def test_quick_run_writes_every_table_figure_and_the_page(tmp_path, checkpoints):
    config = tmp_path / "eval.yaml"
    config.write_text(yaml.safe_dump(checkpoints))
    out, docs = tmp_path / "results", tmp_path / "docs" / "results.md"
    assert main(["eval", "--quick", "--config", str(config), "--out", str(out),
                 "--docs", str(docs), "--seed", "3"]) == 0  # fmt: skip
    for name in ("config.yaml", "run.json", "episodes.csv", "table1.csv", "table1.md",
                 "table2.csv", "table2.md", "accuracy_curves.csv", "accuracy_over_time.png",
                 "trajectories.png", "scenarios.png"):  # fmt: skip
        assert (out / name).is_file(), name
    table1 = list(csv.DictReader((out / "table1.csv").open()))
    assert len(table1) == 11 and all(row["episodes"] == "1" for row in table1)
    assert {(r["training"], r["testing"]) for r in table1} >= {
        ("Passive", "Greedy"),
        ("ShortestPath", "SeekNet"),
        ("SeekNet", "SeekNet"),
    }
    table2 = list(csv.DictReader((out / "table2.csv").open()))
    assert [(r["training"], r["testing"]) for r in table2] == [
        ("Passive", "Passive"),
        ("SeekNet", "SeekNet"),
    ]
    assert "acc_c19_lo" in table2[0]
    episodes = list(csv.DictReader((out / "episodes.csv").open()))
    assert len(episodes) == 13 and {e["seed"] for e in episodes} == {"3"}
    for e in episodes:  # metrics are fractions (or NaN when nobody was in view)
        assert e["acc_cls"] == "nan" or 0.0 <= float(e["acc_cls"]) <= 1.0
    run = json.loads((out / "run.json").read_text())
    assert run["quick"] and "--seed 3" in run["command"] and run["wall_time_s"] > 0
    assert any("seg_b.pt" in note for note in run["notes"])  # shared checkpoint disclosed
    used = yaml.safe_load((out / "config.yaml").read_text())
    assert used["seed"] == 3 and used["episodes_per_family"] == 1
    page = docs.read_text()
    assert "87.5" in page and "seeknet eval --config" in page and "Table II" in page
    # --report rebuilds the page from the files alone.
    docs.unlink()
    assert main(["eval", "--report", "--out", str(out), "--docs", str(docs)]) == 0
    assert docs.read_text() == page


def test_report_without_results_fails_clearly(tmp_path, capsys):
    assert main(["eval", "--report", "--out", str(tmp_path / "none")]) == 2
    assert "run.json" in capsys.readouterr().err


def test_bad_config_fails_clearly(tmp_path, capsys):
    config = tmp_path / "bad.yaml"
    config.write_text("dt: 0.05\n")
    assert main(["eval", "--quick", "--config", str(config), "--out", str(tmp_path)]) == 2
    assert "whole number" in capsys.readouterr().err
    assert not Path(tmp_path / "run.json").exists()


def test_resume_reuses_the_episodes_an_interrupted_run_left(tmp_path, checkpoints):
    fields = {**checkpoints, "table1_cells": [["Passive", "Passive"]],
              "table2_cells": [["Passive", "Passive"]]}  # fmt: skip
    config_file = tmp_path / "eval.yaml"
    config_file.write_text(yaml.safe_dump(fields))
    out = tmp_path / "results"
    # What an interrupted run left: Table I's only episode, with a value no episode computes.
    config = from_dict(EvalConfig, {**fields, **QUICK, "seed": 3})
    caches = episode_caches(out, config, [("Passive", "Passive")] * 2, resume=True)
    steps = np.arange(2) * 0.04
    left = EpisodeResult("Passive", "Passive", 5, 3, 0.123, 0.5, 0.5, 2, steps, np.ones(2),
                         np.ones(2), np.zeros((2, 2)))  # fmt: skip
    caches[False].save(("Passive", "Passive", 5, 3), left)
    assert main(["eval", "--quick", "--resume", "--config", str(config_file), "--out", str(out),
                 "--no-docs", "--seed", "3"]) == 0  # fmt: skip
    episodes = list(csv.DictReader((out / "episodes.csv").open()))
    assert (episodes[0]["table"], episodes[0]["acc_cls"]) == ("I", "0.1230")
    assert episodes[1]["table"] == "II" and episodes[1]["acc_cls"] != "0.1230"
    assert json.loads((out / "run.json").read_text())["resumed"]
    # A run without --resume starts from an empty cache.
    assert main(["eval", "--quick", "--config", str(config_file), "--out", str(out),
                 "--no-docs", "--seed", "3"]) == 0  # fmt: skip
    rerun = list(csv.DictReader((out / "episodes.csv").open()))
    assert rerun[0]["acc_cls"] != "0.1230" and rerun[1] == episodes[1]
    assert not json.loads((out / "run.json").read_text())["resumed"]  # nothing was reused


def test_retraining_the_policy_invalidates_only_the_seeknet_episodes(tmp_path):
    files = {name: tmp_path / f"{name}.pt" for name in ("passive", "policy")}
    for path in files.values():
        path.write_bytes(b"v1")
    config = EvalConfig(perception_passive=str(files["passive"]),
                        policy_checkpoint=str(files["policy"]))  # fmt: skip
    cells = [("Passive", "Passive"), ("Passive", "SeekNet")]
    before = episode_caches(tmp_path / "out", config, cells, resume=False)[False]
    for testing in ("Passive", "SeekNet"):
        before.save(("Passive", testing, 5, 0), testing)
    files["policy"].write_bytes(b"v2")
    after = episode_caches(tmp_path / "out", config, cells, resume=True)[False]
    assert after.load(("Passive", "Passive", 5, 0)) == (True, "Passive")
    assert after.load(("Passive", "SeekNet", 5, 0)) == (False, None)
    files["passive"].write_bytes(b"v2")  # the perception model is in every episode's key
    again = episode_caches(tmp_path / "out", config, cells, resume=True)[False]
    assert again.load(("Passive", "Passive", 5, 0)) == (False, None)


def test_report_regenerates_the_readme_section_between_its_markers(tmp_path, checkpoints):
    config = tmp_path / "eval.yaml"
    config.write_text(yaml.safe_dump({**checkpoints, "table1_cells": [["Passive", "Passive"]],
                                      "table2_cells": [["Passive", "Passive"]]}))  # fmt: skip
    out, docs = tmp_path / "results", tmp_path / "docs" / "results.md"
    readme = tmp_path / "README.md"
    readme.write_text(f"# Title\n\nbefore\n{README_BEGIN}\nstale\n{README_END}\nafter\n")
    assert main(["eval", "--quick", "--config", str(config), "--out", str(out), "--docs",
                 str(docs), "--readme", str(readme)]) == 0  # fmt: skip
    text = readme.read_text()
    assert text.startswith("# Title\n\nbefore\n") and text.endswith(f"{README_END}\nafter\n")
    assert "stale" not in text and "](docs/results.md)" in text
    assert "| Passive/Passive | Passive/Passive |" in text and "Table II" in text
    assert main(["eval", "--report", "--out", str(out), "--docs", str(docs),
                 "--readme", str(readme)]) == 0  # fmt: skip
    assert readme.read_text() == text  # regenerating from the same files changes nothing
    readme.write_text("# No markers\n")
    assert main(["eval", "--report", "--out", str(out), "--docs", str(docs),
                 "--readme", str(readme)]) == 2  # fmt: skip
    assert readme.read_text() == "# No markers\n"
