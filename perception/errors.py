"""Exception types raised by the perception package."""


class PerceptionError(Exception):
    """Base class of every error the perception package raises."""


class InvalidGripperSpecError(PerceptionError, ValueError):
    """A gripper parameter set is inconsistent; the message says which field and what is valid."""


class InvalidGraspSetError(PerceptionError, ValueError):
    """Grasp arrays have the wrong shape, non-finite values, invalid rotations or widths."""


class FrameMismatchError(PerceptionError, ValueError):
    """Two operands are expressed in different frames; the message names both."""


class InvalidMeshError(PerceptionError, ValueError):
    """A mesh cannot be used for the requested query (empty, degenerate, not watertight)."""


class InvalidParameterError(PerceptionError, ValueError):
    """A numeric parameter or configuration field is out of its valid range."""


class InvalidFrameError(PerceptionError, ValueError):
    """An RGBD frame's images, intrinsics or pose have the wrong shape, type or values."""
