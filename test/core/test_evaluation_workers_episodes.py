"""``--workers N``: episodes over processes give the same rows in the same order for any N."""

import json
from dataclasses import replace

from seeknet_core.evaluation.cli import run_cells
from seeknet_core.evaluation.harness import EvalConfig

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
    cells = [("Default", "Passive")]
    config = replace(CONFIG, horizons=(0.04,))
    forward = run_cells(config, cells, screening=True)
    backward = run_cells(replace(config, seed=1, episodes_per_family=2), cells, screening=True)
    assert [r.seed for r in backward] == [1, 2]
    assert canonical(forward[1:]) == canonical(backward)
