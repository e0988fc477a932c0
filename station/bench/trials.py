"""How often analytic grasp labels survive a simulated trial, and how fast trials run.

``label_trial_agreement`` samples force-closure antipodal labels
(``perception.sample_antipodal_grasps``, Ferrari-Canny epsilon > 0 at the sampler's friction)
on a fixed, seeded set of procedural objects resting upright on the table at the origin, runs
one GPNet-protocol trial per label (``station.trials.run``) and reports the share that
succeed. The labels are filtered with the trial's gripper (fingers and housing) swept over
the trial's approach from the pre-grasp pose (``AntipodalSamplerConfig.for_gripper``), so
they are labels that gripper can execute. ``benchmark_trials`` adds the trial rate per core.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence

import numpy as np

from perception.grasps.antipodal import AntipodalSamplerConfig, sample_antipodal_grasps
from perception.grasps.gripper import GripperSpec
from station.errors import ScenarioError
from station.objects.library import make_object
from station.trials.config import TrialConfig
from station.trials.run import TrialOutcome, TrialResult, run_grasp_trials

BENCH_CATEGORIES = ("cuboid", "cylinder", "soda_can")
"""The procedural categories of the fixed benchmark set."""


@dataclasses.dataclass(frozen=True)
class LabelAgreement:
    """Simulated outcomes of analytic force-closure labels.

    Attributes:
      share: successful trials / force-closure labels tried (0 when none).
      labels: number of labels simulated.
      successes: number of successful trials.
      per_category: category -> (labels, successes).
      outcome_counts: outcome name -> count over all labels.
      cpu_s: process CPU time spent in ``run_grasp_trials`` [s].
      outcomes: (labels,) int8 ``TrialOutcome`` of every label, object by object.
    """

    share: float
    labels: int
    successes: int
    per_category: dict[str, tuple[int, int]]
    outcome_counts: dict[str, int]
    cpu_s: float
    outcomes: np.ndarray


def bench_objects(seed: int, categories: Sequence[str] = BENCH_CATEGORIES) -> list:
    """One seeded procedural object per category (object frame = world: upright at the
    origin on the table z = 0). Returns a list of ObjectGeometry."""
    rng = np.random.default_rng(seed)
    return [make_object(cat, f"{cat}_{i}", rng) for i, cat in enumerate(categories)]


def label_sampler(
    spec: GripperSpec | None = None, config: TrialConfig | None = None
) -> AntipodalSamplerConfig:
    """The benchmark's label sampler: force-closure antipodal labels whose gripper ``spec``
    (default 2F-85 class), fingers and housing, clears the object and the table all along the
    trial's approach (``config.protocol.approach_distance``, default ``TrialConfig()``'s)."""
    spec = GripperSpec() if spec is None else spec
    config = TrialConfig() if config is None else config
    return AntipodalSamplerConfig.for_gripper(spec, config.protocol.approach_distance)


def label_trial_agreement(
    labels_per_object: int = 30,
    seed: int = 0,
    *,
    spec: GripperSpec | None = None,
    categories: Sequence[str] = BENCH_CATEGORIES,
    sampler: AntipodalSamplerConfig | None = None,
    config: TrialConfig | None = None,
) -> LabelAgreement:
    """Share of force-closure antipodal labels that also succeed in simulation.

    Args:
      labels_per_object: labels drawn (uniformly, seeded) from each object's force-closure
        set; fewer when the sampler found fewer.
      seed: fixes the objects, the labels and the subsets.
      spec: the gripper (default 2F-85 class).
      categories: one object per category.
      sampler: antipodal sampler parameters; default ``label_sampler(spec, config)``.
      config: trial parameters; default ``TrialConfig()``.
    """
    if labels_per_object < 1:
        raise ScenarioError(f"labels_per_object must be >= 1, got {labels_per_object}")
    spec = GripperSpec() if spec is None else spec
    sampler = label_sampler(spec, config) if sampler is None else sampler
    rng = np.random.default_rng(seed + 1)
    per_category: dict[str, tuple[int, int]] = {}
    counts = dict.fromkeys((o.name for o in TrialOutcome), 0)
    cpu = 0.0
    outcomes = []
    for geometry in bench_objects(seed, categories):
        labels = sample_antipodal_grasps(geometry.collision_surface_mesh(), spec, rng, sampler)
        if len(labels) > labels_per_object:
            labels = labels[np.sort(rng.choice(len(labels), labels_per_object, replace=False))]
        world = labels.transformed(np.eye(4), "world")
        t0 = time.process_time()
        result: TrialResult = run_grasp_trials(geometry, np.eye(4), world, spec, config, seed)
        cpu += time.process_time() - t0
        outcomes.append(result.outcomes)
        per_category[geometry.category] = (len(result), int(result.success.sum()))
        for k, v in result.counts().items():
            counts[k] += v
    n = sum(a for a, _ in per_category.values())
    s = sum(b for _, b in per_category.values())
    all_outcomes = np.concatenate(outcomes) if outcomes else np.zeros(0, np.int8)
    return LabelAgreement(s / n if n else 0.0, n, s, per_category, counts, cpu, all_outcomes)


def benchmark_trials(
    n: int = 90,
    seed: int = 0,
    config: TrialConfig | None = None,
    compare_reference: bool = True,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Trial rate and label agreement on the fixed seeded set.

    ``n`` labels in all, split evenly over ``BENCH_CATEGORIES``. ``trials_per_s`` is trials
    per second of this process's CPU time (``time.process_time``) spent in
    ``run_grasp_trials``, i.e. per core: the simulation is single threaded, and CPU time is
    not inflated by other load on a shared machine. Pin the process (``taskset -c 1``) for a
    steady figure. Start-pose collisions are counted as trials (they are checked, not
    simulated); ``simulated_trials_per_s`` excludes them.

    ``compare_reference`` also runs the same labels through ``TrialConfig.reference()`` (the
    station's hydroelastic contact at 2 ms, about 8x slower) and reports
    ``reference_outcome_agreement``: the share of labels whose outcome is the same in both.
    """
    per = max(1, n // len(BENCH_CATEGORIES))
    agreement = label_trial_agreement(per, seed, config=config)
    simulated = agreement.labels - agreement.outcome_counts["START_IN_COLLISION"]
    cpu = max(agreement.cpu_s, 1e-9)
    out = {
        "trials": agreement.labels,
        "trials_per_s": agreement.labels / cpu,
        "simulated_trials_per_s": simulated / cpu,
        "cpu_s": agreement.cpu_s,
        "label_trial_agreement": agreement.share,
        "per_category": {
            k: {"labels": a, "successes": b} for k, (a, b) in agreement.per_category.items()
        },
        "outcomes": agreement.outcome_counts,
        "seed": seed,
    }
    if compare_reference:
        if log is not None:
            log("trials: the same labels in the reference (hydroelastic, 2 ms) trial ...")
        ref = label_trial_agreement(per, seed, config=TrialConfig.reference())
        same = agreement.outcomes == ref.outcomes
        out.update(
            {
                "reference_trials_per_s": ref.labels / max(ref.cpu_s, 1e-9),
                "reference_label_trial_agreement": ref.share,
                "reference_outcome_agreement": float(same.mean()) if len(same) else 0.0,
                "reference_outcomes": ref.outcome_counts,
            }
        )
    return out
