"""One batch runner for batch work (data generation, benchmark sweeps, many episodes).

A batch is a pure, picklable task function ``fn(config, index)`` run for a list of task
indices. Backends:

  ``local`` (default): a ``concurrent.futures.ProcessPoolExecutor`` (spawned workers, so
      Drake and VTK start clean in each) with ``workers`` processes (default: the CPU
      count); ``workers=1`` runs the tasks in this process, one after the other.
  ``ray``: Ray tasks (one CPU each) on the cluster ``ray.init()`` finds (``RAY_ADDRESS``)
      or on a local one started for the batch; needs the optional ``ray`` package.

Each task's outcome is a :class:`TaskResult`: its value, or its error with the traceback
text; nothing is lost silently, and a crashed worker marks its tasks failed. Results come
back in index order, so a task function that depends only on (config, index) gives the
same results on every backend and worker count.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from tqdm import tqdm

from station.errors import StationError

BACKENDS = ("local", "ray")


class BatchError(StationError, ValueError):
    """A batch request is invalid (unknown backend, bad worker count, ray not installed)."""


@dataclasses.dataclass
class TaskResult:
    """One task: ``ok`` with ``value``, or not with ``error`` (one line) and ``traceback``."""

    index: int
    ok: bool
    value: Any = None
    error: str | None = None
    traceback: str | None = None
    wall_s: float = 0.0


@dataclasses.dataclass
class BatchResult:
    """All tasks' results in index order, and how the batch ran."""

    results: list[TaskResult]
    backend: str
    workers: int
    wall_s: float

    @property
    def failures(self) -> list[TaskResult]:
        return [r for r in self.results if not r.ok]

    @property
    def ok(self) -> bool:
        return not self.failures

    def values(self) -> list[Any]:
        """The values of all tasks; raises :class:`StationError` naming the first failure."""
        if self.failures:
            f = self.failures[0]
            raise StationError(
                f"{len(self.failures)} of {len(self.results)} tasks failed; task {f.index}: "
                f"{f.error}\n{f.traceback}"
            )
        return [r.value for r in self.results]


def call_task(fn: Callable[[Any, int], Any], config: Any, index: int) -> TaskResult:
    """Run one task, catching its error with the traceback text (runs in the worker)."""
    t0 = time.perf_counter()
    try:
        value = fn(config, index)
    except Exception as e:  # noqa: BLE001 - every task error is reported, none raised
        return TaskResult(
            index,
            False,
            error=f"{type(e).__name__}: {e}".splitlines()[0],
            traceback=traceback.format_exc(),
            wall_s=time.perf_counter() - t0,
        )
    return TaskResult(index, True, value=value, wall_s=time.perf_counter() - t0)


def _failed(index: int, e: BaseException) -> TaskResult:
    text = "".join(traceback.format_exception(type(e), e, e.__traceback__))
    error = f"{type(e).__name__}: {e}".splitlines()[0]
    return TaskResult(index, False, error=error, traceback=text)


def _run_inline(fn, config, indices, bar) -> list[TaskResult]:  # noqa: ANN001
    out = []
    for i in indices:
        out.append(call_task(fn, config, i))
        bar.update(1)
    return out


def _run_pool(fn, config, indices, workers, bar) -> list[TaskResult]:  # noqa: ANN001
    out = []
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(call_task, fn, config, i): i for i in indices}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                try:
                    out.append(f.result())
                except BaseException as e:  # noqa: BLE001 - a crashed worker, a pickling error
                    out.append(_failed(futures[f], e))
                bar.update(1)
    return out


def _run_ray(fn, config, indices, workers, bar) -> list[TaskResult]:  # noqa: ANN001
    try:
        import ray
    except ImportError:
        raise BatchError(
            "backend 'ray' needs the ray package (pip install ray); or use backend 'local'"
        ) from None
    started = not ray.is_initialized()
    if started:
        kwargs = {} if os.environ.get("RAY_ADDRESS") else {"num_cpus": workers}
        ray.init(include_dashboard=False, log_to_driver=False, **kwargs)
    try:
        remote = ray.remote(num_cpus=1)(call_task)
        refs = {remote.remote(fn, config, i): i for i in indices}
        pending = list(refs)
        out = []
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    out.append(ray.get(ref))
                except Exception as e:  # noqa: BLE001 - a lost worker or node
                    out.append(_failed(refs[ref], e))
                bar.update(1)
        return out
    finally:
        if started:
            ray.shutdown()


def run_batch(
    fn: Callable[[Any, int], Any],
    config: Any,
    tasks: int | Sequence[int],
    *,
    backend: str = "local",
    workers: int | None = None,
    progress: bool = True,
    desc: str = "tasks",
) -> BatchResult:
    """Run ``fn(config, i)`` for every task index (``tasks`` = a count n for 0..n-1, or the
    indices); ``fn`` must be a module-level function and ``config`` picklable."""
    if backend not in BACKENDS:
        raise BatchError(f"backend {backend!r} is not known; valid: {', '.join(BACKENDS)}")
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise BatchError(f"workers must be an integer >= 1 (or None = CPU count), got {workers!r}")
    indices = list(range(tasks)) if isinstance(tasks, int) else [int(i) for i in tasks]
    if len(set(indices)) != len(indices):
        raise BatchError("task indices must be unique")
    n_workers = max(1, min(workers or os.cpu_count() or 1, max(1, len(indices))))
    t0 = time.perf_counter()
    with tqdm(total=len(indices), desc=desc, unit="task", disable=not progress) as bar:
        if backend == "ray":
            results = _run_ray(fn, config, indices, n_workers, bar)
        elif n_workers == 1:
            results = _run_inline(fn, config, indices, bar)
        else:
            results = _run_pool(fn, config, indices, n_workers, bar)
    results.sort(key=lambda r: r.index)
    return BatchResult(results, backend, n_workers, time.perf_counter() - t0)
