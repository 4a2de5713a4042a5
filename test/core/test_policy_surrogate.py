"""The confidence surrogate: fit recovers a known model, reports held-out error, round-trips."""

import argparse

import numpy as np
import pytest

from seeknet_core.errors import UserError
from seeknet_core.policy import surrogate as surrogate_module
from seeknet_core.policy import train as train_module
from seeknet_core.policy.surrogate import (
    ConfidenceSurrogate,
    features,
    provisional_surrogate,
)
from seeknet_ros.cli import main


def test_provisional_is_labelled_and_monotone_in_visibility():
    surrogate = provisional_surrogate()
    assert surrogate.source == "provisional" and surrogate.fit == {}
    confidence = surrogate.predict([0.2, 0.5, 1.0], [4.0, 4.0, 4.0], [0.0, 0.0, 0.0])
    assert np.all(np.diff(confidence) > 0)
    assert surrogate.predict([0.0], [2.0], [0.0])[0] == 0.0  # nothing visible, no detection


def test_fit_recovers_a_known_model_and_reports_its_error():
    rng = np.random.default_rng(0)
    n = 4000
    vf, distance = rng.uniform(0.05, 1, n), rng.uniform(1, 8, n)
    bearing = rng.uniform(-0.6, 0.6, n)
    truth = np.array([-2.0, 5.0, 0.5, -0.4, -1.5, 0.1])
    confidence = 1 / (1 + np.exp(-(features(vf, distance, bearing) @ truth)))
    noisy = np.clip(confidence + rng.normal(0, 0.05, n), 0, 1)
    fitted = ConfidenceSurrogate.fit_samples(vf, distance, bearing, noisy, rng)
    assert fitted.source == "fitted"
    assert fitted.fit["n_test"] == 800 and fitted.fit["n_train"] == 3200
    assert fitted.fit["rmse"] < 0.07  # about the added noise
    assert fitted.fit["rmse"] < 0.5 * fitted.fit["rmse_constant_baseline"]
    prediction = fitted.predict(vf, distance, bearing)
    assert np.abs(prediction - confidence).max() < 0.1


def test_save_load_round_trip(tmp_path):
    surrogate = ConfidenceSurrogate((0.1, 1, 2, 3, 4, 5), "fitted", {"rmse": 0.1})
    surrogate.save(tmp_path / "s.json")
    assert ConfidenceSurrogate.load(tmp_path / "s.json") == surrogate


def test_bad_inputs_are_user_errors(tmp_path):
    with pytest.raises(UserError, match="at least 20"):
        ConfidenceSurrogate.fit_samples([0.5], [1], [0], [0.5], np.random.default_rng(0))
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(UserError, match="not a surrogate"):
        ConfidenceSurrogate.load(tmp_path / "bad.json")


def test_fit_surrogate_writes_to_surrogate_out_checked_before_the_fit(
    tmp_path, monkeypatch, capsys
):
    fits = []

    def fake_fit(checkpoint, frames, seed=0):
        fits.append(frames)
        return ConfidenceSurrogate((0.1, 1, 2, 3, 4, 5), "fitted", {"rmse": 0.1})

    monkeypatch.setattr(surrogate_module, "fit_to_perception", fake_fit)
    out = tmp_path / "surrogate.json"
    assert main(["train-policy", "--fit-surrogate", "5", "--surrogate-out", str(out)]) == 0
    assert ConfidenceSurrogate.load(out).fit == {"rmse": 0.1} and fits == [5]
    nowhere = tmp_path / "no" / "surrogate.json"
    assert main(["train-policy", "--fit-surrogate", "5", "--surrogate-out", str(nowhere)]) == 2
    assert "does not exist" in capsys.readouterr().err and fits == [5]  # no fit ran
    parser = argparse.ArgumentParser()
    train_module.add_arguments(parser)
    assert parser.parse_args([]).surrogate_out == train_module.DEFAULT_SURROGATE  # docs/policy.md
