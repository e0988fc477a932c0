"""The batch runner: same results on every backend and worker count, no error lost."""

import importlib.util
import os

import pytest

from station.runner import BatchError, run_batch


def square_plus(config, index):
    return config["offset"] + index * index


def fail_on_odd(config, index):
    if index % 2:
        raise ValueError(f"task {index} is odd")
    return index


def test_inline_and_pool_give_the_same_results():
    cfg = {"offset": 10}
    one = run_batch(square_plus, cfg, 5, workers=1, progress=False)
    two = run_batch(square_plus, cfg, 5, workers=2, progress=False)
    assert one.values() == two.values() == [10, 11, 14, 19, 26]
    assert (one.workers, two.workers) == (1, 2)
    assert [r.index for r in two.results] == [0, 1, 2, 3, 4]


def pid_and_count(config, index):
    """This process's id and how many tasks it ran so far (a process's history)."""
    import station.runner as r

    r._test_tasks_run = getattr(r, "_test_tasks_run", 0) + 1
    return os.getpid(), r._test_tasks_run


def test_fresh_processes_run_every_task_in_a_new_process():
    for workers in (1, 2):
        got = run_batch(pid_and_count, None, 4, workers=workers, progress=False,
                        fresh_process=True).values()  # fmt: skip
        assert [n for _, n in got] == [1, 1, 1, 1]  # no task saw another's process
        assert len({pid for pid, _ in got}) == 4 and os.getpid() not in {p for p, _ in got}
    reused = run_batch(pid_and_count, None, 4, workers=2, progress=False).values()
    assert max(n for _, n in reused) > 1  # without: lanes run several tasks each


def test_errors_are_collected_per_task_with_tracebacks():
    for workers in (1, 2):
        res = run_batch(fail_on_odd, None, [0, 1, 2, 3], workers=workers, progress=False)
        assert not res.ok
        assert [r.index for r in res.failures] == [1, 3]
        f = res.failures[0]
        assert f.error == "ValueError: task 1 is odd"
        assert "Traceback" in f.traceback and "fail_on_odd" in f.traceback
        assert [r.value for r in res.results if r.ok] == [0, 2]
        with pytest.raises(Exception, match="2 of 4 tasks failed; task 1"):
            res.values()


def test_unpicklable_task_is_reported_not_raised():
    res = run_batch(lambda c, i: i, None, 2, workers=2, progress=False)
    assert len(res.failures) == 2
    assert "pickle" in res.failures[0].traceback.lower()


def test_bad_requests_say_what_is_valid():
    with pytest.raises(BatchError, match="valid: local, ray"):
        run_batch(square_plus, {}, 1, backend="dask")
    with pytest.raises(BatchError, match="workers must be an integer >= 1"):
        run_batch(square_plus, {}, 1, workers=0)
    with pytest.raises(BatchError, match="unique"):
        run_batch(square_plus, {}, [1, 1])


@pytest.mark.skipif(
    importlib.util.find_spec("ray") is not None, reason="only meaningful without ray"
)
def test_ray_backend_without_ray_says_how_to_get_it():
    with pytest.raises(BatchError, match="pip install ray"):
        run_batch(square_plus, {"offset": 0}, 2, backend="ray", progress=False)


def odd_fails_crash_dies(config, index):
    """Even: a value; odd: a task error; in config["crash"]: the worker process dies."""
    if index in config["crash"]:
        os._exit(3)
    return fail_on_odd(config, index)


@pytest.mark.skipif(
    importlib.util.find_spec("ray") is None,
    reason="ray is not installed (the optional extra: pip install '.[ray]')",
)
def test_ray_backend_gives_the_same_results_and_errors_as_local():
    # One batch (one local Ray start, ~5 s): values, task errors and a dying worker.
    # The task function lives in this test module: the workers get the driver's sys.path.
    tasks = [0, 1, 2, 3, 4, 5]
    ray_res = run_batch(
        odd_fails_crash_dies, {"crash": {5}}, tasks, backend="ray", workers=2, progress=False
    )
    local = run_batch(odd_fails_crash_dies, {"crash": set()}, tasks, workers=2, progress=False)
    assert (ray_res.backend, ray_res.workers) == ("ray", 2)
    assert [r.index for r in ray_res.results] == tasks
    assert [(r.ok, r.value, r.error) for r in ray_res.results[:5]] == [
        (r.ok, r.value, r.error) for r in local.results[:5]
    ]
    odd = ray_res.results[1]
    assert odd.error == "ValueError: task 1 is odd" and "fail_on_odd" in odd.traceback
    crashed = ray_res.results[5]
    assert not crashed.ok and crashed.error.startswith("ray: WorkerCrashedError: The worker died")
    assert "\x1b[" not in crashed.error + crashed.traceback
    with pytest.raises(Exception, match="3 of 6 tasks failed; task 1: ValueError: task 1 is odd"):
        ray_res.values()
    import ray

    assert not ray.is_initialized()  # the batch shut down the instance it started
