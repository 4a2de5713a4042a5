"""``run_tasks``: results in task order for any worker count; a failing worker stops the run."""

from functools import partial

import pytest

from seeknet_core.errors import UserError
from seeknet_core.evaluation.workers import run_tasks


class Square:
    """A picklable worker: its task squared plus an offset given when it is built."""

    def __init__(self, offset: int) -> None:
        self.offset = offset

    def __call__(self, task: int) -> tuple[int, int]:
        if task < 0:
            raise ValueError(f"negative task {task}")
        return task, task * task + self.offset


def test_results_come_back_in_task_order_for_any_worker_count():
    tasks = list(range(7))
    seen = []
    expected = [(t, t * t + 1) for t in tasks]
    assert run_tasks(tasks, partial(Square, 1), workers=1) == expected
    assert run_tasks(tasks, partial(Square, 1), workers=3, progress=seen.append) == expected
    assert sorted(seen) == tasks


def test_a_failing_worker_stops_the_run_with_its_traceback():
    with pytest.raises(RuntimeError, match="negative task -2"):
        run_tasks([1, -2, 3], partial(Square, 0), workers=2)
    with pytest.raises(UserError, match="--workers"):
        run_tasks([1], partial(Square, 0), workers=0)
