"""The closed loop's state and the track's predictions (``TrackSupervisor``'s, pure
functions of the state): the phases, the outcomes, the tracked grasp, where the object and
a grasp are predicted at a time, and whether a new grasp is the tracked one re-measured."""

from __future__ import annotations

import dataclasses
import enum

import numpy as np

from station.pipeline.servo import rotation_error

#: The track extrapolates the object at most this long past its last measurement [s]
#: (three frame periods at 5 Hz: the latency, a frame between and one lost).
EXTRAPOLATION_LIMIT = 0.6


class TrackPhase(enum.Enum):
    IDLE = 0
    TRACK = 1
    APPROACH = 2
    CLOSE = 3
    LIFT = 4
    DONE = 5


class TrackOutcome(enum.Enum):
    """A closed-loop trial's outcome; every value but ``SUCCESS`` is a failure reason."""

    SUCCESS = "success"
    NO_GRASP = "no grasp"
    NOT_REACHED = "not reached in time"
    MISSED = "missed"
    SLIPPED = "slipped in lift"
    SIMULATION_ERROR = "simulation error"


@dataclasses.dataclass(frozen=True)
class Tracked:
    """The grasp being tracked: its TCP pose (4, 4) in W at the frame's time ``t_frame``,
    its score, and ``offset`` (3,): its position less the perceived object's centroid in
    that frame (None when the frame showed no object), so it moves with the object."""

    X_WT: np.ndarray
    score: float
    t_frame: float
    offset: np.ndarray | None = None

    @property
    def approach(self) -> np.ndarray:
        return self.X_WT[:3, 0]


@dataclasses.dataclass(frozen=True)
class TrackState:
    """The supervisor's state (immutable: replaced, never mutated)."""

    phase: TrackPhase = TrackPhase.IDLE
    t_start: float = 0.0
    t_phase: float = 0.0
    tracked: Tracked | None = None
    pending: Tracked | None = None
    anchor: Tracked | None = None
    velocity: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    centroids: tuple[tuple[float, np.ndarray], ...] = ()
    pending_centroid: tuple[float, np.ndarray] | None = None
    point_counts: tuple[tuple[int], ...] = ()
    template: np.ndarray | None = None  # (M, 3) object points less their centroid (W)
    obj: tuple[float, np.ndarray] | None = None  # the fitted object position (t, p in W)
    frames: int = 0
    next_frame: float = 0.0
    frames_with_grasp: int = 0
    detect_ms: tuple[float, ...] = ()
    streak: int = 0
    width_cmd: float = 0.1
    open_width: float = 0.1  # the gripper's opening while tracking [m]
    widths: tuple[tuple[float, float], ...] = ()  # (t, opening) readings of this close
    closes: int = 0  # closes so far (a failed one is retried, TrackConfig.retries)
    detect_time: float = 0.0  # simulated seconds spent detecting (TRACK, APPROACH) [s]
    t_seen: float = 0.0  # the time of the last frame that showed the object [s]
    release_requested: bool = False
    keep_off: bool = False  # the object is in the servo's collision look-ahead now
    lift_from: np.ndarray | None = None
    object_z_at_close: float = 0.0
    outcome: TrackOutcome | None = None
    message: str = ""
    t_grasp: float | None = None
    max_v_ratio: float = 0.0
    max_a_ratio: float = 0.0

    def __deepcopy__(self, memo: dict) -> TrackState:
        return self  # immutable


def object_at(s: TrackState, t: float) -> np.ndarray | None:
    """The object's centroid (3,) in W at time ``t``: its latest fitted position moved with
    the estimated velocity for at most ``EXTRAPOLATION_LIMIT`` (frames that show no object
    do not let the prediction run off); None before the track has one."""
    if s.obj is None:
        return None
    t_obj, p_obj = s.obj
    return p_obj + s.velocity * min(t - t_obj, EXTRAPOLATION_LIMIT)


def predicted(s: TrackState, tr: Tracked, t: float) -> np.ndarray:
    """Where the grasp ``tr`` is at time ``t`` (4, 4): with the object (``object_at``) and
    the grasp's offset from it; without an offset, extrapolated from its own frame (for at
    most ``EXTRAPOLATION_LIMIT``)."""
    X = tr.X_WT.copy()
    if tr.offset is not None and s.obj is not None:
        X[:3, 3] = object_at(s, t) + tr.offset
    else:
        X[:3, 3] += s.velocity * min(t - tr.t_frame, EXTRAPOLATION_LIMIT)
    return X


def near_remeasure(new: Tracked, old: Tracked, s: TrackState) -> bool:
    """Whether ``new`` is ``old`` re-measured: within 3 cm of where ``old`` is predicted at
    ``new``'s frame and within 0.35 rad of its orientation."""
    X_old = predicted(s, old, new.t_frame)
    d = float(np.linalg.norm(new.X_WT[:3, 3] - X_old[:3, 3]))
    return (
        d < 0.03 and float(np.linalg.norm(rotation_error(new.X_WT[:3, :3], X_old[:3, :3]))) < 0.35
    )
