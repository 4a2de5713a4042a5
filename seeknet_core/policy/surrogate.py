"""A cheap confidence model for training: (visible fraction, distance, bearing) -> confidence.

The paper's r_h compares the perception network's confidence in the targeted person between
steps. Running the network on every rendered frame is too slow for PPO on 2 CPU cores, so
training uses this surrogate, fitted to the network's outputs on simulator frames
(:func:`collect_samples`, :meth:`ConfidenceSurrogate.fit`), with its fit error on held-out frames
stored beside the coefficients. Evaluation always runs the real network.

Model: logistic regression, ``confidence = sigmoid(phi . beta)`` with features
``phi = [1, vf, vf^2, distance, |bearing|, vf * distance]`` (vf in [0, 1], distance in metres,
bearing in radians), fitted by minimising the binary cross-entropy against the network's
confidences used as soft labels (people the network missed count as confidence 0).

Until a perception checkpoint exists, :func:`provisional_surrogate` gives hand-set coefficients
(not fitted to anything: confidence rises with the visible fraction, falls with distance and
with the angle off the optical axis). Its ``source`` is ``"provisional"`` so nobody mistakes it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from seeknet_core.errors import UserError

FEATURES = ("1", "vf", "vf^2", "distance", "|bearing|", "vf*distance")
# Hand-set, NOT fitted: vf = 1 at 3 m on axis -> 0.95; vf = 0.3 at 5 m -> 0.07.
PROVISIONAL_COEFFICIENTS = (-3.0, 6.0, 1.0, -0.3, -1.0, 0.05)


def features(visible_fraction, distance, bearing) -> np.ndarray:
    """``(N, 6)`` design matrix of the surrogate (see module docstring)."""
    vf = np.clip(np.asarray(visible_fraction, dtype=np.float64).reshape(-1), 0.0, 1.0)
    d = np.asarray(distance, dtype=np.float64).reshape(-1)
    b = np.abs(np.asarray(bearing, dtype=np.float64).reshape(-1))
    return np.stack([np.ones_like(vf), vf, vf * vf, d, b, vf * d], axis=1)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


@dataclass(frozen=True)
class ConfidenceSurrogate:
    """Logistic confidence model with its provenance and fit error.

    Attributes:
        coefficients: ``(6,)`` beta over :data:`FEATURES`.
        source: ``"provisional"`` (hand-set) or ``"fitted"``.
        fit: fit report (checkpoint, sample counts, held-out MAE/RMSE, ...); empty if provisional.
    """

    coefficients: tuple[float, ...]
    source: str
    fit: dict = field(default_factory=dict)

    def predict(self, visible_fraction, distance, bearing) -> np.ndarray:
        """Confidence in [0, 1] per person; 0 where nothing of the person is visible."""
        vf = np.asarray(visible_fraction, dtype=np.float64).reshape(-1)
        phi = features(vf, distance, bearing)
        confidence = _sigmoid(phi @ np.asarray(self.coefficients))
        return np.where(vf > 0.0, confidence, 0.0)

    @classmethod
    def fit_samples(
        cls,
        visible_fraction: np.ndarray,
        distance: np.ndarray,
        bearing: np.ndarray,
        confidence: np.ndarray,
        rng: np.random.Generator,
        held_out: float = 0.2,
        provenance: dict | None = None,
    ) -> ConfidenceSurrogate:
        """Fit to network confidences; report the error on a random held-out share.

        Args:
            visible_fraction, distance, bearing: ``(N,)`` ground truth of each sample
                (only people with some visible pixels).
            confidence: ``(N,)`` the network's confidence for that person (0 if missed).
            rng: draws the train/held-out split.
            held_out: share of samples kept for the error report.
            provenance: extra keys for the fit report (checkpoint, frames, families).
        """
        confidence = np.clip(np.asarray(confidence, dtype=np.float64).reshape(-1), 0.0, 1.0)
        phi = features(visible_fraction, distance, bearing)
        n = phi.shape[0]
        if n < 20:
            raise UserError(f"need at least 20 samples to fit the surrogate, got {n}")
        order = rng.permutation(n)
        n_test = max(1, round(held_out * n))
        test, train = order[:n_test], order[n_test:]

        def loss(beta: np.ndarray) -> tuple[float, np.ndarray]:
            p = np.clip(_sigmoid(phi[train] @ beta), 1e-6, 1.0 - 1e-6)
            y = confidence[train]
            value = -np.mean(y * np.log(p) + (1.0 - y) * np.log(1.0 - p))
            grad = phi[train].T @ (p - y) / train.size
            return float(value), grad

        result = minimize(loss, np.zeros(phi.shape[1]), jac=True, method="L-BFGS-B")
        beta = result.x
        predicted = _sigmoid(phi[test] @ beta)
        error = predicted - confidence[test]
        baseline = confidence[test] - confidence[train].mean()
        report = {
            **(provenance or {}),
            "n_train": int(train.size),
            "n_test": int(test.size),
            "mae": float(np.mean(np.abs(error))),
            "rmse": float(np.sqrt(np.mean(error**2))),
            "rmse_constant_baseline": float(np.sqrt(np.mean(baseline**2))),
            "pearson_r": float(np.corrcoef(predicted, confidence[test])[0, 1])
            if np.std(confidence[test]) > 0 and np.std(predicted) > 0
            else 0.0,
            "converged": bool(result.success),
        }
        return cls(tuple(float(b) for b in beta), "fitted", report)

    def save(self, path: str | Path) -> None:
        """Write coefficients, source and fit report as JSON."""
        data = {
            "features": list(FEATURES),
            "coefficients": list(self.coefficients),
            "source": self.source,
            "fit": self.fit,
        }
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(data, indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> ConfidenceSurrogate:
        """Read a surrogate written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise UserError(f"{path}: no such surrogate file")
        try:
            data = json.loads(path.read_text())
            coefficients = tuple(float(c) for c in data["coefficients"])
            source = str(data["source"])
        except (ValueError, KeyError, TypeError) as exc:
            raise UserError(f"{path}: not a surrogate file: {exc}") from exc
        if len(coefficients) != len(FEATURES):
            raise UserError(f"{path}: expected {len(FEATURES)} coefficients")
        return cls(coefficients, source, dict(data.get("fit", {})))


def provisional_surrogate() -> ConfidenceSurrogate:
    """Hand-set coefficients for development before a perception checkpoint exists."""
    return ConfidenceSurrogate(PROVISIONAL_COEFFICIENTS, "provisional")


def collect_samples(segmenter, frames: int, seed: int, families=(1, 2, 3, 4)) -> np.ndarray:
    """Run the perception network on ``frames`` simulator frames; one row per visible person.

    Worlds of ``families`` (scenario seed ``seed * 100000 + k``) are stepped with random
    (v, w) for a random number of steps so the views vary, then rendered at full camera size.

    Args:
        segmenter: a ``seeknet_core.perception.inference.Segmenter`` (``camera_frame``).

    Returns:
        ``(N, 4)`` float64 rows (visible_fraction, distance, bearing, confidence) of the people
        with visible pixels (confidence 0 when the network missed them).
    """
    from sim_bridge.world import World

    rng = np.random.default_rng(seed)
    rows = []
    for k in range(frames):
        family = int(families[k % len(families)])
        world = World.from_scenario(family, seed * 100000 + k)
        for _ in range(int(rng.integers(0, 40))):
            world.step(np.stack([rng.uniform(0.0, 1.0, len(world.robots)),
                                 rng.uniform(-1.0, 1.0, len(world.robots))], 1))  # fmt: skip
        _, matches = segmenter.camera_frame(world.camera(0))
        seen = matches[matches["visible_fraction"] > 0.0]
        rows.append(np.stack([seen["visible_fraction"], seen["distance"], seen["bearing"],
                              seen["score"]], 1).astype(np.float64))  # fmt: skip
    return np.concatenate(rows) if rows else np.zeros((0, 4))


def fit_to_perception(checkpoint: str, frames: int, seed: int = 0) -> ConfidenceSurrogate:
    """Fit the surrogate to the perception network (``checkpoint``; '' = packaged default).

    The segmenter runs with score threshold 0.05 so weak detections keep their confidence.
    """
    from seeknet_core.perception.inference import Segmenter
    from seeknet_core.perception.model import SegmenterConfig

    segmenter = Segmenter(SegmenterConfig(checkpoint=checkpoint, score_threshold=0.05))
    samples = collect_samples(segmenter, frames, seed)
    provenance = {"checkpoint": str(segmenter.checkpoint), "frames": frames, "seed": seed,
                  "families": [1, 2, 3, 4], "score_threshold": 0.05}  # fmt: skip
    return ConfidenceSurrogate.fit_samples(
        samples[:, 0], samples[:, 1], samples[:, 2], samples[:, 3],
        np.random.default_rng(seed), provenance=provenance,
    )  # fmt: skip
