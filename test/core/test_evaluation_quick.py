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

from seeknet_core.config import to_dict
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
