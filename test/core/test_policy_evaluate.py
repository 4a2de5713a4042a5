"""seeknet eval-policy end to end on a tiny budget: untrained stand-ins, the JSON it writes."""

import argparse
import json

import numpy as np
import pytest
import torch

from seeknet_core.errors import UserError
from seeknet_core.perception.inference import save_checkpoint
from seeknet_core.perception.model import Box2PixNet, NetworkConfig
from seeknet_core.policy import evaluate
from seeknet_core.policy.network import PolicyConfig, build_policy, save_policy


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    root = tmp_path_factory.mktemp("eval")
    torch.manual_seed(0)
    priors = np.array([[6, 14], [12, 30], [20, 50]] * 7, np.float32)
    net = Box2PixNet(NetworkConfig(width_multiplier=0.25, decoder_channels=8), priors)
    save_checkpoint(root / "seg.pt", net.eval(), {
        "network": {"width_multiplier": 0.25, "decoder_channels": 8, "num_priors": 21,
                    "offset_scale": 32.0},
        "input_size": [128, 96], "priors": priors.tolist(), "training": {}, "metrics": {},
    })  # fmt: skip
    config = PolicyConfig(mask_size=16, human_channels=(4, 4, 4, 4), scan_beams=32)
    save_policy(build_policy(config), config, root / "policy.pt", {"note": "untrained"})
    return root


def test_eval_policy_writes_every_method_with_intervals(checkpoints, tmp_path):
    out = tmp_path / "policy_eval.json"
    args = argparse.Namespace(
        policy=checkpoints / "policy.pt", perception=str(checkpoints / "seg.pt"),
        families=[5], episodes=1, seed=0, methods=list(evaluate.METHODS), max_steps=32,
        network_steps=30, score_threshold=0.0, detect_threshold=0.5, out=out, append=False,
    )  # fmt: skip
    assert evaluate.run(args) == 0
    data = json.loads(out.read_text())
    for method in evaluate.METHODS:
        row = data[method]
        for key in ("success_rate", "collision_rate", "acc_1s", "acc_3s"):
            assert key in row and f"{key}_lo" in row and f"{key}_hi" in row
        assert row["success_rate_n"] == 1
    assert data["meta"]["episodes_per_method"]["Passive"] == {"5": 1}
    assert len(data["meta"]["episodes"]["Passive"]) == 1
    assert set(data["meta"]["paired_with_seeknet"]) == set(evaluate.METHODS) - {"SeekNet"}
    # --append: a rerun seed replaces its row, a new seed joins; other methods are kept.
    more = argparse.Namespace(**{**vars(args), "methods": ["Passive"], "episodes": 2,
                                 "append": True})  # fmt: skip
    assert evaluate.run(more) == 0
    merged = json.loads(out.read_text())
    assert [r["seed"] for r in merged["meta"]["episodes"]["Passive"]] == [0, 1]
    assert merged["Passive"]["success_rate_n"] == 2 and merged["Greedy"]["success_rate_n"] == 1
    assert len(merged["meta"]["commands"]) == 2
    clash = argparse.Namespace(**{**vars(more), "max_steps": 33})
    with pytest.raises(UserError, match="max_steps"):
        evaluate.run(clash)
    # --merge: results of another process (here: the same rows under other seeds) join in.
    other = json.loads(out.read_text())
    for row in other["meta"]["episodes"]["Passive"]:
        row["seed"] += 10
    (tmp_path / "other.json").write_text(json.dumps(other))
    both = tmp_path / "both.json"
    merge = argparse.Namespace(merge=[out, tmp_path / "other.json"], out=both)
    assert evaluate.run(merge) == 0
    merged = json.loads(both.read_text())
    assert merged["Passive"]["success_rate_n"] == 4 and merged["Greedy"]["success_rate_n"] == 1
    assert merged["meta"]["max_steps"] == 32 and len(merged["meta"]["commands"]) == 4


def test_weak_targets_and_detected_fraction():
    from seeknet_core.perception.evaluate import PERSON_MATCH_DTYPE

    matches = np.zeros(3, PERSON_MATCH_DTYPE)
    matches["person_id"] = [4, 5, 6]
    matches["evaluated"] = [True, True, False]
    matches["score"] = [0.2, 0.8, 0.1]
    matches["detection_index"] = [0, 1, -1]
    np.testing.assert_array_equal(evaluate.weak_targets(matches, 0.5), [4])
    later = matches.copy()
    later["score"] = [0.7, 0.8, 0.0]
    assert evaluate.detected_fraction(later, np.array([4]), 0.5) == 1.0
    assert evaluate.detected_fraction(matches, np.array([4]), 0.5) == 0.0
    assert np.isnan(evaluate.detected_fraction(matches, np.array([], int), 0.5))


def test_paired_differences_match_episodes_by_world():
    def row(family, seed, success, acc):
        return {"family": family, "seed": seed, "success": success, "collision": 0.0,
                "acc_1s": acc, "acc_3s": acc}  # fmt: skip

    rows = {
        "SeekNet": [row(5, 0, 1.0, 0.5), row(5, 1, 1.0, 1.0), row(6, 0, 0.0, np.nan),
                    row(6, 1, 1.0, 0.0)],
        # In another order, one world missing (6, 1): pairs follow (family, seed).
        "Greedy": [row(6, 0, 1.0, 0.5), row(5, 1, 0.0, 0.5), row(5, 0, 1.0, 0.0)],
    }  # fmt: skip
    (versus,) = evaluate.paired_differences(rows).items()
    method, d = versus
    assert method == "Greedy"
    # success: (5,0) 0, (5,1) +1, (6,0) -1 -> mean 0 over 3; accuracy: (5,0) +0.5, (5,1)
    # +0.5, (6,0) undefined -> mean 0.5, zero spread.
    assert d["success_rate"] == pytest.approx(0.0) and d["success_rate_n"] == 3
    half = 4.302653 * 1.0 / np.sqrt(3)  # t_{0.975, 2} * s / sqrt(n), s = 1
    assert d["success_rate_hi"] == pytest.approx(half, rel=1e-5)
    assert d["success_rate_lo"] == pytest.approx(-half, rel=1e-5)
    assert d["acc_1s"] == pytest.approx(0.5) and d["acc_1s_n"] == 2
    assert d["acc_1s_lo"] == pytest.approx(0.5) and d["acc_1s_hi"] == pytest.approx(0.5)
    assert evaluate.paired_differences({"Greedy": rows["Greedy"]}) == {}
