"""Exception types of time parameterization and trajectory execution.

These live apart from ``planning/errors.py`` for now; they will be unified later.
"""

from __future__ import annotations


class TimingError(Exception):
    """Base class of every error raised by time parameterization and the executor."""


class TimingInputError(TimingError, ValueError):
    """An argument of a time-parameterization call is malformed (shape, NaN, limits)."""


class ExecutorError(TimingError):
    """A request to the trajectory executor cannot be carried out (bad item, bad context)."""
