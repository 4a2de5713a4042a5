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
"""

from __future__ import annotations

import multiprocessing as mp
import queue
import traceback
from collections.abc import Callable, Sequence
from typing import Any

from seeknet_core.errors import UserError

POLL_S = 2.0  # seconds between checks that every worker is still alive


def _serve(make_worker: Callable[[], Callable[[Any], Any]], tasks: Sequence[Any],
           todo: Any, done: Any) -> None:  # fmt: skip
    """A worker process: results of the task indices it takes from ``todo`` go to ``done``."""
    import torch

    torch.set_num_threads(1)
    index = -1
    try:
        worker = make_worker()
        while (index := todo.get()) is not None:
            done.put((index, worker(tasks[index]), None))
    except BaseException:  # reported to the parent, which stops the run
        done.put((index, None, traceback.format_exc()))


def run_tasks(
    tasks: Sequence[Any],
    make_worker: Callable[[], Callable[[Any], Any]],
    workers: int = 1,
    progress: Callable[[Any], None] | None = None,
) -> list[Any]:
    """``[make_worker()(task) for task in tasks]``, over ``workers`` processes.

    Args:
        tasks: picklable task descriptions (e.g. ``(cell, family, seed)``).
        make_worker: picklable factory (a top-level function or class, or a
            ``functools.partial`` of one) of the per-process callable ``task -> result``;
            results must be picklable.
        workers: processes; 1 runs everything in this process.
        progress: called with each task as it finishes (in completion order).

    Returns:
        The results, in the order of ``tasks``, whatever ``workers`` is.

    Raises:
        UserError: if ``workers < 1``.
        RuntimeError: if a worker failed (its traceback in the message) or died.
    """
    if workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    if workers == 1 or len(tasks) <= 1:
        worker = make_worker()
        results = []
        for task in tasks:
            results.append(worker(task))
            if progress is not None:
                progress(task)
        return results
    context = mp.get_context("spawn")  # fresh interpreters: no forked torch/onnx state
    todo, done = context.Queue(), context.Queue()
    count = min(workers, len(tasks))
    for index in range(len(tasks)):
        todo.put(index)
    for _ in range(count):
        todo.put(None)
    processes = [
        context.Process(target=_serve, args=(make_worker, tasks, todo, done), daemon=True)
        for _ in range(count)
    ]
    for process in processes:
        process.start()
    results: dict[int, Any] = {}
    try:
        while len(results) < len(tasks):
            try:
                index, result, error = done.get(timeout=POLL_S)
            except queue.Empty:
                if not any(p.is_alive() for p in processes) and done.empty():
                    raise RuntimeError(
                        f"every worker exited with {len(tasks) - len(results)} tasks left "
                        f"(exit codes {[p.exitcode for p in processes]})"
                    ) from None
                continue
            if error is not None:
                raise RuntimeError(f"worker failed on task {index}:\n{error}")
            results[index] = result
            if progress is not None:
                progress(tasks[index])
    finally:
        for process in processes:
            if process.is_alive():
                process.terminate()
            process.join()
    return [results[i] for i in range(len(tasks))]
