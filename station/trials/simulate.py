"""Simulating a batch of trials on the rig: the mount follows each grasp's timeline, and the
outcome of each trial is read from the fingers, the object and the contacts."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import (
    MultibodyPlant,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource

from perception.grasps.gripper import GripperSpec
from station.objects.geometry import (
    ObjectGeometry,
)
from station.trials.config import (
    TrialConfig,
)
from station.trials.result import TrialOutcome
from station.trials.rig import RigScene, build_scene, no_half_space_warning
from station.trials.timeline import TrialPlan, mount_trajectory

# --------------------------------------------------------------------------- simulation


@dataclasses.dataclass
class BatchOutput:
    outcomes: np.ndarray
    final_widths: np.ndarray
    grasp_widths: np.ndarray
    object_lift: np.ndarray


def _touching(plant: MultibodyPlant, pctx, scene: RigScene) -> np.ndarray:
    """(K, 2) whether the left / right finger of each slot touches that slot's object."""
    results = plant.get_contact_results_output_port().Eval(pctx)
    pairs: set[tuple[int, int]] = set()
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        a, b = int(info.bodyA_index()), int(info.bodyB_index())
        pairs.add((min(a, b), max(a, b)))
    for i in range(results.num_hydroelastic_contacts()):
        surface = results.hydroelastic_contact_info(i).contact_surface()
        a, b = scene.body_of_geometry[surface.id_M()], scene.body_of_geometry[surface.id_N()]
        pairs.add((min(a, b), max(a, b)))
    out = np.zeros((len(scene.slots), 2), dtype=bool)
    for k, s in enumerate(scene.slots):
        o = int(s.object_body.index())
        for j, f in enumerate((s.left, s.right)):
            fi = int(f.index())
            out[k, j] = (min(o, fi), max(o, fi)) in pairs
    return out


class SolverFailure(Exception):
    """The discrete solver failed (for example SAP did not converge)."""


def _advance(sim: Simulator, t: float) -> None:
    try:
        sim.AdvanceTo(t)
    except RuntimeError as e:
        raise SolverFailure(str(e)) from e


class _Rig:
    """One batch plant for ``num_slots`` trials of one object, reused for every batch.

    The diagram (plant, scene graph, one ``TrajectorySource`` per slot) is built once; each
    batch resets the context to its defaults, then sets the trial's mount frames (context
    parameters), set-point trajectories and open fingers. Reusing it took the rate from 14.0
    to 15.8 trials/s (4 x 3 pad points, 5 ms; module notes), with the same outcomes.
    """

    def __init__(
        self,
        geometry: ObjectGeometry,
        X_WO: np.ndarray,
        obstacles: Sequence[tuple[ObjectGeometry, np.ndarray]],
        spec: GripperSpec,
        num_slots: int,
        config: TrialConfig,
    ):
        with no_half_space_warning():  # building warns; see the function
            c = config
            builder = DiagramBuilder()
            self.scene = build_scene(builder, geometry, X_WO, obstacles, spec, num_slots, c)
            self.plant = self.scene.builder_plant
            self.config = c
            self.close_speed = c.close_speed_for(spec)
            idle = TrialPlan(np.eye(4), np.zeros(3), spec.clamp_width(spec.max_opening))
            for slot in self.scene.slots:
                traj = mount_trajectory(idle, c, self.close_speed, slot.order)
                slot.source = builder.AddSystem(TrajectorySource(traj, output_derivative_order=1))
                builder.Connect(
                    slot.source.get_output_port(),
                    self.plant.get_desired_state_input_port(slot.gripper),
                )
            self.diagram = builder.Build()
            self.simulator = Simulator(self.diagram)
            self.context = self.simulator.get_mutable_context()
            self.plant_context = self.plant.GetMyMutableContextFromRoot(self.context)

    def reset(self, plans: Sequence[TrialPlan]) -> None:
        """Default state and parameters, then each slot's trial (len(plans) == slots)."""
        self.diagram.SetDefaultContext(self.context)
        self.context.SetTime(0.0)
        pctx = self.plant_context
        for slot, plan, offset in zip(self.scene.slots, plans, self.scene.offsets, strict=True):
            slot.mount_origin.SetPoseInParentFrame(pctx, RigidTransform(plan.p_WT_start + offset))
            slot.mount_axes.SetPoseInParentFrame(
                pctx, RigidTransform(RotationMatrix(plan.X_WT_grasp[:3, :3]), np.zeros(3))
            )
            slot.source.UpdateTrajectory(
                mount_trajectory(plan, self.config, self.close_speed, slot.order)
            )
            slot.left_joint.set_translation(pctx, 0.5 * plan.open_width)
            slot.right_joint.set_translation(pctx, 0.5 * plan.open_width)

    def run(self, plans: Sequence[TrialPlan]) -> BatchOutput:
        """Simulate ``plans`` side by side; raises SolverFailure if the solver fails."""
        c, scene, plant, pctx = self.config, self.scene, self.plant, self.plant_context
        self.reset(plans)
        z0 = np.array([s.object_body.EvalPoseInWorld(pctx).translation()[2] for s in scene.slots])
        self.simulator.Initialize()

        def widths() -> np.ndarray:
            return np.array(
                [
                    s.left_joint.get_translation(pctx) + s.right_joint.get_translation(pctx)
                    for s in scene.slots
                ]
            )

        def unstable() -> np.ndarray:
            bad = np.zeros(len(scene.slots), dtype=bool)
            for k, s in enumerate(scene.slots):
                for b in s.bodies:
                    V = b.EvalSpatialVelocityInWorld(pctx)
                    x = b.EvalPoseInWorld(pctx).translation()
                    speed = np.linalg.norm(V.translational())
                    if (
                        not (np.all(np.isfinite(x)) and np.isfinite(speed))
                        or speed > c.criteria.max_speed
                    ):
                        bad[k] = True
                        break
            return bad

        _advance(self.simulator, c.protocol.lift_start)
        grasp_w = widths()
        held_at_lift = _touching(plant, pctx, scene).all(axis=1) & (grasp_w > c.criteria.min_width)
        bad = unstable()
        _advance(self.simulator, c.protocol.duration)
        bad |= unstable()
        final_w = widths()
        z1 = np.array([s.object_body.EvalPoseInWorld(pctx).translation()[2] for s in scene.slots])
        lift = z1 - z0
        held_at_end = (
            _touching(plant, pctx, scene).all(axis=1)
            & (final_w > c.criteria.min_width)
            & (lift >= c.criteria.lift_fraction * c.protocol.lift_height)
        )
        outcomes = np.where(
            held_at_end,
            TrialOutcome.SUCCESS,
            np.where(held_at_lift, TrialOutcome.DROPPED, TrialOutcome.MISSED),
        ).astype(np.int8)
        outcomes[bad] = TrialOutcome.UNSTABLE
        return BatchOutput(outcomes, final_w, grasp_w, lift)


class Rigs:
    """Rigs of one object by slot count, built on first use."""

    def __init__(self, geometry, X_WO, obstacles, spec, config):
        self._args = (geometry, X_WO, obstacles, spec)
        self._config = config
        self._rigs: dict[int, _Rig] = {}

    def run(self, plans: Sequence[TrialPlan]) -> BatchOutput:
        n = len(plans)
        if n not in self._rigs:
            self._rigs[n] = _Rig(*self._args, n, self._config)
        return self._rigs[n].run(plans)
