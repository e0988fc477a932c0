"""The trajectory executor: a Drake ``LeafSystem`` that plays a queue of timed arm segments
and gripper commands.

Ports (n = number of arm joints, 6 for the UR5e):

- input ``arm_measured_state`` (2n: q rad, then v rad/s): optional, for monitoring only
  (:meth:`TrajectoryExecutor.tracking_error`); no output depends on it, so it can be wired
  in feedback with the station without an algebraic loop.
- input ``command`` (abstract :class:`ExecutorCommand`): optional; a supervisor system can
  append / replace / cancel through it (see below).
- output ``arm_desired_state`` (2n: q rad, then v rad/s).
- output ``arm_desired_acceleration`` (n: rad/s^2): the plan's acceleration, the feed-forward
  reference for an inverse-dynamics controller (the station's ``arm.desired_acceleration``).
- output ``gripper_command`` (1: desired opening width, m).
- output ``progress`` (2: [index of the active item in the current plan, fraction of it
  done in [0, 1]]); when the plan is finished, [number of items in the plan, 1].
- output ``done`` (1: 1.0 when the plan is finished, else 0.0).

The plan is a sequence of items: arm segments (:class:`JointTrajectory`, or a
:class:`TimingResult` whose trajectory is taken) and :class:`GripperCommand` values. Items
run back to back; an item appended while the executor is idle starts at the moment it is
appended. A gripper command sets the width output when it becomes active and then holds
the arm still for its dwell time. When the plan is finished the executor holds the last
desired position at zero velocity and the last width.

Context and caching model: the whole plan lives in one abstract state of the executor's
context as an immutable value, and every output is a pure function of that state and the
context time (the outputs declare exactly those prerequisites, so Drake's caches stay
valid). There are two safe ways to change the plan while a simulation runs:

1. Between ``Simulator.AdvanceTo`` calls, call :meth:`TrajectoryExecutor.append`,
   :meth:`~TrajectoryExecutor.replace` or :meth:`~TrajectoryExecutor.cancel` with the
   executor's own mutable context (``executor.GetMyMutableContextFromRoot(root_context)``);
   they replace the abstract state, which Drake notices and invalidates dependents.
2. Inside a diagram, connect a supervisor's abstract output to the ``command`` port. A
   per-step unrestricted-update event applies each command whose ``seq`` is larger than the
   last applied one, at the start of the next simulator step (time = that step's start; a
   diagram with no continuous state may take one step per ``AdvanceTo``, so pass
   ``command_period`` for a fixed latency). A command the executor rejects (bad items)
   raises :class:`ExecutorError` out of ``Simulator.AdvanceTo`` with the reason.

Plan new segments from where the arm will be: ``plan_end_position(context)`` for an append,
``desired_state(context)[:n]`` for a replace. A replace or cancel while the arm moves keeps
positions and velocities continuous: the velocity difference dv (n,) between the old
command and the new plan's start fades out over a blend of T = 4 max|dv_i| / a_blend seconds
(``blend_acceleration`` a_blend, rad/s^2), added to the new plan as
e(s) = dv s (1 - s/T)^2 (e(0) = 0, e'(0) = dv, e(T) = e'(T) = 0; acceleration at most
a_blend at its start). During the blend the command leaves the new plan's path by at most
4 |dv| T / 27 rad per joint (:attr:`ExecutorStatus.blend_deviation` gives the bound while it
runs). Item indices in ``progress`` count from the last replace/cancel/reset.

Never mutate a plan object in place: they are shared between context clones.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    EventStatus,
    LeafSystem,
    State,
    ValueProducer,
)

from planning.system_lifetime import weak_callback
from planning.timing import JointTrajectory, TimingResult
from planning.timing.errors import ExecutorError

#: Default tolerance for an arm segment's start to match where the arm will be, rad (inf-norm).
DEFAULT_POSITION_TOL = 1e-4
#: Default largest acceleration of a replace/cancel velocity blend, rad/s^2 (the default
#: joint acceleration limit of the time parameterization).
DEFAULT_BLEND_ACCELERATION = 5.0


@dataclass(frozen=True)
class GripperCommand:
    """Command the gripper to ``width`` (m, >= 0), then hold the arm still ``dwell`` s (>= 0)."""

    width: float
    dwell: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.width) and self.width >= 0.0):
            raise ExecutorError(f"gripper width must be finite and >= 0 m, got {self.width}")
        if not (math.isfinite(self.dwell) and self.dwell >= 0.0):
            raise ExecutorError(f"gripper dwell must be finite and >= 0 s, got {self.dwell}")


PlanItem = JointTrajectory | GripperCommand


class CommandKind(enum.Enum):
    """What an :class:`ExecutorCommand` does to the plan."""

    APPEND = "append"
    REPLACE = "replace"
    CANCEL = "cancel"


@dataclass(frozen=True)
class ExecutorCommand:
    """A plan change sent through the ``command`` input port.

    ``seq`` must increase for every new command; a value not larger than the last applied
    ``seq`` is ignored (so a held command is applied once). The default value (seq -1) is a
    no-op.
    """

    kind: CommandKind = CommandKind.APPEND
    items: tuple = ()
    seq: int = -1

    def __deepcopy__(self, memo: dict) -> ExecutorCommand:
        return self  # immutable


@dataclass(frozen=True)
class ExecutorStatus:
    """What the executor commands at one instant.

    Attributes:
        q: (n,) desired joint positions, rad.
        v: (n,) desired joint velocities, rad/s.
        width: desired gripper opening, m.
        index: index of the active item in the current plan (len(plan) when finished).
        fraction: fraction of the active item done, in [0, 1] (1 when finished).
        done: whether the plan is finished.
        a: (n,) desired joint accelerations, rad/s^2.
        blend_deviation: while a replace/cancel blend runs, the bound on how far (rad, any
            joint) the command leaves the new plan's path; 0 otherwise.
    """

    q: NDArray[np.float64]
    v: NDArray[np.float64]
    width: float
    index: int
    fraction: float
    done: bool
    a: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    blend_deviation: float = 0.0


@dataclass(frozen=True)
class _Blend:
    """A velocity blend added to the plan from t0 for T s: e(s) = dv s (1 - s/T)^2."""

    dv: NDArray[np.float64]
    t0: float
    T: float

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        s = t - self.t0
        if not (0.0 <= s < self.T):
            return None
        u = s / self.T
        e = self.dv * s * (1.0 - u) ** 2
        de = self.dv * (1.0 - u) * (1.0 - 3.0 * u)
        dde = self.dv * (6.0 * u - 4.0) / self.T
        return e, de, dde

    @property
    def deviation(self) -> float:
        return float(4.0 * np.max(np.abs(self.dv)) * self.T / 27.0)


@dataclass(frozen=True)
class _Plan:
    """Immutable plan state. items[anchor_index] starts at anchor_time, the rest back to back;
    before it the arm holds hold_q and the gripper hold_width."""

    items: tuple = ()
    anchor_index: int = 0
    anchor_time: float = 0.0
    hold_q: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))
    hold_width: float = 0.0
    last_seq: int = -1
    blend: _Blend | None = None

    def __deepcopy__(self, memo: dict) -> _Plan:
        return self  # immutable: shared between context clones


def _evaluate_items(plan: _Plan, t: float) -> ExecutorStatus:
    cursor = plan.anchor_time
    q = plan.hold_q
    width = plan.hold_width
    zeros = np.zeros_like(q)
    for i in range(plan.anchor_index, len(plan.items)):
        item = plan.items[i]
        if isinstance(item, GripperCommand):
            width = item.width
            if t < cursor + item.dwell:
                frac = (t - cursor) / item.dwell
                return ExecutorStatus(q.copy(), zeros, width, i, max(0.0, frac), False, zeros)
            cursor += item.dwell
        else:
            d = item.duration
            if t < cursor + d:
                tau = max(0.0, t - cursor)
                q, v, a = item.state_at(tau)
                return ExecutorStatus(q, v, width, i, tau / d, False, a)
            q = item.end_position
            cursor += d
    return ExecutorStatus(q.copy(), zeros, width, len(plan.items), 1.0, True, zeros)


def _evaluate(plan: _Plan, t: float) -> ExecutorStatus:
    s = _evaluate_items(plan, t)
    b = plan.blend.at(t) if plan.blend is not None else None
    if b is None:
        return s
    e, de, dde = b
    return ExecutorStatus(
        s.q + e, s.v + de, s.width, s.index, s.fraction, s.done, s.a + dde, plan.blend.deviation
    )


class TrajectoryExecutor(LeafSystem):
    """Plays a queue of timed arm segments and gripper commands (see the module docstring).

    Args:
        num_joints: number of arm joints n (6 for the UR5e).
        initial_q: (n,) position held before any plan, rad (default zeros).
        initial_width: gripper width commanded before any plan, m (default 0).
        max_width: optional largest valid gripper width, m; wider commands are rejected.
        position_tol: largest allowed jump (rad, inf-norm) between where an arm segment starts
            and where the arm will be when it starts.
        blend_acceleration: largest acceleration (rad/s^2, > 0) of the blend that keeps the
            velocity continuous across a replace or cancel (see the module docstring).
        command_period: None (default) applies ``command`` port values at the start of
            every simulator step; a period (s, > 0) applies them in a periodic event instead,
            so they take effect at the next multiple of the period whatever the step size.
    """

    __slots__ = ()  # see planning.system_lifetime: lets a deleted diagram be freed

    def __init__(
        self,
        num_joints: int = 6,
        initial_q: ArrayLike | None = None,
        initial_width: float = 0.0,
        *,
        max_width: float | None = None,
        position_tol: float = DEFAULT_POSITION_TOL,
        command_period: float | None = None,
        blend_acceleration: float = DEFAULT_BLEND_ACCELERATION,
    ) -> None:
        super().__init__()
        if not (isinstance(num_joints, int) and num_joints >= 1):
            raise ExecutorError(f"num_joints must be an integer >= 1, got {num_joints!r}")
        if not (position_tol >= 0.0):
            raise ExecutorError(f"position_tol must be >= 0 rad, got {position_tol}")
        if max_width is not None and not (max_width > 0.0 and math.isfinite(max_width)):
            raise ExecutorError(f"max_width must be finite and > 0 m, got {max_width}")
        if not (blend_acceleration > 0.0 and math.isfinite(blend_acceleration)):
            raise ExecutorError(
                f"blend_acceleration must be finite and > 0 rad/s^2, got {blend_acceleration}"
            )
        self._blend_acc = float(blend_acceleration)
        self._n = num_joints
        self._tol = float(position_tol)
        self._max_width = max_width
        q0 = self._check_q(np.zeros(num_joints) if initial_q is None else initial_q, "initial_q")
        self._check_width(GripperCommand(float(initial_width)))
        self._plan_index = self.DeclareAbstractState(
            AbstractValue.Make(_Plan(hold_q=q0, hold_width=float(initial_width)))
        )
        n = num_joints
        self._measured = self.DeclareVectorInputPort("arm_measured_state", 2 * n)
        self._command = self.DeclareAbstractInputPort(
            "command", AbstractValue.Make(ExecutorCommand())
        )
        prereqs = {self.time_ticket(), self.abstract_state_ticket(self._plan_index)}
        # One evaluation of the plan per context time, shared by every output port.
        status_cache = self.DeclareCacheEntry(
            "status",
            ValueProducer(
                allocate=AbstractValue.Make(_evaluate(_Plan(hold_q=q0), 0.0)).Clone,
                calc=weak_callback(self._calc_status),
            ),
            prerequisites_of_calc=prereqs,
        )
        # (its index, not the entry: a kept CacheEntry would keep this system alive)
        self._status_index = status_cache.cache_index()
        prereqs = {status_cache.ticket()}
        del status_cache
        self.DeclareVectorOutputPort(
            "arm_desired_state",
            2 * n,
            weak_callback(self._calc_desired),
            prerequisites_of_calc=prereqs,
        )
        self.DeclareVectorOutputPort(
            "arm_desired_acceleration",
            n,
            weak_callback(self._calc_acceleration),
            prerequisites_of_calc=prereqs,
        )
        self.DeclareVectorOutputPort(
            "gripper_command", 1, weak_callback(self._calc_gripper), prerequisites_of_calc=prereqs
        )
        self.DeclareVectorOutputPort(
            "progress", 2, weak_callback(self._calc_progress), prerequisites_of_calc=prereqs
        )
        self.DeclareVectorOutputPort(
            "done", 1, weak_callback(self._calc_done), prerequisites_of_calc=prereqs
        )
        if command_period is None:
            self.DeclarePerStepUnrestrictedUpdateEvent(self._apply_port_command)
        elif command_period > 0.0 and math.isfinite(command_period):
            self.DeclarePeriodicUnrestrictedUpdateEvent(
                command_period, 0.0, self._apply_port_command
            )
        else:
            raise ExecutorError(f"command_period must be None or > 0 s, got {command_period}")

    # ----------------------------------------------------------------------------- helpers
    @property
    def num_joints(self) -> int:
        """Number of arm joints n."""
        return self._n

    def _check_q(self, q: ArrayLike, name: str) -> NDArray[np.float64]:
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self._n,) or not np.all(np.isfinite(arr)):
            raise ExecutorError(f"{name} must be finite with shape ({self._n},), got {arr.shape}")
        return arr.copy()

    def _check_width(self, cmd: GripperCommand) -> None:
        if self._max_width is not None and cmd.width > self._max_width:
            raise ExecutorError(
                f"gripper width {cmd.width} m is wider than max_width {self._max_width} m"
            )

    def _normalize(self, items: Iterable, q_start: NDArray[np.float64]) -> tuple:
        """Validate items; arm segments must start where the arm will be (within tol)."""
        if isinstance(items, JointTrajectory | GripperCommand | TimingResult):
            items = (items,)
        out = []
        q = q_start
        for k, item in enumerate(items):
            if isinstance(item, TimingResult):
                item = item.trajectory
            if isinstance(item, GripperCommand):
                self._check_width(item)
            elif isinstance(item, JointTrajectory):
                if item.num_joints != self._n:
                    raise ExecutorError(
                        f"item {k}: trajectory has {item.num_joints} joints, "
                        f"the executor drives {self._n}"
                    )
                gap = float(np.max(np.abs(item.start_position - q)))
                if gap > self._tol:
                    raise ExecutorError(
                        f"item {k}: arm segment starts {gap:.3g} rad away from where the arm "
                        f"will be when it starts ({np.round(q, 6).tolist()}); plan from "
                        f"that position (desired_state()[:n] for replace), tol "
                        f"{self._tol:g} rad"
                    )
                q = item.end_position
            else:
                raise ExecutorError(
                    f"item {k}: expected JointTrajectory, TimingResult or GripperCommand, "
                    f"got {type(item).__name__}"
                )
            out.append(item)
        return tuple(out)

    @staticmethod
    def _last_q(plan: _Plan) -> NDArray[np.float64]:
        for item in reversed(plan.items[plan.anchor_index :]):
            if isinstance(item, JointTrajectory):
                return item.end_position
        return plan.hold_q

    def _plan(self, context: Context) -> _Plan:
        return context.get_abstract_state(self._plan_index).get_value()

    def _blend_into(self, status: ExecutorStatus, new: _Plan, t: float) -> _Plan:
        """``new`` with a blend from the old command's velocity to the new plan's start."""
        dv = status.v - _evaluate_items(new, t).v
        peak = float(np.max(np.abs(dv)))
        if peak == 0.0:
            return new
        return dataclasses.replace(new, blend=_Blend(dv, t, 4.0 * peak / self._blend_acc))

    def _new_plan(self, plan: _Plan, kind: CommandKind, items: Iterable, t: float) -> _Plan:
        status = _evaluate(plan, t)
        if kind is CommandKind.CANCEL:
            return self._blend_into(
                status, _Plan((), 0, t, status.q, status.width, plan.last_seq), t
            )
        if kind is CommandKind.REPLACE:
            new = self._normalize(items, status.q)
            return self._blend_into(
                status, _Plan(new, 0, t, status.q, status.width, plan.last_seq), t
            )
        if status.done:
            # Appended items start from the plan's end; a blend still running stays on top.
            base = _evaluate_items(plan, t)
            new = self._normalize(items, base.q)
            return _Plan(
                plan.items + new, len(plan.items), t, base.q, base.width, plan.last_seq, plan.blend
            )
        new = self._normalize(items, self._last_q(plan))
        return dataclasses.replace(plan, items=plan.items + new)

    def _set(self, context: Context, plan: _Plan) -> None:
        if not isinstance(context, Context):
            raise ExecutorError("expected the executor's Context")
        try:
            self.ValidateContext(context)
        except RuntimeError as exc:
            raise ExecutorError(
                "pass the executor's own context: executor.GetMyMutableContextFromRoot(root)"
            ) from exc
        context.SetAbstractState(self._plan_index, plan)

    # ---------------------------------------------------------------------------- public API
    def append(self, context: Context, items: Iterable | PlanItem | TimingResult) -> None:
        """Add items to the end of the plan (they start now if the executor is idle).

        ``context`` is the executor's own mutable context. Raises ExecutorError for bad
        items, e.g. an arm segment that does not start where the arm will be.
        """
        self._set(
            context,
            self._new_plan(self._plan(context), CommandKind.APPEND, items, context.get_time()),
        )

    def replace(self, context: Context, items: Iterable | PlanItem | TimingResult) -> None:
        """Drop the rest of the plan and start ``items`` now, from the current desired state.

        The first arm segment must start at ``desired_state(context)[:n]``; positions and
        velocities stay continuous (a moving arm blends into the new plan: module docstring).
        """
        self._set(
            context,
            self._new_plan(self._plan(context), CommandKind.REPLACE, items, context.get_time()),
        )

    def cancel(self, context: Context) -> None:
        """Drop the plan and hold the current desired position, keep the width (a moving arm
        blends to rest: module docstring)."""
        self._set(
            context, self._new_plan(self._plan(context), CommandKind.CANCEL, (), context.get_time())
        )

    def reset(self, context: Context, q: ArrayLike, width: float | None = None) -> None:
        """Empty the plan and hold ``q`` (n,) rad (and ``width`` m if given) from now on."""
        plan = self._plan(context)
        w = plan.hold_width if width is None else float(width)
        self._check_width(GripperCommand(w))
        self._set(
            context,
            _Plan((), 0, context.get_time(), self._check_q(q, "q"), w, plan.last_seq),
        )

    def status(self, context: Context) -> ExecutorStatus:
        """What the executor commands at the context's time (its arrays are read-only)."""
        return self.get_cache_entry(self._status_index).Eval(context)

    def _calc_status(self, context: Context, out: AbstractValue) -> None:
        s = _evaluate(self._plan(context), context.get_time())
        for arr in (s.q, s.v, s.a):
            arr.flags.writeable = False
        out.set_value(s)

    def desired_state(self, context: Context) -> NDArray[np.float64]:
        """(2n,) desired [q rad, v rad/s] at the context's time."""
        s = self.status(context)
        return np.concatenate([s.q, s.v])

    def plan_end_position(self, context: Context) -> NDArray[np.float64]:
        """(n,) rad: where the arm will be when the current plan is finished (plan from here
        to append)."""
        return self._last_q(self._plan(context)).copy()

    def is_done(self, context: Context) -> bool:
        """Whether the plan is finished at the context's time."""
        return self.status(context).done

    def tracking_error(self, context: Context) -> NDArray[np.float64]:
        """(2n,) measured minus desired [q, v]; needs ``arm_measured_state`` connected."""
        port = self.get_input_port(self._measured.get_index())
        if not port.HasValue(context):
            raise ExecutorError("tracking_error needs the arm_measured_state input connected")
        return port.Eval(context) - self.desired_state(context)

    # ------------------------------------------------------------------------------ calcs
    def _calc_desired(self, context: Context, out: BasicVector) -> None:
        s = self.status(context)
        out.SetFromVector(np.concatenate([s.q, s.v]))

    def _calc_acceleration(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(self.status(context).a)

    def _calc_gripper(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector([self.status(context).width])

    def _calc_progress(self, context: Context, out: BasicVector) -> None:
        s = self.status(context)
        out.SetFromVector([float(s.index), s.fraction])

    def _calc_done(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector([1.0 if self.status(context).done else 0.0])

    def _apply_port_command(self, context: Context, state: State) -> EventStatus:
        port = self.get_input_port(self._command.get_index())
        if not port.HasValue(context):
            return EventStatus.DidNothing()
        cmd = port.Eval(context)
        if not isinstance(cmd, ExecutorCommand):
            raise ExecutorError(f"command port expects ExecutorCommand, got {type(cmd).__name__}")
        plan = self._plan(context)
        if cmd.seq <= plan.last_seq:
            return EventStatus.DidNothing()
        try:
            new = self._new_plan(plan, cmd.kind, cmd.items, context.get_time())
        except ExecutorError as exc:
            # Raised through Simulator.AdvanceTo. (EventStatus.Failed keeps a raw pointer to
            # the system, which crashed the interpreter at exit in pydrake 1.51.)
            raise ExecutorError(f"command seq {cmd.seq} rejected: {exc}") from exc
        new = dataclasses.replace(new, last_seq=cmd.seq)
        state.get_mutable_abstract_state(self._plan_index).set_value(new)
        return EventStatus.Succeeded()
