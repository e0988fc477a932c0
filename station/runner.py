"""One batch runner for batch work (data generation, benchmark sweeps, many episodes).

A batch is a pure, picklable task function ``fn(config, index)`` run for a list of task
indices. Backends:

  ``local`` (default): a ``concurrent.futures.ProcessPoolExecutor`` (spawned workers, so
      Drake and VTK start clean in each) with ``workers`` processes (default: the CPU
      count); ``workers=1`` runs the tasks in this process, one after the other. Each
      worker is its own one-process pool running one task at a time, so a worker that dies
      (killed, out of memory, a native crash) fails only the task it was running; a new
      worker takes its place for the remaining tasks. Workers exit when this process dies.
  ``ray``: Ray tasks (one CPU each, at most ``workers`` at once) on the cluster that
      ``RAY_ADDRESS`` names (default ``workers``: its CPU count), or on a local instance
      started for the batch with ``workers`` CPUs (default: the CPU count) and shut down
      after it; needs the optional ``ray`` package (``pip install 'pickstation[ray]'``).
      Workers import the task function by module name: on a cluster the package must be
      installed on every node and output paths must be on a shared file system. A worker
      that dies fails its task (no retries), as on the local backend.

Each task's outcome is a :class:`TaskResult`: its value, or its error with the traceback
text; nothing is lost silently, and a crashed worker marks its tasks failed. Results come
back in index order, so a task function that depends only on (config, index) gives the
same results on every backend and worker count.
"""

from __future__ import annotations

import dataclasses
import logging
import multiprocessing
import os
import re
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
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
    except Exception as e:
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


def _run_inline(fn, config, indices, bar) -> list[TaskResult]:
    out = []
    for i in indices:
        out.append(call_task(fn, config, i))
        bar.update(1)
    return out


def _init_worker(parent_pid: int) -> None:
    """Worker initializer: one BLAS thread per worker (N workers use N cores, not N^2
    threads), and exit when the parent process dies (see :mod:`station.worker_exit`)."""
    from threadpoolctl import threadpool_limits

    from station.worker_exit import exit_with_parent

    threadpool_limits(limits=1)
    exit_with_parent(parent_pid)


def _worker_died(index: int, e: BaseException) -> TaskResult:
    result = _failed(index, e)
    result.error = (
        "WorkerDied: the worker process running this task died (killed, out of memory, or "
        "crashed in native code); a new worker took its place for the other tasks"
    )
    return result


def _new_lane(ctx) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(
        max_workers=1, mp_context=ctx, initializer=_init_worker, initargs=(os.getpid(),)
    )


def _submit(lanes: list, k: int, ctx, fn, config, index: int):
    """Submit task ``index`` to lane ``k``, starting the lane (again, if its worker died
    while it was idle)."""
    for _ in range(2):
        if lanes[k] is None:
            lanes[k] = _new_lane(ctx)
        try:
            return lanes[k].submit(call_task, fn, config, index)
        except BrokenProcessPool:
            lanes[k].shutdown(wait=True)
            lanes[k] = None
    raise BatchError(f"could not start a worker process for task {index}")


def _run_pool(fn, config, indices, workers, bar, fresh: bool = False) -> list[TaskResult]:
    """Run the tasks on ``workers`` lanes, each a one-process pool running one task at a
    time: a worker that dies breaks only its own lane, so exactly its task fails; the lane is
    restarted and the other tasks go on. ``fresh``: every task in a new process."""
    out = []
    ctx = multiprocessing.get_context("spawn")
    todo = list(reversed(indices))
    lanes: list[ProcessPoolExecutor | None] = [None] * workers
    running: dict[Any, tuple[int, int]] = {}  # future -> (lane, task index)
    try:
        while todo or running:
            busy = {lane for lane, _ in running.values()}
            for k in range(workers):
                if todo and k not in busy:
                    i = todo.pop()
                    running[_submit(lanes, k, ctx, fn, config, i)] = (k, i)
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for f in done:
                k, i = running.pop(f)
                try:
                    out.append(f.result())
                    if fresh:  # the next task of this lane starts a new process
                        lanes[k].shutdown(wait=True)
                        lanes[k] = None
                except BrokenProcessPool as e:
                    out.append(_worker_died(i, e))
                    lanes[k].shutdown(wait=True)
                    lanes[k] = None
                except BaseException as e:  # e.g. the task could not be pickled
                    out.append(_failed(i, e))
                bar.update(1)
    finally:
        for lane in lanes:
            if lane is not None:
                lane.shutdown(wait=True, cancel_futures=True)
    return out


# A local Ray instance started for one batch: a small object store (task arguments and results
# are small; Ray spills to disk past it), so it fits a small /dev/shm and leaves memory to the
# tasks; no dashboard, no usage reporting, its processes on the loopback address only.
RAY_LOCAL_OBJECT_STORE_BYTES = 200 * 2**20
_RAY_LOCAL_ENV = {"RAY_USAGE_STATS_ENABLED": "0", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def _import_ray(local: bool):
    if local and "ray" not in sys.modules:
        # Read by ray at import; setdefault: a user's own setting wins.
        for k, v in _RAY_LOCAL_ENV.items():
            os.environ.setdefault(k, v)
    try:
        import ray
    except ImportError:
        raise BatchError(
            "backend 'ray' needs the ray package (pip install 'pickstation[ray]' or "
            "pip install ray); or use backend 'local'"
        ) from None
    return ray


def _start_ray(ray, workers: int) -> bool:
    """Connect to the cluster (``RAY_ADDRESS``) or start a local instance with ``workers``
    CPUs; True when this call started Ray (and so shuts it down after the batch)."""
    if ray.is_initialized():
        return False
    address = os.environ.get("RAY_ADDRESS")
    common = {"include_dashboard": False, "log_to_driver": False, "logging_level": logging.WARNING}
    try:
        if address:
            ray.init(address=address, **common)
        else:
            # Workers import the task function by module name: give them this process's
            # import path, as the spawned workers of the local backend have it.
            path = os.pathsep.join(dict.fromkeys(os.path.abspath(p) for p in sys.path))
            ray.init(
                num_cpus=workers,
                object_store_memory=RAY_LOCAL_OBJECT_STORE_BYTES,
                runtime_env={"env_vars": {"PYTHONPATH": path}},
                **common,
            )
    except Exception as e:
        where = (
            f"connect to the Ray cluster at RAY_ADDRESS={address!r}"
            if address
            else f"start a local Ray instance ({workers} CPUs)"
        )
        msg = _ANSI.sub("", f"{type(e).__name__}: {e}").strip().splitlines()
        raise BatchError(
            f"backend 'ray' could not {where}: {msg[0] if msg else type(e).__name__}; "
            "see Ray's log under /tmp/ray/session_latest/logs, or use backend 'local'"
        ) from e
    return True


def _ray_failed(index: int, e: BaseException) -> TaskResult:
    """A task that Ray could not run or whose worker died, as a clear TaskResult (errors
    raised by the task itself come back inside its TaskResult from ``call_task``)."""
    cause = getattr(e, "cause", None)  # RayTaskError: the exception on the worker
    inner = cause if isinstance(cause, BaseException) else e
    lines = [ln.strip() for ln in _ANSI.sub("", str(inner)).splitlines() if ln.strip()] or [""]
    # RaySystemError's text is "System error: <the error>" with a traceback below it.
    first = lines[0].removeprefix("System error: ")
    error = f"{type(inner).__name__}: {first}" if first else type(inner).__name__
    if "No module named" in error:
        error += (
            " (ray workers import the task function by module name: install the package "
            "on the workers or put it on their PYTHONPATH)"
        )
    result = _failed(index, e)
    result.error = f"ray: {error}"
    result.traceback = _ANSI.sub("", result.traceback or "")
    return result


def _run_ray(fn, config, indices, workers, bar) -> tuple[list[TaskResult], int]:
    """Run the tasks as Ray tasks, at most ``workers`` at once (None: as many as the
    cluster's CPUs). Returns the results and the number of concurrent tasks."""
    local = not os.environ.get("RAY_ADDRESS")
    ray = _import_ray(local)
    n_local = workers or os.cpu_count() or 1
    started = _start_ray(ray, max(1, min(n_local, len(indices))))
    refs: dict[Any, int] = {}  # in flight: ref -> task index
    try:
        if workers is None:
            workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        workers = max(1, min(workers, len(indices)))
        # No retries: a crashed worker fails its task, as on the local backend (a rerun
        # of datagen resumes); the task's own errors are caught in call_task.
        remote = ray.remote(num_cpus=1, max_retries=0)(call_task)
        config_ref = ray.put(config)  # stored once, not once per task
        todo = list(reversed(indices))
        out: list[TaskResult] = []
        while todo or refs:
            while todo and len(refs) < workers:
                i = todo.pop()
                refs[remote.remote(fn, config_ref, i)] = i
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                i = refs.pop(ref)
                try:
                    out.append(ray.get(ref))
                except Exception as e:
                    out.append(_ray_failed(i, e))
                bar.update(1)
        return out, workers
    except BaseException:
        if not started:  # on a cluster that outlives the batch, stop what is still running
            for ref in refs:
                ray.cancel(ref, force=True)
        raise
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
    fresh_process: bool = False,
) -> BatchResult:
    """Run ``fn(config, i)`` for every task index (``tasks`` = a count n for 0..n-1, or the
    indices); ``fn`` must be a module-level function and ``config`` picklable.

    ``fresh_process`` (local backend): every task in a new worker process, also with one
    worker, so that a task's result cannot depend on which tasks its process ran before
    (numerical libraries' results can depend on a process's history: its memory layout)."""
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
            results, n_workers = _run_ray(fn, config, indices, workers, bar)
        elif n_workers == 1 and not fresh_process:
            results = _run_inline(fn, config, indices, bar)
        else:
            results = _run_pool(fn, config, indices, n_workers, bar, fresh_process)
    results.sort(key=lambda r: r.index)
    return BatchResult(results, backend, n_workers, time.perf_counter() - t0)
