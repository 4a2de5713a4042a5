"""Episodes over worker processes, deterministic: the same results in the same order for any N.

``run_tasks(tasks, make_worker, workers)`` returns ``[worker(task) for task in tasks]``. With
``workers > 1``, that many ``spawn`` processes each call ``make_worker()`` once (loading their
own models) and take task indices from a shared queue as they become free; results come back
keyed by index and are returned in task order. Determinism therefore rests on one property of
the worker, which the evaluation's workers have: a task's result depends only on the task
(every episode reseeds everything it draws from), never on which tasks the same process ran
before it.

Each worker process runs torch on one thread (the evaluation's segmenter and policy are
single-threaded too), so ``--workers N`` uses N cores.

A full run takes over an hour on two cores, so ``run_tasks`` can keep each finished result in a
:class:`TaskCache` folder: a run that was stopped and is started again with the same inputs
(``--resume``) reruns only the tasks it had not finished.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import pickle
import queue
import shutil
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from seeknet_core.errors import UserError

POLL_S = 2.0  # seconds between checks that every worker is still alive


def file_digest(path: str | Path) -> str:
    """SHA-256 of a file's bytes ('' when there is no such file): a model's identity in a
    :class:`TaskCache` fingerprint."""
    path = Path(path)
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else ""


class TaskCache:
    """Finished tasks' results in a folder, one pickle per task.

    A result is reused only under the same ``fingerprint`` (everything every result depends on
    besides its task: the run's settings) and the same ``key(task)`` (the task and whatever else
    that task alone depends on, such as the digest of the model it loads), so a changed setting
    or a retrained model never mixes into a resumed run, while adding tasks to a run keeps the
    ones already done. The code itself is not in the fingerprint; :meth:`clear` after changing
    it.

    Args:
        folder: where the pickles go (made on first write).
        fingerprint: JSON-serialisable description of the run.
        key: a task's identity (``repr``-stable); the task itself by default.
    """

    def __init__(
        self, folder: str | Path, fingerprint: Any, key: Callable[[Any], Any] | None = None
    ) -> None:
        self.folder = Path(folder)
        text = json.dumps(fingerprint, sort_keys=True, default=str)
        self.fingerprint = hashlib.sha256(text.encode()).hexdigest()[:16]
        self.key = key or (lambda task: task)
        self.reused = 0  # results :func:`run_tasks` took from here instead of running the task

    def _path(self, key: Any) -> Path:
        name = hashlib.sha256(repr(key).encode()).hexdigest()[:24]
        return self.folder / self.fingerprint / f"{name}.pkl"

    def load(self, task: Any) -> tuple[bool, Any]:
        """``(True, result)`` if ``task`` finished under this fingerprint, else ``(False, None)``;
        an unreadable file (a write cut short) counts as not finished."""
        key = self.key(task)
        try:
            with self._path(key).open("rb") as handle:
                stored_key, result = pickle.load(handle)
        except (OSError, pickle.UnpicklingError, EOFError, ValueError):
            return False, None
        return (True, result) if stored_key == key else (False, None)

    def save(self, task: Any, result: Any) -> None:
        """Keep ``result``; written to a temporary name and renamed, so never half a file."""
        key = self.key(task)
        path = self._path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_suffix(f".{os.getpid()}.tmp")
        with partial.open("wb") as handle:
            pickle.dump((key, result), handle, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(partial, path)

    def clear(self) -> None:
        """Forget every stored result (all fingerprints)."""
        shutil.rmtree(self.folder, ignore_errors=True)


def _serve(make_worker: Callable[[], Callable[[Any], Any]], tasks: Sequence[Any],
           todo: Any, done: Any) -> None:  # fmt: skip
    """A worker process: results of the task indices it takes from ``todo`` go to ``done``."""
    import torch

    torch.set_num_threads(1)
    index = -1
    parent = os.getppid()
    try:
        worker = make_worker()
        while (index := todo.get()) is not None:
            if os.getppid() != parent:  # the run was killed: do not drain its queue alone
                return
            done.put((index, worker(tasks[index]), None))
    except BaseException:  # reported to the parent, which stops the run
        done.put((index, None, traceback.format_exc()))


def run_tasks(
    tasks: Sequence[Any],
    make_worker: Callable[[], Callable[[Any], Any]],
    workers: int = 1,
    progress: Callable[[Any], None] | None = None,
    cache: TaskCache | None = None,
) -> list[Any]:
    """``[make_worker()(task) for task in tasks]``, over ``workers`` processes.

    Args:
        tasks: picklable task descriptions (e.g. ``(cell, family, seed)``).
        make_worker: picklable factory (a top-level function or class, or a
            ``functools.partial`` of one) of the per-process callable ``task -> result``;
            results must be picklable.
        workers: processes; 1 runs everything in this process.
        progress: called with each task as it finishes (in completion order), cached ones
            first.
        cache: where finished results are kept as they come; tasks already in it are not run.

    Returns:
        The results, in the order of ``tasks``, whatever ``workers`` is.

    Raises:
        UserError: if ``workers < 1``.
        RuntimeError: if a worker failed (its traceback in the message) or died.
    """
    if workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    results: dict[int, Any] = {}
    if cache is not None:
        for index, task in enumerate(tasks):
            found, result = cache.load(task)
            if found:
                results[index] = result
                cache.reused += 1
                if progress is not None:
                    progress(task)
    todo_indices = [i for i in range(len(tasks)) if i not in results]

    def finished(index: int, result: Any) -> None:
        results[index] = result
        if cache is not None:
            cache.save(tasks[index], result)
        if progress is not None:
            progress(tasks[index])

    if todo_indices:
        if workers == 1 or len(todo_indices) == 1:
            worker = make_worker()
            for index in todo_indices:
                finished(index, worker(tasks[index]))
        else:
            _run_in_processes(tasks, todo_indices, make_worker, workers, finished)
    return [results[i] for i in range(len(tasks))]


def _run_in_processes(
    tasks: Sequence[Any],
    todo_indices: Sequence[int],
    make_worker: Callable[[], Callable[[Any], Any]],
    workers: int,
    finished: Callable[[int, Any], None],
) -> None:
    """Run ``tasks[i]`` for each of ``todo_indices`` over ``workers`` spawned processes,
    calling ``finished(i, result)`` in the parent as each comes back."""
    context = mp.get_context("spawn")  # fresh interpreters: no forked torch/onnx state
    todo, done = context.Queue(), context.Queue()
    count = min(workers, len(todo_indices))
    for index in todo_indices:
        todo.put(index)
    for _ in range(count):
        todo.put(None)
    processes = [
        context.Process(target=_serve, args=(make_worker, tasks, todo, done), daemon=True)
        for _ in range(count)
    ]
    for process in processes:
        process.start()
    left = len(todo_indices)
    try:
        while left:
            try:
                index, result, error = done.get(timeout=POLL_S)
            except queue.Empty:
                if not any(p.is_alive() for p in processes) and done.empty():
                    raise RuntimeError(
                        f"every worker exited with {left} tasks left "
                        f"(exit codes {[p.exitcode for p in processes]})"
                    ) from None
                continue
            if error is not None:
                raise RuntimeError(f"worker failed on task {index}:\n{error}")
            finished(index, result)
            left -= 1
    finally:
        for process in processes:
            if process.is_alive():
                process.terminate()
            process.join()
