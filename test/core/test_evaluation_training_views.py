"""Training views along a path: Passive stands still, ShortestPath drives; same format."""

from pathlib import Path

import numpy as np
import pytest

from seeknet_core.errors import UserError
from seeknet_core.evaluation.training_views import (
    PathMotion,
    PathViewsConfig,
    training_commands,
    write_path_views,
)
from seeknet_core.perception.datasets.synthetic import SyntheticDataset
from seeknet_ros.cli import main
from sim_bridge.config import CameraConfig


def poses(path: str) -> np.ndarray:
    motion = PathMotion(path, (1,), seed=0)
    world = motion.start(1, 0, CameraConfig(lighting=0.8))
    rng = np.random.default_rng(0)
    return np.array([motion.advance(world, 4, rng).pose[:3] for _ in range(4)])


def test_passive_views_stand_still_and_shortest_path_views_move():
    passive, moving = poses("Passive"), poses("ShortestPath")
    np.testing.assert_allclose(passive, np.broadcast_to(passive[0], passive.shape), atol=1e-6)
    steps = np.linalg.norm(np.diff(moving[:, :2], axis=0), axis=1)
    assert np.all(steps > 0.05)  # 0.4 s between frames along the path


def test_written_views_read_back_as_a_perception_dataset(tmp_path):
    config = PathViewsConfig(path="ShortestPath", frames=5, frames_per_episode=5, shard_size=2)
    meta = write_path_views(config, tmp_path / "views", seed=1, command="test")
    assert meta["motion"]["path"] == "ShortestPath" and len(meta["shards"]) == 3
    frames = list(SyntheticDataset(tmp_path / "views"))
    assert len(frames) == 5
    assert frames[0].sample.image.shape == (240, 320, 3)
    with pytest.raises(UserError, match="already holds"):
        write_path_views(config, tmp_path / "views", seed=1, command="test")


def test_both_models_get_the_same_training_command_and_step_budget(tmp_path):
    commands = training_commands(("Passive", "ShortestPath"), Path("d"), tmp_path, 1500, 3,
                                 "train.yaml")  # fmt: skip
    assert [c[c.index("--out") + 1] for c in commands] == [
        str(tmp_path / "perception_passive.pt"),
        str(tmp_path / "perception_shortestpath.pt"),
    ]
    without_paths = [[a for a in c if not a.startswith(("d/", str(tmp_path)))] for c in commands]
    assert without_paths[0] == without_paths[1]  # same config, step budget, seed, one thread
    assert without_paths[0][without_paths[0].index("--max-steps") + 1] == "1500"
    assert "--threads" in commands[0] and "--resume" not in commands[0]
    (tmp_path / "perception_passive.train.pt").write_bytes(b"state")  # an unfinished training
    assert "--resume" in training_commands(("Passive",), Path("d"), tmp_path, 1500, 3, "t")[0]
    with pytest.raises(UserError, match="train-steps"):
        training_commands(("Passive",), Path("d"), tmp_path, 0, 0, "t.yaml")
    with pytest.raises(ValueError, match="path"):
        PathViewsConfig(path="Teleport")


def test_a_failed_training_names_its_path_and_log_and_exits_non_zero(tmp_path, capsys):
    views = tmp_path / "data" / "Passive"
    views.mkdir(parents=True)
    (views / "meta.json").write_text("{}")  # taken as rendered; the training refuses it
    code = main(["eval", "--prepare-perception", "--paths", "Passive", "--data-root",
                 str(tmp_path / "data"), "--checkpoint-root", str(tmp_path)])  # fmt: skip
    log = tmp_path / "perception_passive.out"
    assert code == 2
    assert capsys.readouterr().err == (
        f"seeknet eval: error: training failed for Passive (exit 2, see {log})\n"
    )
    assert "expected 'seeknet-perception-synthetic'" in log.read_text()
