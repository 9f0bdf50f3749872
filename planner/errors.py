"""Errors of the planner."""
from calib.errors import KinectnetError


class LayoutError(KinectnetError):
    """A layout that cannot be analysed or searched: a sensor inside the vehicle, no sensors, no
    surface, constraints that contradict each other."""


class SchedulerError(KinectnetError):
    """The Dask scheduler cannot be reached or started."""


class PlacementsFileError(KinectnetError):
    """A placements file (``plan.json``'s ``board_placements``) that cannot be used: names the file
    and the key."""
