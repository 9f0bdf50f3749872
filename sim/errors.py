"""Errors of the simulator."""
from calib.errors import KinectnetError


class NothingInViewError(KinectnetError):
    """A sensor's camera sees no object of the scene at all (wrong pose, empty scene)."""
