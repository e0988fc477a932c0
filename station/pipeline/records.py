"""What an episode records: each attempt's outcome with its reason, the chosen grasp and the
stage timings, and the episode's totals."""

from __future__ import annotations

import dataclasses
import enum
from typing import Any

import numpy as np


class Outcome(enum.Enum):
    """An attempt's outcome; every value but ``SUCCESS`` is a failure reason."""

    SUCCESS = "success"
    NO_GRASP = "no grasp"
    NO_IK = "no IK"
    NO_PATH = "no path"
    TIMING_FAILED = "timing failed"
    COLLISION = "collision during execution"
    MISSED = "missed"
    SLIPPED_LIFT = "slipped in lift"
    SLIPPED_TRANSPORT = "slipped in transport"
    DROPPED_OUTSIDE = "dropped outside the bin"
    SIMULATION_ERROR = "simulation error"


#: Stages timed per attempt [ms of wall time], in order.
STAGES = ("capture", "detect", "select", "plan", "parameterize", "execute")


@dataclasses.dataclass
class AttemptRecord:
    """One attempt: its number, outcome, a message for a person, the grasp tried (graspnetAPI
    row in W, or None), the object it lifted (station object name, or None), the objects
    knocked off the table during it, wall-time per stage [ms], simulated time [s], the
    largest joint tracking error of its pick motion [rad], the source of its grasps
    (``grasps_from``: the detector's name, or its fallback's) and the gripper's reading as
    the lift began (``grip_at_lift``: [width m, force N], None when no lift ran)."""

    attempt: int
    outcome: Outcome
    message: str = ""
    grasp_W: list[float] | None = None
    lifted: str | None = None
    knocked_off: list[str] = dataclasses.field(default_factory=list)
    stage_ms: dict[str, float] = dataclasses.field(default_factory=dict)
    sim_time: float = 0.0
    max_tracking_error: float = 0.0
    grasps_from: str = ""
    grip_at_lift: list[float] | None = None

    @property
    def success(self) -> bool:
        return self.outcome is Outcome.SUCCESS

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["outcome"] = self.outcome.value
        d["success"] = self.success
        return d


@dataclasses.dataclass
class EpisodeResult:
    """A clutter-clearance episode: its attempts, why it ended, whether the table was
    cleared (every object that was on the table at the start is in the bin), the objects
    left on the table and in the bin, and the wall and simulated time."""

    seed: int
    attempts: list[AttemptRecord]
    ended: str
    cleared: bool
    objects: int
    in_bin: list[str]
    on_table: list[str]
    wall_s: float
    sim_time: float
    detector: str = ""

    @property
    def successes(self) -> int:
        return sum(a.success for a in self.attempts)

    @property
    def attempt_success_rate(self) -> float | None:
        return self.successes / len(self.attempts) if self.attempts else None

    def failures(self) -> dict[str, int]:
        """Failure reason -> count."""
        out: dict[str, int] = {}
        for a in self.attempts:
            if not a.success:
                out[a.outcome.value] = out.get(a.outcome.value, 0) + 1
        return out

    def to_json(self) -> dict[str, Any]:
        return {
            "seed": self.seed,
            "detector": self.detector,
            "ended": self.ended,
            "cleared": self.cleared,
            "objects": self.objects,
            "in_bin": self.in_bin,
            "on_table": self.on_table,
            "attempts": [a.to_json() for a in self.attempts],
            "attempt_success_rate": self.attempt_success_rate,
            "failures": self.failures(),
            "wall_s": self.wall_s,
            "sim_time": self.sim_time,
        }


def summarize(episodes: list[EpisodeResult]) -> dict[str, Any]:
    """Totals over episodes: ``attempt_success_rate``, ``completion_rate``, ``attempts``,
    ``scenes``, ``stage_ms`` (median per stage over attempts that ran it),
    ``wall_s_per_attempt``, ``sim_s_per_attempt`` and ``wall_s_per_sim_s`` (how fast the
    machine ran the episodes: wall seconds over simulated seconds, all episodes together), the
    failure counts and ``grasps_from`` (attempts per source of
    their grasps, with their successes: a detector and its fallback)."""
    attempts = [a for e in episodes for a in e.attempts]
    sources: dict[str, dict[str, int]] = {}
    for a in attempts:
        row = sources.setdefault(a.grasps_from or "?", {"attempts": 0, "successes": 0})
        row["attempts"] += 1
        row["successes"] += int(a.success)
    stage_ms = {}
    for s in STAGES:
        v = [a.stage_ms[s] for a in attempts if s in a.stage_ms]
        stage_ms[s] = float(np.median(v)) if v else None
    failures: dict[str, int] = {}
    for e in episodes:
        for k, n in e.failures().items():
            failures[k] = failures.get(k, 0) + n
    wall = sum(e.wall_s for e in episodes)
    sim = sum(e.sim_time for e in episodes)
    return {
        "scenes": len(episodes),
        "attempts": len(attempts),
        "attempt_success_rate": (
            sum(a.success for a in attempts) / len(attempts) if attempts else None
        ),
        "completion_rate": (sum(e.cleared for e in episodes) / len(episodes) if episodes else None),
        "stage_ms": stage_ms,
        "wall_s_per_attempt": wall / len(attempts) if attempts else None,
        "sim_s_per_attempt": sim / len(attempts) if attempts else None,
        "wall_s_per_sim_s": wall / sim if sim > 0 else None,
        "failures": failures,
        "grasps_from": sources,
    }
