"""The shared input checks: number checks, output folders, and whether clutter fits."""

import math

import pytest

from station import validation as check
from station.errors import ScenarioError
from station.output_paths import OutputPathError, check_output_dir, staged_dir
from station.workspace_fit import (
    MAX_LAYERS,
    check_object_count,
    check_workspace_fit,
    max_library_objects,
    region_area,
)

REGION = [0.40, 0.66, -0.15, 0.15]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, True, "1", None, [1.0]])
def test_every_number_check_refuses_non_numbers_nan_and_inf(bad):
    for fn in (check.finite, check.positive, check.non_negative):
        with pytest.raises(ScenarioError, match="x.y must be"):
            fn("x.y", bad)
    with pytest.raises(ScenarioError, match="0 <= y <= 1"):
        check.in_range("x.y", bad, 0.0, 1.0)


def test_number_checks_say_the_valid_range_and_pass_good_values():
    assert check.positive("a", 2) == 2.0 and check.non_negative("a", 0) == 0.0
    assert check.in_range("d.dropout", 0.0, 0.0, 1.0, hi_open=True) == 0.0
    with pytest.raises(ScenarioError, match=r"0 <= dropout < 1, got 1"):
        check.in_range("d.dropout", 1, 0.0, 1.0, hi_open=True)
    with pytest.raises(ScenarioError, match=r"0 <= seed <= 4294967295, got -1"):
        check.seed("seed", -1)
    with pytest.raises(ScenarioError, match=r"count must be >= 0 \(an integer\), got 1.5"):
        check.integer("count", 1.5)
    with pytest.raises(ScenarioError, match=r"needs 3 finite numbers \[x, y, z\]"):
        check.finite_list("look_at", [0, math.nan, 1], 3, "[x, y, z]")


def test_the_count_limit_is_the_smallest_objects_in_max_layers():
    limit = max_library_objects(REGION)
    assert limit == int(MAX_LAYERS * region_area(REGION) / 0.03**2)
    check_object_count(limit, REGION)
    with pytest.raises(ScenarioError, match=f"at most {limit} there"):
        check_object_count(limit + 1, REGION)


def test_fit_refuses_an_object_too_large_and_a_pile_too_large_but_not_a_pile_that_fits():
    cube = ("cube", [0.1, 0.1, 0.1])
    per_layer = int(region_area(REGION) / 0.01)  # 10 cm cubes side by side
    check_workspace_fit(REGION, [cube] * int(MAX_LAYERS * per_layer))
    with pytest.raises(ScenarioError, match="cannot settle in clutter.region"):
        check_workspace_fit(REGION, [cube] * (int(MAX_LAYERS * per_layer) + 2))
    with pytest.raises(ScenarioError, match="big .* is larger than clutter.region"):
        check_workspace_fit(REGION, [("big", [0.27, 0.28, 0.4])])
    check_workspace_fit(REGION, [("long", [0.05, 0.25, 0.6])])  # lies across the region


def test_staged_dir_replaces_only_on_success_and_cleans_up(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    with pytest.raises(RuntimeError), staged_dir(out) as work:
        (work / "new.txt").write_text("new")
        raise RuntimeError("the job failed")
    assert [p.name for p in out.iterdir()] == ["old.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    with staged_dir(out) as work:
        (work / "new.txt").write_text("new")
    assert [p.name for p in out.iterdir()] == ["new.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_staged_dir_removes_the_parents_it_made_when_the_job_fails(tmp_path):
    with pytest.raises(RuntimeError), staged_dir(tmp_path / "a" / "b" / "out"):
        raise RuntimeError("the job failed")
    assert list(tmp_path.iterdir()) == []


def test_staged_dir_through_a_link_replaces_the_folder_it_points_to(tmp_path):
    target = tmp_path / "target"
    target.mkdir()
    (tmp_path / "link").symlink_to(target)
    with staged_dir(tmp_path / "link") as work:
        (work / "f.txt").write_text("x")
    assert (tmp_path / "link").is_symlink() and (target / "f.txt").is_file()


def test_output_dir_checks_say_what_is_valid(tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(OutputPathError, match="is an existing file, not a folder"):
        check_output_dir(tmp_path / "f")
    with pytest.raises(OutputPathError, match="is a file, not a folder"):
        check_output_dir(tmp_path / "f" / "sub")
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "x").write_text("")
    with pytest.raises(OutputPathError, match="not a scene output"):
        check_output_dir(tmp_path / "d", replaceable=lambda p: False, what="a scene output")
    assert check_output_dir(tmp_path / "d", replaceable=lambda p: True) == tmp_path / "d"
    assert check_output_dir(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
