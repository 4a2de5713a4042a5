"""A short training run lowers the loss; training state round-trips and resumes."""

import argparse
import json

import numpy as np
import pytest
import torch

from seeknet_core.config import from_dict
from seeknet_core.errors import UserError
from seeknet_core.perception import train as train_module
from seeknet_core.perception.datasets.synthetic import SyntheticConfig, generate
from seeknet_core.perception.inference import Segmenter, load_network
from seeknet_core.perception.model import SegmenterConfig
from seeknet_core.perception.train import TrainConfig, Trainer, compute_losses, make_batch


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "d"
    generate(SyntheticConfig(families=(1, 2), frames=8, frames_per_episode=4), out, seed=5)
    return out


def _config(dataset, **kw):
    data = {
        "network": {"width_multiplier": 0.25, "decoder_channels": 8},
        "input_width": 128, "input_height": 96, "data": str(dataset), "families": [1, 2],
        "batch_size": 4, "learning_rate": 0.01, "max_steps": 40, "checkpoint_every_s": 1e9,
        "threads": 1, "seed": 0, **kw,
    }  # fmt: skip
    return from_dict(TrainConfig, data)


def test_short_training_run_lowers_the_loss(dataset, tmp_path):
    trainer = Trainer(_config(dataset), tmp_path / "m.pt", "test")
    fixed = make_batch(
        trainer.samples, np.arange(4), trainer.anchors, trainer.config, np.random.default_rng(9)
    )

    def task_loss() -> float:
        with torch.no_grad():
            return float(sum(compute_losses(trainer.net, fixed).values()))

    trainer.net.train()
    before = task_loss()
    trainer.fit(progress=False)
    trainer.net.train()
    after = task_loss()
    assert trainer.step == 40
    assert after < 0.7 * before, (before, after)
    # The inference checkpoint was written, with its card, and the segmenter runs on it.
    net, card = load_network(tmp_path / "m.pt")
    assert card["training"]["steps"] == 40 and card["training"]["seed"] == 0
    assert net.amodal_template.max().item() > 0.5  # shape prior learnt from the amodal masks
    assert 0.15 < net.amodal_aspect.item() < 0.8  # width / height of whole figures
    result = Segmenter(SegmenterConfig(checkpoint=str(tmp_path / "m.pt")))(
        np.zeros((240, 320, 3), np.uint8)
    )
    assert result.instance_labels.shape == (240, 320)


def test_training_state_resumes(dataset, tmp_path):
    out = tmp_path / "r.pt"
    first = Trainer(_config(dataset, max_steps=3), out, "test")
    first.fit(progress=False)
    assert (tmp_path / "r.train.pt").is_file() and (tmp_path / "r.priors.json").is_file()
    resumed = Trainer(_config(dataset, max_steps=5), out, "test", resume=True)
    resumed.resume()
    assert resumed.step == 3
    for name, tensor in first.net.state_dict().items():
        assert torch.equal(tensor, resumed.net.state_dict()[name]), name
    assert resumed.rng.bit_generator.state == first.rng.bit_generator.state
    resumed.stop_requested = True  # what SIGINT / SIGTERM set: stop, but save first
    resumed.fit(progress=False)
    assert resumed.step == 3
    resumed.stop_requested = False
    resumed.fit(progress=False)
    assert resumed.step == 5


def test_cli_reads_a_config_file(dataset, tmp_path):
    config_file = tmp_path / "train.yaml"
    config_file.write_text(
        "network: {width_multiplier: 0.25, decoder_channels: 8}\n"
        "input_width: 128\ninput_height: 96\nbatch_size: 2\nfamilies: [1, 2]\n"
    )
    args = argparse.Namespace(
        config=str(config_file), data=str(dataset), out=str(tmp_path / "c.pt"), priors=None,
        init=None, max_steps=2, time_budget=None, seed=3, threads=1, resume=False, log="",
    )  # fmt: skip
    assert train_module.run(args) == 0
    card = json.loads((tmp_path / "c.json").read_text())
    assert card["training"]["config"]["batch_size"] == 2 and card["training"]["seed"] == 3
    assert (tmp_path / "c.log.jsonl").read_text().count("\n") >= 1


def test_fine_tuning_starts_from_a_checkpoint(dataset, tmp_path):
    first = Trainer(_config(dataset, max_steps=3), tmp_path / "a.pt", "test")
    first.fit(progress=False)
    tuned = Trainer(
        _config(dataset, max_steps=2, init=str(tmp_path / "a.pt")), tmp_path / "b.pt", "test"
    )
    # Before a step: the first run's weights, priors and task uncertainties.
    for name, tensor in first.net.state_dict().items():
        assert torch.equal(tensor, tuned.net.state_dict()[name]), name
    np.testing.assert_allclose(tuned.priors, first.priors, atol=0.006)  # card rounds to 0.01
    torch.testing.assert_close(tuned.weighting.log_sigma, first.weighting.log_sigma)
    assert tuned.step == 0 and tuned.learning_rate() == tuned.config.learning_rate
    tuned.fit(progress=False)
    _, card = load_network(tmp_path / "b.pt")
    assert card["training"]["steps"] == 2
    assert card["training"]["init"]["checkpoint"] == str(tmp_path / "a.pt")
    assert card["training"]["init"]["steps"] == 3
    # A fine-tune resumes without --init: its priors were kept beside it.
    resumed = Trainer(_config(dataset, max_steps=3), tmp_path / "b.pt", "test", resume=True)
    resumed.resume()
    np.testing.assert_array_equal(resumed.priors, tuned.priors)
    assert resumed.step == 2
    # A checkpoint of another network or input size, or with --priors as well, is refused.
    for change, message in (
        ({"network": {"width_multiplier": 0.5, "decoder_channels": 8}}, "network"),
        ({"input_width": 160}, "input"),
        ({"priors": str(tmp_path / "a.priors.json")}, "not both"),
    ):
        config = _config(dataset, init=str(tmp_path / "a.pt"), **change)
        with pytest.raises(UserError, match=message):
            Trainer(config, tmp_path / "c.pt", "test")
    with pytest.raises(UserError, match="no such checkpoint"):
        Trainer(_config(dataset, init=str(tmp_path / "missing.pt")), tmp_path / "c.pt", "test")
