"""One exception family for the whole package.

Every error a user can cause (a bad file, an impossible pose, an invalid parameter)
is a :class:`PercussionGymError`. Subclasses also derive from ``ValueError`` so that
generic code that catches ``ValueError`` keeps working.
"""

from __future__ import annotations


class PercussionGymError(Exception):
    """Base class of every error raised on purpose by percussion_gym."""


class DemonstrationError(PercussionGymError, ValueError):
    """A recording or demonstration is malformed: the message names the file, the
    line/column or sample index, and what was expected."""


class SyncError(DemonstrationError):
    """Streams cannot be put on one timeline (no overlap, bad clock offsets...)."""


class TrajectoryError(PercussionGymError, ValueError):
    """A trajectory model was given data or parameters it cannot use."""


class UnreachablePoseError(PercussionGymError, ValueError):
    """The robot cannot reach some poses of the trajectory."""


class KinematicsError(PercussionGymError, ValueError):
    """Bad input to the kinematics (shape, NaN, not a rigid transform, bad limits)."""


class AudioError(PercussionGymError, ValueError):
    """Invalid audio parameters or input."""
