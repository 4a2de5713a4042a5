"""Training views along a path: Passive stands still, ShortestPath drives; same format."""

from pathlib import Path

import numpy as np
import pytest

from seeknet_core.errors import UserError
from seeknet_core.evaluation.training_views import (
    PathViewsConfig,
    render_path_frames,
    training_commands,
    write_path_views,
)
from seeknet_core.perception.datasets.synthetic import SyntheticDataset


def poses(path: str) -> np.ndarray:
    config = PathViewsConfig(path=path, families=(1,), frames=4, frames_per_episode=4)
    return np.array([frame.pose[:3] for frame, *_ in render_path_frames(config, seed=0)])


def test_passive_views_stand_still_and_shortest_path_views_move():
    passive, moving = poses("Passive"), poses("ShortestPath")
    np.testing.assert_allclose(passive, np.broadcast_to(passive[0], passive.shape), atol=1e-6)
    steps = np.linalg.norm(np.diff(moving[:, :2], axis=0), axis=1)
    assert np.all(steps > 0.05)  # 0.4 s between frames along the path


def test_written_views_read_back_as_a_perception_dataset(tmp_path):
    config = PathViewsConfig(path="ShortestPath", frames=5, frames_per_episode=5, shard_size=2)
    meta = write_path_views(config, tmp_path / "views", seed=1, command="test")
    assert meta["generator"]["views_along"] == "ShortestPath" and len(meta["shards"]) == 3
    frames = list(SyntheticDataset(tmp_path / "views"))
    assert len(frames) == 5
    assert frames[0].sample.image.shape == (240, 320, 3)
    with pytest.raises(UserError, match="already holds"):
        write_path_views(config, tmp_path / "views", seed=1, command="test")


def test_both_models_get_the_same_training_command_and_budget():
    commands = training_commands(("Passive", "ShortestPath"), Path("d"), Path("c"), 600.0, 3,
                                 "train.yaml")  # fmt: skip
    assert [c[c.index("--out") + 1] for c in commands] == [
        "c/perception_passive.pt",
        "c/perception_shortestpath.pt",
    ]
    without_paths = [[a for a in c if not a.startswith(("d/", "c/"))] for c in commands]
    assert without_paths[0] == without_paths[1]  # same config, budget and seed
    assert "600" in commands[0] and "--seed" in commands[0]
    with pytest.raises(UserError, match="time-budget"):
        training_commands(("Passive",), Path("d"), Path("c"), 0.0, 0, "t.yaml")
    with pytest.raises(ValueError, match="path"):
        PathViewsConfig(path="Teleport")
