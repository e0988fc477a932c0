"""The held-out scenes detectors are judged on, one definition for every benchmark and card.

Learned detectors train on engine scenes (``pickstation datagen``) with seeds below
``HELD_OUT_SEED_START`` and objects of ``TRAINING_CATEGORIES`` only. Judged here, never
trained on:

* clutter: the default clutter scenario (every library category) at seeds
  ``CLUTTER_SEEDS``, from ``HELD_OUT_SEED_START`` up;
* clutter_2f140: the first ``SCALE_SEEDS`` of those clutter scenes with the Robotiq 2F-140
  (``SCALE_GRIPPER``) on the arm, its trials and labels with it: a detector trained for the
  2F-85 must serve it (the ngs detector through its w_ref, without retraining);
* singulated: one object on the table, of each of ``HELD_OUT_CATEGORIES`` (categories no
  training scene holds) at ``SINGULATED_SEEDS``, and of each of ``HELD_OUT_USER_MESHES``
  (concave meshes written for this project, ``station.objects.sample_meshes``, decomposed
  like any user mesh) at ``USER_MESH_SEEDS`` (each seed drops it in another pose).

Sizes: until 2026-12-22 the sets were 5 clutter scenes (1000-1004), 3 at the 2F-140's scale
and 7 singulated (seeds 1000-1001, one view of each mesh); a mean of per-scene success over
5 scenes moves by about 0.13 (one standard error) from draw to draw, too much to judge a
0.85 target by, so they grew to 20, 5 and 19. The first scenes of each set are the old ones.
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

from station.objects.library import CATEGORIES
from station.objects.sample_meshes import write_samples
from station.scenario import MeshObject, ProceduralObject, Scenario

HELD_OUT_SEED_START = 1000
HELD_OUT_CATEGORIES = ("mug", "toy_car")
TRAINING_CATEGORIES = tuple(c for c in CATEGORIES if c not in HELD_OUT_CATEGORIES)
HELD_OUT_USER_MESHES = ("torus", "blob", "l_bracket")
CLUTTER_SEEDS = tuple(range(HELD_OUT_SEED_START, HELD_OUT_SEED_START + 20))
SINGULATED_SEEDS = tuple(range(HELD_OUT_SEED_START, HELD_OUT_SEED_START + 5))
USER_MESH_SEEDS = SINGULATED_SEEDS[:3]
SCALE_GRIPPER = "robotiq_2f140"
SCALE_SEEDS = CLUTTER_SEEDS[:5]
USER_MESH_DENSITY = 700.0  # kg/m^3


@dataclasses.dataclass(frozen=True)
class HeldOutScene:
    """One held-out scene: its set (``clutter`` or ``singulated``), a name, the scenario."""

    kind: str
    name: str
    scenario: Scenario


def held_out_scenes(base: Scenario, mesh_dir: Path, *, quick: bool = False) -> list[HeldOutScene]:
    """The held-out scenes on ``base``'s cell (its cameras, gripper and physics; the
    ``clutter_2f140`` set swaps the gripper); user meshes are written into ``mesh_dir``.
    ``quick``: one scene of each set."""
    out: list[HeldOutScene] = []
    for seed in CLUTTER_SEEDS[: 1 if quick else None]:
        s = copy.deepcopy(base)
        s.random_seed = seed
        out.append(HeldOutScene("clutter", f"clutter seed {seed}", s))
    for seed in SCALE_SEEDS[: 1 if quick else None]:
        s = copy.deepcopy(base)
        s.random_seed = seed
        s.gripper.preset = SCALE_GRIPPER
        out.append(HeldOutScene("clutter_2f140", f"clutter seed {seed}, {SCALE_GRIPPER}", s))
    singles: list[tuple[str, object]] = []
    for cat in HELD_OUT_CATEGORIES:
        for seed in SINGULATED_SEEDS:
            singles.append((f"{cat} seed {seed}", (ProceduralObject(category=cat), seed)))
    paths = write_samples(mesh_dir, list(HELD_OUT_USER_MESHES))
    for name in HELD_OUT_USER_MESHES:
        obj = MeshObject(file=str(paths[name]), density=USER_MESH_DENSITY)
        for seed in USER_MESH_SEEDS:
            singles.append((f"user mesh {name} seed {seed}", (obj, seed)))
    for label, (obj, seed) in singles[: 1 if quick else None]:
        s = copy.deepcopy(base)
        s.random_seed = seed
        s.objects = [obj]
        s.clutter.random_objects = 0
        out.append(HeldOutScene("singulated", label, s))
    return out
