"""Exception types raised by the perception package."""


class PerceptionError(Exception):
    """Base class of every error the perception package raises."""


class InvalidGripperSpecError(PerceptionError, ValueError):
    """A gripper parameter set is inconsistent; the message says which field and what is valid."""
