"""Simulated grasp trials in Drake, the GPNet protocol.

A free-floating gripper (the station's gripper model, generated from a ``GripperSpec``) starts
at the pre-grasp pose ``approach_distance`` back along the grasp's approach axis, moves in
along it, closes with its force limit, lifts, then shakes. A trial succeeds when the object is
still held between both fingers and lifted at the end.

Frames and conventions: grasps follow graspnetAPI (rotation columns x = approach, y =
closing; the jaws close on the line through t + depth * x), and the station gripper's
fingertips reach ``depth`` past that line, so its ``tcp`` frame (the pad centre) is placed at
``t + (2 depth - pad_length / 2) x`` with the grasp's rotation
(``perception.grasps.gripper_geometry.tcp_poses``, where the label box model puts the
fingers). World W is z up; the support plane has its top at z = 0. SI units throughout.

The gripper is "free floating": its ``gripper_base`` hangs from the world through six joints
(prismatic x, y, z along W, then revolute about the TCP's x, y, z axes, all zero at the
pre-grasp pose) driven by SAP's implicit PD actuators, which track a smooth TCP trajectory.
Gravity is off for the gripper model instance (a perfectly gravity-compensated arm); the
object feels gravity.

Contact (the defaults): each finger pad is a 3 x 3 grid of point contacts whose springs add
up to the pad's rubber (5 MPa, 22 x 37.5 mm, 7 mm thick: 5.9e5 N/m), with the pad's
friction; the object is compliant hydroelastic (10 MPa, as in the station) on a rigid
half-space table; fingers, housing and objects are stiff (1e7 N/m) against the pad points.
``TrialConfig.reference()`` is the slower high-fidelity trial: the station's compliant
hydroelastic pads at a 2 ms step (the station's step when it was chosen; 3 ms now).

Speed: one plant (object, gripper, table) is built per object and reused for every grasp
(the mount's frames are context parameters and the set points a ``TrajectorySource``
trajectory, both reset per trial; a test checks a reused plant gives bit-identical results).
``TrialPhysics.batch_size`` trials can share one plant, each copy ``slot_spacing`` metres from
the others, so nothing in one slot touches another (outcomes as one by one; states agree to
solver tolerance, not bit for bit). Start-pose collisions are found before simulating, with a
signed-distance query in a geometry-only plant, and those trials are not simulated.

Evidence behind the settings (2-core development machine; trials per second of process CPU
time, pinned with ``taskset -c 1``; "the seed-0 set" is the benchmark's 90 force-closure
labels, 30 each on a cuboid, a cylinder and a soda can, sampled with graspnetAPI's box model;
agreement = share of the simulated labels whose outcome equals the reference trial's):

- Reference (hydroelastic pads, 2 ms, close 0.25 s, lift 0.3 s): 2.5 trials/s on the seed-0
  set, 71 successes of 73 simulated (17 started in collision). Hydroelastic pads were chosen
  in the station because one point per pad let a held block slide 3-8 mm.
- Point-contact pads as a grid: 4 x 3 points at 5 ms gave 12.5 trials/s, agreement 0.945;
  3 x 3 the same agreement; 3 x 2 0.890 and 2 x 2 0.644 (edge points miss curved objects and
  26 labels dropped). Reusing the plant per object: 14.0 -> 15.8 trials/s, same outcomes.
- Shorter close (0.25 -> 0.15 s) and lift (0.3 -> 0.2 s; peak acceleration about 1.5 g,
  below the shake's): outcomes unchanged, 17.9 simulated trials/s. 7.5 and 10 ms steps were
  rejected (agreement 0.66 and 0.63: the fingers miss).
- Rigid half-space table instead of a rigid box under the compliant object: 17.9 -> 22.7
  simulated trials/s (the box's contact surface was 16% of a step), agreement 0.959. A
  compliant half space under a rigid object aborts in Drake 1.51
  (mesh_half_space_intersection.cc: "sgn(s_a) != sgn(s_b)"), so it is not offered.
- ``near_rigid_threshold`` 0 instead of Drake's 1: under the near-rigid approximation the
  100 N squeeze let the pad points creep 6.7 mm into a 50 mm wooden block in 0.8 s (final
  opening 36.6 mm; 46.5 mm at 2 ms); with 0 the opening holds at 49.6 mm and the trial
  rate rose to 28.0 simulated trials/s, agreement 0.973 (71 of 73; success agreement 0.986).
- Held out (objects and labels of seed 7, not used for any choice above): agreement 0.955
  (64 of 67; success agreement 0.985), 26.1 simulated trials/s against 3.0 for the reference.
- Batch size: per-trial cost grows with the plant (each contact's Jacobian spans all its
  velocities): 13.96 trials/s at K = 1, 12.55 at 4 and 12.16 at 8 (4 x 3 points, 5 ms), so
  the default is 1.
- Pad friction 0.2, object friction 0.2, 15 N per finger on a 1.04 kg bar: friction
  2 * 0.2 * 15 = 6 N < 10.2 N weight: dropped (a test), as Coulomb's law says.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec
from station.errors import ScenarioError
from station.objects.geometry import (
    ObjectGeometry,
)
from station.poses import pose_matrix_of
from station.trials.closing import check_close_time
from station.trials.config import (
    TrialConfig,
    validate_trial_config,
)
from station.trials.result import TrialOutcome, TrialResult
from station.trials.rig import start_collisions
from station.trials.simulate import BatchOutput, Rigs, SolverFailure
from station.trials.timeline import TrialPlan, trial_plans


def run_grasp_trials(
    geometry: ObjectGeometry,
    X_WO: Any,
    grasps: GraspSet,
    spec: GripperSpec,
    config: TrialConfig | None = None,
    seed: int = 0,
    obstacles: Sequence[tuple[ObjectGeometry, Any]] = (),
) -> TrialResult:
    """Simulate one GPNet-protocol trial per grasp (see the module docstring).

    Args:
      geometry: the object to grasp; X_WO its pose in W (4x4 or RigidTransform), resting on
        the support plane z = 0 when ``config.physics.support_plane``.
      grasps: grasps in frame ``world`` (graspnetAPI convention).
      spec: the gripper.
      config: trial parameters; default ``TrialConfig()``.
      seed: recorded for reproducibility; the trial itself is deterministic (no sampling),
        so the same inputs give the same result whatever the seed.
      obstacles: other objects of the scene, welded in place at their poses in W.
    Returns: a ``TrialResult`` in grasp order.
    """
    c = validate_trial_config(TrialConfig() if config is None else config)
    if len(grasps):
        check_close_time(spec, c, grasps.widths)
    if grasps.frame != "world":
        raise ScenarioError(
            f"run_grasp_trials needs grasps in frame 'world', got {grasps.frame!r}; use "
            "GraspSet.transformed(X_WF, 'world')"
        )
    if not isinstance(seed, (int, np.integer)):
        raise ScenarioError(f"seed must be an integer, got {seed!r}")
    X = pose_matrix_of(X_WO, "X_WO")
    obs = [(g, pose_matrix_of(Xo, f"obstacle {j} pose")) for j, (g, Xo) in enumerate(obstacles)]
    plans = trial_plans(grasps, spec, c)
    n = len(plans)
    outcomes = np.full(n, TrialOutcome.START_IN_COLLISION, dtype=np.int8)
    final_w = np.full(n, np.nan)
    grasp_w = np.full(n, np.nan)
    lift = np.full(n, np.nan)
    collide = start_collisions(geometry, X, obs, spec, plans, c)
    todo = np.flatnonzero(~collide)
    rigs = Rigs(geometry, X, obs, spec, c)
    for start in range(0, len(todo), c.physics.batch_size):
        idx = todo[start : start + c.physics.batch_size]
        out = _run_robust(rigs, [plans[i] for i in idx])
        outcomes[idx], final_w[idx], grasp_w[idx], lift[idx] = (
            out.outcomes,
            out.final_widths,
            out.grasp_widths,
            out.object_lift,
        )
    return TrialResult(
        outcomes, outcomes == TrialOutcome.SUCCESS, final_w, grasp_w, lift, c, int(seed)
    )


def _run_robust(rigs: Rigs, plans: Sequence[TrialPlan]) -> BatchOutput:
    """A batch; if the solver fails, each trial alone (a failing one is UNSTABLE)."""
    try:
        return rigs.run(plans)
    except SolverFailure:
        if len(plans) == 1:
            nan = np.array([np.nan])
            return BatchOutput(np.array([TrialOutcome.UNSTABLE], np.int8), nan, nan, nan)
    parts = [_run_robust(rigs, [p]) for p in plans]
    return BatchOutput(
        *(
            np.concatenate([getattr(p, f.name) for p in parts])
            for f in dataclasses.fields(BatchOutput)
        )
    )
