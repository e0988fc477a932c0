"""``pickstation bench detect``: speed and quality of grasp detectors on held-out scenes.

Per detector (each on the same scenes in one run):

* speed: ``median_ms`` of ``detect`` on the first clutter scene's 640x480 frame (one warm-up,
  then ``TIMING_RUNS`` runs), ``stages_median_ms`` per stage, ``grasps_per_frame``; for a
  per-object detector (``gpnet``) also ``objects_per_frame`` and ``median_ms_per_object``;
* quality on each held-out set (``station.evaluation.held_out``: ``clutter``,
  ``clutter_2f140`` (the same detector built for the 2F-140: a learned one is not retrained)
  and ``singulated``), the mean over its scenes of ``success_at_k`` (simulated trials of the
  top k% after NMS), ``rule_success_at_k`` and ``coverage_at_k`` (GPNet's rule: 25 mm, 30
  degrees, against the scene's full label set), for k = 10, 30, 50, 100, ``fc_ap``
  (graspnetAPI force-closure AP against the scene's labels), ``collision_rate`` (kept grasps
  whose gripper boxes meet an object mesh or the table) and ``grasps``; the same keys with
  ``_noise_1cm`` and ``_noise_2cm`` for the frame's depth with zero-mean Gaussian noise of
  that standard deviation added to every valid pixel (on top of the camera's own noise
  model).

Per detector also ``reproduce``: the analytic figures (``fc_ap``, ``collision_rate``,
``grasps``) of its detection on the first clutter scene without added noise, which
:func:`reproduce` recomputes in seconds (no trials): a checkpoint's card carries them
(:func:`write_card`) and a test checks that the shipped weights still give them.

Keys at the top: ``device``, ``torch_threads``, ``frame`` [width, height], ``sets`` (the scene
names per set), ``unavailable`` (registered detectors that could not be built, e.g. ``ngs``
without a checkpoint, with the reason; only when no ``--detector`` is named). ``quick``: one
scene per set, no noise variants, no trials (a smoke test).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from perception.detectors import Detector, detector_names
from perception.errors import PerceptionError
from perception.frames import RgbdFrame
from station.detection import scenario_detector
from station.errors import StationError
from station.evaluation.held_out import held_out_scenes
from station.evaluation.scenes import StationEvalScene, evaluate_scene_grasps, scene_from_scenario
from station.scenario import Scenario

TIMING_RUNS = 5
NOISE_LEVELS = ((0.0, ""), (0.01, "_noise_1cm"), (0.02, "_noise_2cm"))
#: The percentages k of the @k% figures (GPNet's protocol: 10, 30, 50, 100).
PERCENTS = ("10", "30", "50", "100")
QUALITY_KEYS = (
    *(f"success_at_{k}" for k in PERCENTS),
    *(f"rule_success_at_{k}" for k in PERCENTS),
    *(f"coverage_at_{k}" for k in PERCENTS),
    "fc_ap",
    "collision_rate",
    "grasps",
)


def noisy(frame: RgbdFrame, sigma: float, rng: np.random.Generator) -> RgbdFrame:
    """``frame`` with N(0, sigma^2) [m] added to every valid depth pixel (invalid stay 0)."""
    if sigma <= 0:
        return frame
    d = frame.depth.astype(np.float64)
    ok = frame.valid_depth()
    d[ok] += rng.normal(0.0, sigma, size=int(ok.sum()))
    d[ok] = np.maximum(d[ok], 0.0)
    return frame.replace(depth=d.astype(np.float32))


def _quality(
    detector: Detector, scene: StationEvalScene, frame: RgbdFrame, seed: int, run_sim: bool
) -> dict[str, float | None]:
    grasps_C = detector.detect(frame, rng=np.random.default_rng(seed))
    world = grasps_C.transformed(frame.X_WC, "world")
    report = evaluate_scene_grasps(world, scene, run_sim=run_sim).to_json()
    sim = report.get("sim_success_at") or {}
    rule = report.get("rule_success_at") or {}
    cover = report.get("coverage_at") or {}
    return {
        **{f"success_at_{k}": sim.get(k) for k in PERCENTS},
        **{f"rule_success_at_{k}": rule.get(k) for k in PERCENTS},
        **{f"coverage_at_{k}": cover.get(k) for k in PERCENTS},
        "fc_ap": report.get("ap"),
        "collision_rate": report.get("collision_rate"),
        "grasps": float(report.get("num_kept", 0)),
    }


REPRODUCE_KEYS = ("fc_ap", "collision_rate", "grasps")


def reproduce(base: Scenario, detector: Detector, mesh_dir: Path) -> dict:
    """The ``reproduce`` block (module docstring) of ``detector`` on ``base``'s cell."""
    held = held_out_scenes(base, mesh_dir, quick=True)[0]
    scene = scene_from_scenario(held.scenario, base_dir=mesh_dir)
    q = _quality(detector, scene, scene.camera, held.scenario.random_seed, False)
    return {"scene": held.name, **{k: q[k] for k in REPRODUCE_KEYS}}


def write_card(card_path: str | Path, result: dict) -> dict:
    """Put a ``bench_detect`` result into a checkpoint's card (JSON beside its weights):
    ``held_out`` (every detector of the run, for comparison) and ``reproduce`` (the card's
    own detector's). Returns the new card."""
    import json

    p = Path(card_path)
    card = json.loads(p.read_text())
    name = card.get("detector")
    if name not in result.get("detectors", {}):
        raise StationError(
            f"card {str(p)!r} is for detector {name!r}, which this run did not measure "
            f"(measured: {', '.join(result.get('detectors', {})) or 'none'})"
        )
    runs = {
        k: {kk: vv for kk, vv in v.items() if kk != "reproduce"}
        for k, v in result["detectors"].items()
    }
    card["held_out"] = {
        "device": result.get("device"),
        "torch_threads": result.get("torch_threads"),
        "frame": result.get("frame"),
        "sets": result.get("sets"),
        "detectors": runs,
    }
    card["reproduce"] = result["detectors"][name]["reproduce"]
    tmp = p.with_name(f".{p.name}.tmp")
    tmp.write_text(json.dumps(card, indent=2) + "\n")
    tmp.replace(p)
    return card


def _mean(rows: list[dict], key: str) -> float | None:
    values = [r[key] for r in rows if r.get(key) is not None]
    return float(np.mean(values)) if values else None


def _timing(detector: Detector, frame: RgbdFrame) -> dict:
    detector.detect(frame, rng=np.random.default_rng(0))  # warm-up (imports, caches)
    totals, stages, counts, objects = [], {}, [], []
    for i in range(TIMING_RUNS):
        t0 = time.perf_counter()
        g = detector.detect(frame, rng=np.random.default_rng(i))
        totals.append(1e3 * (time.perf_counter() - t0))
        counts.append(len(g))
        objects.append(getattr(detector, "last_objects", None))
        for name, s in detector.last_timings.stages:
            stages.setdefault(name, []).append(1e3 * s)
    out = {
        "median_ms": statistics.median(totals),
        "stages_median_ms": {k: statistics.median(v) for k, v in stages.items()},
        "grasps_per_frame": statistics.median(counts),
    }
    if all(n for n in objects):  # a per-object detector (gpnet): its time per object
        out["objects_per_frame"] = statistics.median(objects)
        out["median_ms_per_object"] = statistics.median(
            t / n for t, n in zip(totals, objects, strict=True)
        )
    return out


def bench_detect(
    base: Scenario,
    names: Sequence[str] | None = None,
    *,
    quick: bool = False,
    config_text: str | None = None,
    trials: bool = True,
    log: Callable[[str], None] = lambda m: None,
) -> dict:
    """The benchmark (module docstring) for detectors ``names`` (default: all registered);
    ``config_text``: YAML over the defaults of the one detector named (e.g. another
    checkpoint), recorded as ``config_text`` in the result; ``trials`` False: no simulated
    trials (the ``success_at_*`` keys are None; rule success, coverage, AP and collisions
    stay), ``trials: false`` in the result."""
    import torch

    detectors: dict[str, Detector] = {}
    unavailable: dict[str, str] = {}
    if config_text is not None and (not names or len(names) != 1):
        raise StationError("a detector config applies to one detector: name exactly one")
    if names:  # asked for: must build
        detectors = {n: scenario_detector(base, n, config_text=config_text) for n in names}
    else:
        for n in detector_names():  # all registered: report those that cannot be built
            try:
                detectors[n] = scenario_detector(base, n)
            except PerceptionError as e:
                unavailable[n] = str(e)
    names = list(detectors)
    levels = NOISE_LEVELS[:1] if quick else NOISE_LEVELS
    out: dict = {
        "device": "cpu",
        "torch_threads": torch.get_num_threads(),
        "sets": {},
        "detectors": {n: {} for n in names},
        "unavailable": unavailable,
    }
    if config_text is not None:
        out["config_text"] = config_text
    if not trials:
        out["trials"] = False
    rows: dict[str, dict[str, list[dict]]] = {n: {} for n in names}
    others: dict[tuple[str, str], Detector] = {}  # detectors for another gripper
    with tempfile.TemporaryDirectory() as tmp:
        scenes = held_out_scenes(base, Path(tmp), quick=quick)
        timed = False
        for k, held in enumerate(scenes):
            t0 = time.perf_counter()
            scene = scene_from_scenario(held.scenario, base_dir=Path(tmp))
            if scene.camera is None:
                raise StationError("bench detect needs a scenario with a camera")
            out["sets"].setdefault(held.kind, []).append(held.name)
            out["frame"] = [scene.camera.width, scene.camera.height]
            log(f"[{k + 1}/{len(scenes)}] {held.kind}: {held.name} ({len(scene.labels)} labels)")
            for name in names:
                det = detectors[name]
                if held.scenario.gripper.preset != base.gripper.preset:
                    key = (name, held.scenario.gripper.preset)
                    if key not in others:
                        others[key] = scenario_detector(
                            held.scenario, name, config_text=config_text
                        )
                    det = others[key]
                if not timed:
                    out["detectors"][name].update(_timing(det, scene.camera))
                for sigma, suffix in levels:
                    frame = noisy(scene.camera, sigma, np.random.default_rng([k, int(1e4 * sigma)]))
                    seed = held.scenario.random_seed
                    q = _quality(det, scene, frame, seed, trials and not quick)
                    if k == 0 and sigma == 0.0:
                        out["detectors"][name]["reproduce"] = {
                            "scene": held.name,
                            **{key: q[key] for key in REPRODUCE_KEYS},
                        }
                    rows[name].setdefault(held.kind, []).append(
                        {f"{key}{suffix}": v for key, v in q.items()}
                    )
                log(f"    {name}: {rows[name][held.kind][-len(levels)]}")
            timed = True
            log(f"    ({time.perf_counter() - t0:.0f} s)")
    for name in names:
        for kind, rs in rows[name].items():
            summary = {"scenes": len(out["sets"][kind])}
            for _, suffix in levels:
                for key in QUALITY_KEYS:
                    summary[f"{key}{suffix}"] = _mean(rs, f"{key}{suffix}")
            out["detectors"][name][kind] = summary
    return out
