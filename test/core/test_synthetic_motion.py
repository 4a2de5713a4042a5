"""The synthetic generator's ``motion`` option: how the robot moves while recording."""

import json

import numpy as np

from seeknet_core.perception.datasets.synthetic import (
    RandomAimMotion,
    SyntheticConfig,
    SyntheticDataset,
    generate,
)


class StandStill:
    """A motion that keeps the robot at its start and counts the frames it was asked for."""

    def __init__(self) -> None:
        self.advanced = 0

    def start(self, family, episode_seed, camera):
        from sim_bridge.config import SimConfig
        from sim_bridge.world import World

        return World.from_scenario(family, episode_seed, SimConfig(camera=camera))

    def advance(self, world, steps, rng):
        from sim_bridge.camera import render

        self.advanced += 1
        for _ in range(steps):
            world.step(np.zeros((1, 2)))
        return render(world, 0, world.config.camera, world.rng)

    def describe(self):
        return {"name": "stand-still"}


CONFIG = SyntheticConfig(families=(1, 2), frames=3, frames_per_episode=2, shard_size=2)


def arrays(folder):
    meta = json.loads((folder / "meta.json").read_text())
    out = {}
    for name in meta["shards"]:
        with np.load(folder / name) as shard:
            out.update({f"{name}/{k}": shard[k] for k in shard.files})
    return meta, out


def arrays_of(folder, motion):
    generate(CONFIG, folder, seed=5, command="test", motion=motion)
    return arrays(folder)


def test_default_motion_is_random_aim_of_the_config_and_meta_is_unchanged(tmp_path):
    meta_none, default = arrays_of(tmp_path / "none", None)
    meta_explicit, explicit = arrays_of(
        tmp_path / "explicit", RandomAimMotion(CONFIG.aim_probability, CONFIG.aim_jitter)
    )
    assert default.keys() == explicit.keys()
    for key in default:
        np.testing.assert_array_equal(default[key], explicit[key], err_msg=key)
    # make-perception-data's meta.json has no motion key (its files are as before the option)
    assert "motion" not in meta_none
    assert meta_explicit["motion"] == {"name": "random-aim", "aim_probability": 0.8,
                                       "aim_jitter": 0.35}  # fmt: skip


def test_a_custom_motion_drives_the_robot_and_is_recorded(tmp_path):
    motion = StandStill()
    meta = generate(CONFIG, tmp_path / "still", seed=5, command="test", motion=motion)
    assert motion.advanced == 3 and meta["motion"] == {"name": "stand-still"}
    frames = list(SyntheticDataset(tmp_path / "still"))
    assert len(frames) == 3 and frames[0].sample.image.shape == (240, 320, 3)
    _, still = arrays(tmp_path / "still")
    _, aimed = arrays_of(tmp_path / "aimed", None)
    # same worlds (episode seeds, families), other views
    np.testing.assert_array_equal(still["shard_00000.npz/episode_seed"],
                                  aimed["shard_00000.npz/episode_seed"])  # fmt: skip
    assert not np.array_equal(still["shard_00000.npz/rgb"], aimed["shard_00000.npz/rgb"])
