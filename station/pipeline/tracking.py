"""Closed-loop grasping of a moving object (the RNGNet paper's Algorithm 1): a supervisor
``LeafSystem`` that tracks the best grasp at the perception rate and drives the servo.

Phases (:class:`TrackPhase`):

- ``TRACK``: every ``perception_period`` it captures a frame (the robot filtered out),
  detects, moves the grasps to W and takes the best reachable one (:func:`choose_grasp`);
  the result is used one period later (the simulated perception latency = the period) and
  extrapolated with the object's velocity: the slope of a line through the object's last
  ``velocity_window`` centroids. A frame where the gripper hides much of the object (fewer
  points than ``min_visible`` of the recent median) gives instead its visible points
  registered to those of the last full view (``occlusion_registration``: translation-only
  ICP from the track's prediction, :func:`register_translation`), since the centroid of
  what is left in view moves with what the gripper hides. The servo target is the grasp's
  pre-grasp (``pregrasp_distance`` back along the approach); one on another side of the
  object is reached round it (``transit_turn``, :func:`around_object`), and the servo's
  collision look-ahead, which knows the cell, also gets the object as last seen (its hull
  grown by ``object_margin``): an arm swinging to a new pre-grasp knocked the object in the
  hand's compliant grip, or pinned it to the table. When the TCP is within
  ``min_distance`` (and ``min_angle``) of it for a grasp tracked over two frames, and the
  gripper is open: ``APPROACH``.
- ``APPROACH``: the target slides from the pre-grasp to the grasp at ``approach_speed``,
  moving with the estimated velocity; perception goes on (the velocity keeps updating) but
  only a re-measurement of the tracked grasp (within 3 cm and 0.35 rad of its prediction)
  replaces it, so the approach does not jump to another grasp.
- ``CLOSE``: the gripper closes for ``close_time`` while the servo keeps moving with the
  object (with ``track_while_closing`` frames go on, the object's track only); then, once
  the gripper reads a hold whose opening has settled (:func:`close_verdict`), the
  supervisor asks the mover to let go (``release_requested``; a handover hand releases, a
  belt has nothing to release, and with ``hands_over`` false any hold read at
  ``close_time`` lifts). A close that failed (the fingers met, or the opening never
  settled within ``settle_time``) opens the gripper and goes back to ``TRACK`` (the
  servo backs off to the pre-grasp; the next approach waits for the gripper to be open
  and the grasp to be seen twice again), ``retries`` times; the last one lifts anyway
  and is judged.
- ``LIFT``: the target rises ``lift_height`` straight up; after ``lift_time`` the outcome
  is judged from the gripper (width, force) and the object's rise.
- ``DONE``: with a :class:`TrackOutcome` and a message.

Inputs: the camera's ``color_image``, ``depth_image``, ``label_image``, ``X_WC``;
``arm_measured_state`` (12); ``gripper_width`` (1), ``gripper_force`` (1); ``body_poses``.
Outputs: ``servo_target`` (abstract ``ServoTarget``), ``gripper_command`` (1: width m).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, EventStatus, LeafSystem

from perception.detectors import Detector
from perception.frames import RgbdFrame
from perception.grasps.gripper import GripperSpec
from planning import ArmCollisionChecker, UR5eArm
from planning.collision import CollisionSetupError
from planning.system_lifetime import weak_callback
from station.pipeline.capture import declare_camera_inputs, filtered, frame_from_inputs
from station.pipeline.hold import gripper_holds
from station.pipeline.servo import ServoTarget, rotation_error
from station.pipeline.sources import grasps_in_world
from station.pipeline.track_state import (
    Tracked,
    TrackOutcome,
    TrackPhase,
    TrackState,
    near_remeasure,
    object_at,
    predicted,
)
from station.pipeline.track_targets import (
    SETTLE_WINDOW,
    AfterClose,
    TrackConfig,
    after_close,
    around_object,
    choose_grasp,
    grown_template,
    object_fit,
    register_translation,
)

#: At most about this many points of a full view make the object's template.
TEMPLATE_POINTS = 3000
#: An approach starts only with the gripper open to at least this share of its opening.
OPEN_SHARE = 0.95
#: At most about this many template points make the object's hull in the look-ahead.
KEEP_OFF_POINTS = 300
#: Within this of its pre-grasp the TCP is left to the servo's look-ahead of the cell [m].
KEEP_OFF_NEAR = 0.05


class TrackSupervisor(LeafSystem):
    """Algorithm 1 as a state machine (module docstring)."""

    __slots__ = ()  # see planning.system_lifetime

    def __init__(
        self,
        detector: Detector,
        arm: UR5eArm,
        gripper: GripperSpec,
        config: TrackConfig,
        *,
        K: np.ndarray,
        camera: str,
        robot_labels: set[int],
        carried_body_index: int,
        workspace: list[float],
        checker: ArmCollisionChecker | None = None,
        v_max: np.ndarray | None = None,
        a_max: np.ndarray | None = None,
        control_period: float = 0.02,
        hands_over: bool = True,
        look_q: np.ndarray | None = None,
    ) -> None:
        super().__init__()
        self.detector = detector
        self.arm = arm
        self.gripper = gripper
        self.config = config
        self.K = np.asarray(K, float)
        self.camera = camera
        self.robot_labels = set(robot_labels)
        self.carried = int(carried_body_index)
        self.workspace = list(workspace)
        self.checker = checker
        self.v_max = np.ones(6) if v_max is None else np.asarray(v_max, float)
        self.a_max = np.ones(6) if a_max is None else np.asarray(a_max, float)
        self.hands_over = bool(hands_over)
        # where the arm goes while the track is lost (TrackConfig.lost_time): the TCP pose
        # (4, 4) of look_q (6,), the start pose from where the camera sees the workspace
        self.X_look = None if look_q is None else arm.fk(np.asarray(look_q, float))
        self._state = self.DeclareAbstractState(AbstractValue.Make(TrackState()))
        declare_camera_inputs(self)
        self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareVectorInputPort("arm_measured_state", 12)
        self.DeclareVectorInputPort("arm_desired_state", 12)
        self.DeclareVectorInputPort("arm_desired_acceleration", 6)
        self.DeclareVectorInputPort("gripper_width", 1)
        self.DeclareVectorInputPort("gripper_force", 1)
        ticket = {self.abstract_state_ticket(self._state), self.time_ticket()}
        self.DeclareAbstractOutputPort(
            "servo_target",
            lambda: AbstractValue.Make(ServoTarget()),
            weak_callback(self._calc_target),
            ticket,
        )
        self.DeclareVectorOutputPort(
            "gripper_command", 1, weak_callback(self._calc_gripper), ticket
        )
        # One event: two unrestricted updates of one system at the same time would each
        # write the state from the same old value (the second would undo the first).
        self._control_period = float(control_period)
        self.DeclarePeriodicUnrestrictedUpdateEvent(control_period, 0.0, self._update)

    # ------------------------------------------------------------------ public handles
    def state(self, context: Context) -> TrackState:
        return context.get_abstract_state(self._state).get_value()

    def start(self, context: Context, open_width: float) -> None:
        """Begin tracking now (the supervisor's own mutable context)."""
        t = context.get_time()
        self._set(
            context,
            TrackState(
                TrackPhase.TRACK,
                t,
                t,
                width_cmd=float(open_width),
                open_width=float(open_width),
                next_frame=t,
                t_seen=t,
            ),  # fmt: skip
        )

    def finished(self, context: Context) -> bool:
        return self.state(context).phase is TrackPhase.DONE

    def stop(self, context: Context, outcome: TrackOutcome, message: str) -> None:
        s = self.state(context)
        self._set(context, dataclasses.replace(s, phase=TrackPhase.DONE, outcome=outcome,
                                               message=message))  # fmt: skip

    def _set(self, context: Context, s: TrackState) -> None:
        context.get_mutable_abstract_state(self._state).set_value(s)

    # ------------------------------------------------------------------ helpers
    def _vec(self, context: Context, name: str) -> np.ndarray:
        return np.asarray(self.GetInputPort(name).Eval(context), float)

    def _object_position(self, context: Context) -> np.ndarray:
        poses = self.GetInputPort("body_poses").Eval(context)
        return np.asarray(poses[self.carried].translation(), float)

    def _tool(self, context: Context) -> np.ndarray:
        return self.arm.fk(self._vec(context, "arm_measured_state")[:6])

    def _frame(self, context: Context) -> RgbdFrame:
        return frame_from_inputs(self, context, self.K, self.camera)

    def _object_points(self, frame: RgbdFrame) -> np.ndarray | None:
        """The perceived points (N, 3) in W inside the workspace and over the surface; None
        with fewer than 30."""
        p, _ = frame.points_W()
        x0, x1, y0, y1, z0, z1 = self.workspace
        m = (p[:, 0] > x0) & (p[:, 0] < x1) & (p[:, 1] > y0) & (p[:, 1] < y1)
        m &= (p[:, 2] > max(z0, 0.01)) & (p[:, 2] < z1)
        return p[m] if np.count_nonzero(m) >= 30 else None

    def _hidden_centroid(self, s: TrackState, points: np.ndarray, t: float) -> np.ndarray | None:
        """The object's centroid at ``t`` from a frame where the gripper hides part of it:
        its visible ``points`` registered to the template of the last full view
        (:func:`register_translation`) from the track's prediction; None without a template
        or a track, when registration fails or when it lands further than
        ``TrackConfig.max_registration_jump`` from the prediction."""
        guess = object_at(s, t)
        if s.template is None or guess is None:
            return None
        p = register_translation(s.template, points, guess)
        if p is None or np.linalg.norm(p - guess) > self.config.max_registration_jump:
            return None
        return p

    # ------------------------------------------------------------------ events
    def _update(self, context: Context, state) -> EventStatus:
        s = self.state(context)
        if s.phase in (TrackPhase.IDLE, TrackPhase.DONE):
            return EventStatus.DidNothing()
        t = context.get_time()
        perceiving = (TrackPhase.TRACK, TrackPhase.APPROACH) + (
            (TrackPhase.CLOSE,) if self.config.track_while_closing else ()
        )
        framed = s.phase in perceiving and t >= s.next_frame - 1e-9
        if framed:
            s = self._perceive(context, s, t)
        if s.phase in (TrackPhase.TRACK, TrackPhase.APPROACH):
            s = dataclasses.replace(s, detect_time=s.detect_time + self._control_period)
        s = self._control(context, s, t)
        if self.checker is not None and self.config.object_margin > 0:
            if s.phase is TrackPhase.TRACK and framed:
                s = self._keep_off(context, s, t)
            elif s.phase is not TrackPhase.TRACK and s.keep_off:
                self.checker.clear_perceived()
                s = dataclasses.replace(s, keep_off=False)
        state.get_mutable_abstract_state(self._state).set_value(s)
        return EventStatus.Succeeded()

    def _keep_off(self, context: Context, s: TrackState, t: float) -> TrackState:
        """Put the object as last seen into the servo's collision look-ahead (the shared
        checker's perceived shapes): the convex hull of its template at the position
        predicted half a frame period on, grown by ``object_margin``; none without a
        template or a track, nor with the TCP within ``KEEP_OFF_NEAR`` of its pre-grasp
        (the last centimetres to a pre-grasp beside the object, which its grown hull would
        refuse). An arm already in it (the fingers round the object after a failed close,
        or the object carried into the arm) may still move to gain clearance
        (``GraspServo``), not deeper."""
        self.checker.clear_perceived()
        centre = object_at(s, t + 0.5 * self.config.perception_period)
        if s.template is None or centre is None or s.tracked is None:
            return dataclasses.replace(s, keep_off=False)
        gap = self._pregrasp(s, t)[:3, 3] - self._tool(context)[:3, 3]
        if np.linalg.norm(gap) < KEEP_OFF_NEAR:
            return dataclasses.replace(s, keep_off=False)
        P = grown_template(s.template, centre, self.config.object_margin, KEEP_OFF_POINTS)
        try:
            self.checker.set_perceived_hulls([P])
        except CollisionSetupError:  # a view that spans no volume: voxels would be worse
            self.checker.clear_perceived()
            return dataclasses.replace(s, keep_off=False)
        return dataclasses.replace(s, keep_off=True)

    def _perceive(self, context: Context, s: TrackState, t: float) -> TrackState:
        cfg = self.config
        # the detection of the previous frame arrives now (latency = one period)
        # what the previous frame gave arrives now (latency = one period): its object
        # centroid first (the object's track), then its grasp
        history, obj, velocity = s.centroids, s.obj, s.velocity
        if s.pending_centroid is not None:
            history = (*history, s.pending_centroid)[-cfg.velocity_window :]
            fit = object_fit(history, s.velocity)
            if fit is not None:
                obj, velocity = fit
        s = dataclasses.replace(s, centroids=history, obj=obj, velocity=velocity)
        tracked, streak = s.tracked, s.streak
        closing = s.phase is TrackPhase.CLOSE  # the object's track only, no detection
        if s.pending is not None and not closing:
            near = tracked is not None and near_remeasure(s.pending, tracked, s)
            if s.phase is TrackPhase.APPROACH:
                # on the approach only the same grasp, re-measured, is taken: near the
                # tracked one and near where the approach began (no slow drift)
                if near and near_remeasure(s.pending, s.anchor, s):
                    tracked = s.pending
            else:
                streak = streak + 1 if near else 1
                tracked = s.pending
        t0 = time.perf_counter()
        cap = filtered(self._frame(context), self.robot_labels, [])
        choice = None
        if not closing:
            if self.checker is not None and s.keep_off:
                # the grasp's own configuration reaches round the object: checked against
                # the cell only (the look-ahead's object comes back after the choice)
                self.checker.clear_perceived()
                s = dataclasses.replace(s, keep_off=False)
            rng = np.random.default_rng([cfg.seed, s.frames])
            grasps = grasps_in_world(self.detector.detect(cap.frame, rng=rng), cap.frame)
            q_now = self._vec(context, "arm_measured_state")[:6]
            previous = None if tracked is None else predicted(s, tracked, t)
            choice = choose_grasp(
                grasps, self.gripper, self.arm, q_now, self.checker, cfg, previous
            )
        ms = 1e3 * (time.perf_counter() - t0)
        seen = self._object_points(cap.frame)
        c = None
        if seen is not None:
            # a frame where the gripper hides much of the object moves its centroid (fewer
            # points than most of the last ones): such a frame gives the track its visible
            # points registered to the last full view (occlusion_registration), or nothing
            counts = [n for (n,) in s.point_counts]
            if not counts or len(seen) >= cfg.min_visible * float(np.median(counts)):
                c = seen.mean(axis=0)
                keep = seen[:: max(1, len(seen) // TEMPLATE_POINTS)]
                s = dataclasses.replace(
                    s,
                    point_counts=(*s.point_counts, (len(seen),))[-cfg.velocity_window :],
                    template=keep - c,
                )
            elif cfg.occlusion_registration:
                c = self._hidden_centroid(s, seen, t)
        pending = None
        if choice is not None:
            offset = None if c is None else choice[0][:3, 3] - c
            pending = Tracked(choice[0], choice[1], t, offset)
        return dataclasses.replace(
            s,
            tracked=tracked,
            pending=pending,
            pending_centroid=None if c is None else (t, c),
            streak=streak,
            frames=s.frames + (not closing),  # detections (a closing frame has none)
            next_frame=s.next_frame + cfg.perception_period,
            frames_with_grasp=s.frames_with_grasp + (choice is not None),
            t_seen=t if c is not None else s.t_seen,
            detect_ms=s.detect_ms if closing else (*s.detect_ms, ms),
        )

    def _control(self, context: Context, s: TrackState, t: float) -> TrackState:
        cfg = self.config
        v = self._vec(context, "arm_desired_state")[6:]
        a = self._vec(context, "arm_desired_acceleration")
        s = dataclasses.replace(
            s,
            max_v_ratio=max(s.max_v_ratio, float(np.max(np.abs(v) / self.v_max))),
            max_a_ratio=max(s.max_a_ratio, float(np.max(np.abs(a) / self.a_max))),
        )
        new = s
        if t - s.t_start > cfg.max_time and s.phase in (TrackPhase.TRACK, TrackPhase.APPROACH):
            if s.frames_with_grasp == 0:
                outcome, why = TrackOutcome.NO_GRASP, f"no reachable grasp in {s.frames} frames"
            elif s.closes > 0:
                outcome = TrackOutcome.MISSED
                why = f"{s.closes} close(s) held nothing in {cfg.max_time:.0f} s"
            else:
                outcome = TrackOutcome.NOT_REACHED
                why = f"the grasp was not reached in {cfg.max_time:.0f} s ({s.phase.name.lower()})"
            new = dataclasses.replace(s, phase=TrackPhase.DONE, outcome=outcome, message=why)
        elif s.phase is TrackPhase.TRACK and s.tracked is not None and s.streak >= 2:
            goal = self._pregrasp(s, t)
            X = self._tool(context)
            d = float(np.linalg.norm(goal[:3, 3] - X[:3, 3]))
            ang = float(np.linalg.norm(rotation_error(goal[:3, :3], X[:3, :3])))
            is_open = self._vec(context, "gripper_width")[0] >= OPEN_SHARE * s.open_width
            if d < cfg.min_distance and ang < cfg.min_angle and is_open:
                new = dataclasses.replace(s, phase=TrackPhase.APPROACH, t_phase=t, anchor=s.tracked)
        elif s.phase is TrackPhase.APPROACH:
            if self._approach_offset(s, t) <= 0.0:
                goal = self._grasp_pose(s, t)
                X = self._tool(context)
                if np.linalg.norm(goal[:3, 3] - X[:3, 3]) < 0.006 or t - s.t_phase > 3.0:
                    z = float(self._object_position(context)[2])
                    new = dataclasses.replace(
                        s, phase=TrackPhase.CLOSE, t_phase=t, width_cmd=0.0, widths=(),
                        object_z_at_close=z, t_grasp=t - s.t_start, closes=s.closes + 1,
                    )  # fmt: skip
        elif s.phase is TrackPhase.CLOSE:
            new = self._closing(context, s, t)
        elif s.phase is TrackPhase.LIFT and t - s.t_phase >= cfg.lift_time:
            width = self._vec(context, "gripper_width")[0]
            force = self._vec(context, "gripper_force")[0]
            rise = float(self._object_position(context)[2]) - s.object_z_at_close
            held = gripper_holds(width, force, cfg.hold_min_width, cfg.hold_min_force)
            reading = f"{1e3 * width:.1f} mm, {force:.1f} N, object rose {1e3 * rise:.0f} mm"
            if held and rise > 0.5 * cfg.lift_height:
                outcome, why = TrackOutcome.SUCCESS, f"lifted ({reading})"
            elif held:
                outcome, why = TrackOutcome.SLIPPED, f"held but not lifted ({reading})"
            else:
                outcome, why = TrackOutcome.MISSED, f"nothing held ({reading})"
            new = dataclasses.replace(s, phase=TrackPhase.DONE, outcome=outcome, message=why)
        return new

    def _closing(self, context: Context, s: TrackState, t: float) -> TrackState:
        """A step of ``CLOSE``: the opening logged; from ``close_time`` on, a settled hold
        lifts (and asks the hand to let go), a failed close opens and tracks again (or,
        with no retries left, lifts anyway to be judged). Without a hand to let go
        (``hands_over`` false: a belt) any hold the gripper reads at ``close_time`` lifts,
        and the lift judges it (:func:`after_close`)."""
        width = float(self._vec(context, "gripper_width")[0])
        force = float(self._vec(context, "gripper_force")[0])
        keep = t - SETTLE_WINDOW - 2 * self._control_period
        widths = (*(x for x in s.widths if x[0] >= keep), (t, width))
        s = dataclasses.replace(s, widths=widths)
        step = after_close(widths, force, t - s.t_phase, s.closes, self.config, self.hands_over)
        if step is AfterClose.WAIT:
            return s
        if step is AfterClose.RETRY:
            # the hand still holds the object: open, back off to the pre-grasp, track again
            return dataclasses.replace(
                s, phase=TrackPhase.TRACK, t_phase=t, width_cmd=s.open_width, widths=(),
                streak=0, anchor=None,
            )  # fmt: skip
        # the hand lets go only when the gripper holds the object
        return dataclasses.replace(
            s, phase=TrackPhase.LIFT, t_phase=t, lift_from=self._tool(context),
            release_requested=step is AfterClose.LIFT_HELD,
        )  # fmt: skip

    # ------------------------------------------------------------------ targets
    def _grasp_pose(self, s: TrackState, t: float) -> np.ndarray:
        return predicted(s, s.tracked, t)

    def _approach_offset(self, s: TrackState, t: float) -> float:
        if s.phase is TrackPhase.TRACK:
            return self.config.pregrasp_distance
        if s.phase is TrackPhase.APPROACH:
            gone = self.config.approach_speed * (t - s.t_phase)
            return max(0.0, self.config.pregrasp_distance - gone)
        return 0.0

    def _pregrasp(self, s: TrackState, t: float) -> np.ndarray:
        X = self._grasp_pose(s, t)
        X[:3, 3] -= self._approach_offset(s, t) * X[:3, 0]
        return X

    def _calc_target(self, context: Context, out: AbstractValue) -> None:
        s = self.state(context)
        t = context.get_time()
        if s.phase in (TrackPhase.IDLE, TrackPhase.DONE) or (
            s.phase is TrackPhase.TRACK and s.tracked is None
        ):
            out.set_value(ServoTarget())
        elif s.phase is TrackPhase.LIFT:
            X = s.lift_from.copy()
            X[2, 3] += self.config.lift_height
            out.set_value(ServoTarget(X, np.zeros(3), t))
        elif s.phase is TrackPhase.TRACK and self._lost(s, t):
            out.set_value(ServoTarget(self.X_look.copy(), np.zeros(3), t))  # back to look
        else:
            X = self._pregrasp(s, t)
            centre = object_at(s, t)
            if s.phase is TrackPhase.TRACK and self.config.transit_turn > 0 and centre is not None:
                # round the object, not through it, to a pre-grasp on another side
                X = around_object(self._tool(context), X, centre, self.config.transit_turn)
            out.set_value(ServoTarget(X, s.velocity.copy(), t))

    def _lost(self, s: TrackState, t: float) -> bool:
        """Whether the track has gone ``TrackConfig.lost_time`` without a frame that showed
        the object (and the arm has a pose to look from)."""
        lost = self.config.lost_time
        return self.X_look is not None and lost > 0 and t - s.t_seen > lost + 1e-9

    def _calc_gripper(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector([self.state(context).width_cmd])
