"""The batch runner: same results on every backend and worker count, no error lost."""

import importlib.util

import pytest

from station.batch_runner import BatchError, run_batch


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


@pytest.mark.skipif(
    importlib.util.find_spec("ray") is None,
    reason="ray is not installed (an optional extra: its wheel is ~80 MB, so the dev venv "
    "does without)",
)
def test_ray_backend_gives_the_same_results():
    cfg = {"offset": 3}
    ray_res = run_batch(square_plus, cfg, 4, backend="ray", workers=2, progress=False)
    assert ray_res.values() == run_batch(square_plus, cfg, 4, workers=1, progress=False).values()
