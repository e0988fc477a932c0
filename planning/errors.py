"""Exception types raised by the planning package.

Solver outcomes (an IK pose out of reach, no branch passing the selection filters) are
results with a reason enum, not exceptions; exceptions are for calls that cannot be
answered at all, such as arrays of the wrong shape or non-finite values.
"""


class PlanningError(Exception):
    """Base class of every error the planning package raises."""


class InvalidInputError(PlanningError, ValueError):
    """An argument has the wrong shape, type or value; the message says which and what is valid."""
