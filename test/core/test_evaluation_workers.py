"""``run_tasks``: results in task order for any worker count; a failing worker stops the run."""

import os
import signal
import subprocess
import sys
import time
from functools import partial
from pathlib import Path
from typing import ClassVar

import pytest

from seeknet_core.errors import UserError
from seeknet_core.evaluation.workers import TaskCache, file_digest, run_tasks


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


class Counted:
    """A worker that records every task it really runs (in-process runs only)."""

    calls: ClassVar[list[int]] = []

    def __call__(self, task: int) -> int:
        Counted.calls.append(task)
        return 10 * task


def test_a_resumed_run_reruns_only_the_missing_tasks(tmp_path):
    cache = TaskCache(tmp_path / "cache", {"config": 1})
    Counted.calls = []
    assert run_tasks([1, 2], Counted, cache=cache) == [10, 20]
    seen = []
    assert run_tasks([1, 2, 3], Counted, progress=seen.append, cache=cache) == [10, 20, 30]
    assert Counted.calls == [1, 2, 3] and sorted(seen) == [1, 2, 3]
    assert cache.reused == 2  # the first run's two results
    # The same tasks over two processes: all cached, nothing spawned, same results.
    assert run_tasks([1, 2, 3], partial(Square, 0), workers=2, cache=cache) == [10, 20, 30]


def test_results_are_reused_only_under_the_same_fingerprint(tmp_path):
    first = TaskCache(tmp_path / "cache", {"config": 1, "models": {"policy": "aa"}})
    first.save(4, "old")
    assert first.load(4) == (True, "old")
    retrained = TaskCache(tmp_path / "cache", {"config": 1, "models": {"policy": "bb"}})
    assert retrained.load(4) == (False, None)
    assert run_tasks([4], partial(Square, 0), cache=retrained) == [(4, 16)]
    first.clear()
    assert first.load(4) == (False, None) and not (tmp_path / "cache").exists()


def test_a_result_cut_short_counts_as_not_finished(tmp_path):
    cache = TaskCache(tmp_path / "cache", "run")
    cache.save(3, "stale")
    (stored,) = (tmp_path / "cache").rglob("*.pkl")
    stored.write_bytes(stored.read_bytes()[:5])
    assert cache.load(3) == (False, None)
    assert run_tasks([3], partial(Square, 0), cache=cache) == [(3, 9)]
    assert cache.load(3) == (True, (3, 9))


def test_file_digest_names_the_bytes(tmp_path):
    one, two = tmp_path / "a.pt", tmp_path / "b.pt"
    one.write_bytes(b"weights")
    two.write_bytes(b"weights")
    assert file_digest(one) == file_digest(two) != file_digest(tmp_path / "missing.pt") == ""


def test_the_key_adds_what_one_task_depends_on(tmp_path):
    digests = {"a": "1", "b": "2"}
    cache = TaskCache(tmp_path / "cache", "run", key=lambda task: (task, digests[task]))
    cache.save("a", "done with model 1")
    cache.save("b", "done with model 2")
    digests["b"] = "3"  # model b retrained: only its task is stale
    assert cache.load("a") == (True, "done with model 1")
    assert cache.load("b") == (False, None)


class Sleeper:
    """A worker that records its process id, then takes ``seconds`` per task."""

    def __init__(self, folder: str, seconds: float) -> None:
        self.seconds = seconds
        Path(folder, str(os.getpid())).touch()

    def __call__(self, task: int) -> int:
        time.sleep(self.seconds)
        return task


def _running(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    return "\nState:\tZ" not in status  # a zombie has exited; nobody reaped it yet


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads /proc")
def test_workers_stop_when_the_run_is_killed(tmp_path):
    script = (
        "import sys\n"
        f"sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "from functools import partial\n"
        "from test_evaluation_workers import Sleeper\n"
        "from seeknet_core.evaluation.workers import run_tasks\n"
        f"run_tasks(list(range(200)), partial(Sleeper, {str(tmp_path)!r}, 0.2), workers=2)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", script])
    deadline = time.monotonic() + 60
    while len(list(tmp_path.iterdir())) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    workers = [int(p.name) for p in tmp_path.iterdir()]
    assert len(workers) == 2, "the workers did not start"
    parent.send_signal(signal.SIGKILL)  # no clean-up runs: as when a run is killed
    parent.wait()
    deadline = time.monotonic() + 10
    while any(_running(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(_running(pid) for pid in workers)
