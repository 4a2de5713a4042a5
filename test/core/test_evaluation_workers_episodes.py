"""``--workers N``: episodes over processes give the same rows in the same order for any N."""

import json

import numpy as np

from seeknet_core.evaluation.cli import run_cells
from seeknet_core.evaluation.harness import EvalConfig
from seeknet_core.evaluation.methods import Pipeline
from seeknet_core.screening.experiment import run_episode as run_screening_episode

# The packaged perception checkpoint ("" = default): people are detected and tracked, so the
# rows have something to differ on; RandomPath draws from its controller's generator.
CONFIG = EvalConfig(families=(5,), episodes_per_family=3, horizons=(0.08,))


def canonical(results) -> str:
    """The episodes' rows, trajectories and confidence curves as one string (NaN-safe)."""
    return json.dumps([
        {**r.row(CONFIG.horizons), "trajectory": r.trajectory.tolist(),
         "confidence": r.target_confidence.tolist()}
        for r in results
    ])  # fmt: skip


def test_episode_rows_do_not_depend_on_the_worker_count():
    cells = [("Default", "RandomPath")]
    one = run_cells(CONFIG, cells, screening=False, workers=1)
    two = run_cells(CONFIG, cells, screening=False, workers=2)
    assert [(r.testing, r.family, r.seed) for r in one] == [("RandomPath", 5, s) for s in range(3)]
    assert any(r.targets > 0 for r in one)  # something was detected and tracked
    assert canonical(one) == canonical(two)


def test_screening_episodes_do_not_depend_on_the_episodes_before_them():
    # Ground-truth detections (cheap), 2 s episodes: the screeners see people and draw noise.
    runner, _ = Pipeline(CONFIG).runner("Default", "ShortestPath", screening=True,
                                        detector="ground-truth", dt=0.1)  # fmt: skip

    def evidence(seed: int) -> np.ndarray:
        run_screening_episode(runner, "ShortestPath", 1, 5, seed, steps=20)
        state = runner.env.view.state
        assert state.frames_observed.sum() > 0  # the noise was drawn
        return state.sum_weighted_scores.copy()

    first = evidence(1)
    evidence(2)  # another episode draws from the same runner in between
    np.testing.assert_array_equal(evidence(1), first)
