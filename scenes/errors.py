"""Errors of the scenes: each a :class:`calib.errors.KinectnetError`."""
from calib.errors import KinectnetError


class TargetError(KinectnetError, ValueError):
    """A calibration target that cannot be made as asked (too few squares, a pattern larger than
    its sheet): the message says what was asked and what it needs. A ``ValueError``, as the
    builtin it replaces."""
