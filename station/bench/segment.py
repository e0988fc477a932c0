"""``pickstation bench segment``: how well the perceived scene's clusters are objects.

Each seeded scene (the scenario's clutter dropped and settled, ``BENCH_SEEDS``: seeds that no
segmentation setting was chosen on; they were chosen on seeds 300-323) is captured by the
pipeline's camera with the robot filtered out, made into the pipeline's cloud
(``scene_cloud_config``) and clustered by every method in ``CLUSTER_METHODS`` (the
pipeline keeps both: DBSCAN clusters and convex segments, ``PerceivedScene``). Each point
gets the object whose pixel it projects to (the ground-truth object ids). Per object with
at least ``MIN_OBJECT_POINTS`` points, its main segment (the one holding most of its points)
is *whole* when it holds more than ``WHOLE`` of the object's points and *clean* when more
than ``CLEAN`` of its own points are the object's; an object is *good* when both. A merged
segment (two touching objects) fails clean, a split one fails whole.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

#: Scene seeds of the benchmark (sixteen, held out from the segmentation's development).
BENCH_SEEDS = tuple(range(400, 416))
#: Objects with fewer visible points are not scored.
MIN_OBJECT_POINTS = 20
WHOLE = 0.8
CLEAN = 0.9


def object_scores(truth: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """(M, 2) (whole share, clean share) of each object in ``truth`` (N,) (object index
    per point, -1 none) with at least ``MIN_OBJECT_POINTS`` points, by ``labels`` (N,)
    (segment per point, -1 noise): the share of the object in its main segment, and the
    share of that segment that is the object. An object all noise scores (0, 0)."""
    out = []
    for obj in np.unique(truth[truth >= 0]):
        mine = truth == obj
        if mine.sum() < MIN_OBJECT_POINTS:
            continue
        own = labels[mine & (labels >= 0)]
        if len(own) == 0:
            out.append((0.0, 0.0))
            continue
        seg = labels == np.bincount(own).argmax()
        both = float(np.sum(seg & mine))
        out.append((both / mine.sum(), both / seg.sum()))
    return np.asarray(out, float).reshape(-1, 2)


def _capture(scenario, seed: int):
    from pydrake.systems.analysis import Simulator

    from station.clutter import place_clutter, settle
    from station.pipeline.capture import capture
    from station.pipeline.config import PipelineConfig
    from station.pipeline.diagram import make_pick_diagram

    sc = dataclasses.replace(scenario, random_seed=seed)
    pd = make_pick_diagram(sc, PipelineConfig(detector="antipodal"))
    sim = Simulator(pd.diagram)
    root = sim.get_mutable_context()
    place_clutter(pd.station, root, np.random.default_rng(seed))
    sim.Initialize()
    settle(pd.station, sim)
    return capture(pd.station, root)


def bench_segment(
    scenario, *, scenes: int | None = None, quick: bool = False, log: Callable = lambda m: None
) -> dict:
    """Score every cluster method on ``scenes`` seeded scenes (default 16; ``quick``: 1);
    returns the JSON-ready report (totals per method, every scene's line)."""
    from perception.cloud import CLUSTER_METHODS, prepare_cloud, project_points
    from station.detection import detection_workspace
    from station.pipeline.selection import scene_cloud_config

    n = 1 if quick else (scenes or len(BENCH_SEEDS))
    seeds = [BENCH_SEEDS[0] + k for k in range(n)]
    base = scene_cloud_config(detection_workspace(scenario))
    scores: dict[str, list[np.ndarray]] = {m: [] for m in CLUSTER_METHODS}
    ms: dict[str, list[float]] = {m: [] for m in CLUSTER_METHODS}
    per_scene = []
    for i, seed in enumerate(seeds):
        cap = _capture(scenario, seed)
        frame = cap.frame
        line: dict = {"seed": seed}
        for method in CLUSTER_METHODS:
            cfg = dataclasses.replace(base, cluster_method=method)
            t0 = time.perf_counter()
            cloud = prepare_cloud(frame, cfg)
            ms[method].append(1e3 * (time.perf_counter() - t0))
            px = project_points(cloud.points, frame.K)
            h, w = cap.object_ids.shape
            ok = (px[:, 0] >= 0) & (px[:, 0] < h) & (px[:, 1] >= 0) & (px[:, 1] < w)
            truth = np.full(len(px), -1)
            truth[ok] = cap.object_ids[px[ok, 0], px[ok, 1]]
            s = object_scores(truth, cloud.clusters)
            scores[method].append(s)
            good = (s[:, 0] > WHOLE) & (s[:, 1] > CLEAN)
            line[method] = {
                "objects": len(s),
                "good": int(good.sum()),
                "segments": int(len(np.unique(cloud.clusters[cloud.clusters >= 0]))),
            }
        per_scene.append(line)
        log(
            f"scene {i + 1}/{n} (seed {seed}): good objects "
            + ", ".join(f"{m} {line[m]['good']}/{line[m]['objects']}" for m in CLUSTER_METHODS)
        )
    totals = {}
    for method in CLUSTER_METHODS:
        s = np.concatenate(scores[method]) if scores[method] else np.zeros((0, 2))
        good = (s[:, 0] > WHOLE) & (s[:, 1] > CLEAN)
        totals[method] = {
            "objects": len(s),
            "good_rate": float(good.mean()) if len(s) else 0.0,
            "whole_rate": float((s[:, 0] > WHOLE).mean()) if len(s) else 0.0,
            "clean_rate": float((s[:, 1] > CLEAN).mean()) if len(s) else 0.0,
            "median_cloud_ms": float(np.median(ms[method])) if ms[method] else 0.0,
        }
    return {
        "scenes": seeds,
        "thresholds": {"whole": WHOLE, "clean": CLEAN, "min_object_points": MIN_OBJECT_POINTS},
        # the pick pipeline's perceived scene: clusters for the obstacles left out around a
        # grasp and the selector's objects, segments for the held object and the give-up
        "pipeline_uses": {"clusters": "dbscan", "segments": "convex"},
        "methods": totals,
        "per_scene": per_scene,
    }
