"""The IK and TOPP-RA benchmarks report what they measure (station/bench/kinematics, timing)."""

import numpy as np
import pytest

from planning import InvalidInputError, parameterize
from station.bench.kinematics import benchmark_ik
from station.bench.timing import benchmark_toppra, compare_with_drake, random_path


def _paths(n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [random_path(rng) for _ in range(n)]


def test_benchmark_ik_reports():
    out = benchmark_ik(50, seed=1, repeats=2, n_single=5)
    assert out["success_rate"] == 1.0
    assert out["recovered_rate"] == 1.0
    assert out["max_fk_error"] < 1e-9
    assert out["batch_us_per_pose_median"] > 0 and out["single_call_us_median"] > 0
    with pytest.raises(InvalidInputError):
        benchmark_ik(0)


def test_compare_with_drake_matches_duration():
    wp = _paths(1, 11)[0]
    out = compare_with_drake(wp)
    assert out["drake_ok"]
    assert out["ours_s"] == pytest.approx(parameterize(wp).duration)
    assert 0.97 < out["ratio"] < 1.03
    # Ours respects the limits; Drake's (same grid) overshoots the acceleration limit near
    # the end, so made feasible it is never faster than ours.
    assert out["ratio_vs_feasible"] <= 1.0 + 1e-6


def test_benchmark_reports_measurements():
    out = benchmark_toppra(n_paths=4, seed=3)
    assert out["n_paths"] == 4
    assert out["median_ms"] > 0.0 and out["median_cpu_ms"] >= 0.0
    assert out["max_limit_violation"] == 0.0
    assert out["max_limit_ratio"] > 0.99  # the limits are really reached
    assert 0.98 < out["duration_ratio_vs_drake"] <= 1.03
    assert out["drake_failures"] == 0
    assert sum(out["reasons"].values()) == 4
