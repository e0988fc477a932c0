"""The held-out sets: what the benchmarks judge on is never what the shipped checkpoints were
trained on (scenario seeds and categories of the documented datagen configs), and the sets
have the sizes and order ``station.evaluation.held_out`` documents."""

from pathlib import Path

import pytest

from station.datagen.config import load_datagen_config, scenario_seed
from station.evaluation.held_out import (
    CLUTTER_SEEDS,
    HELD_OUT_CATEGORIES,
    HELD_OUT_SEED_START,
    HELD_OUT_USER_MESHES,
    SCALE_SEEDS,
    SINGULATED_SEEDS,
    USER_MESH_SEEDS,
    held_out_scenes,
)
from station.scenario import load_scenario

DOCS = Path(__file__).resolve().parents[2] / "docs"


@pytest.mark.parametrize("name", ["datagen_ngs.yaml", "datagen_gpnet.yaml"])
def test_no_training_scene_has_a_held_out_seed_or_category(name):
    config = load_datagen_config(DOCS / name)
    seeds = {scenario_seed(config, i) for i in range(config.num_scenes)}
    held = set(CLUTTER_SEEDS) | set(SINGULATED_SEEDS) | set(USER_MESH_SEEDS)
    assert min(held) == HELD_OUT_SEED_START
    assert not seeds & held
    assert config.categories and not set(config.categories) & set(HELD_OUT_CATEGORIES)
    assert not config.keep_scenario_objects  # the scenario's own mug and toy car stay out


def test_the_sets_have_their_documented_sizes_old_scenes_first(tmp_path):
    scenes = held_out_scenes(load_scenario(), tmp_path)
    kinds = [s.kind for s in scenes]
    assert kinds.count("clutter") == len(CLUTTER_SEEDS) == 20
    assert kinds.count("clutter_2f140") == len(SCALE_SEEDS) == 5
    singles = [s for s in scenes if s.kind == "singulated"]
    n = len(HELD_OUT_CATEGORIES) * len(SINGULATED_SEEDS)
    assert len(singles) == n + len(HELD_OUT_USER_MESHES) * len(USER_MESH_SEEDS) == 19
    assert [s.scenario.random_seed for s in scenes[:5]] == list(range(1000, 1005))
    assert all(len(s.scenario.objects) == 1 for s in singles)
    assert len({s.name for s in scenes}) == len(scenes)
