"""Exception types of time parameterization and trajectory execution."""

from __future__ import annotations

from planning.errors import PlanningError


class TimingError(PlanningError):
    """Base class of every error raised by time parameterization and the executor."""


class TimingInputError(TimingError, ValueError):
    """An argument of a time-parameterization call is malformed (shape, NaN, limits)."""


class ExecutorError(TimingError):
    """A request to the trajectory executor cannot be carried out (bad item, bad context)."""
