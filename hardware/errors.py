"""Errors of the hardware layer: capture folders, devices, frames."""
from calib.errors import KinectnetError


class CaptureFolderError(KinectnetError, ValueError):
    """A capture folder (or a frame given to its writer) is not what the format says: the
    message names the file or frame, what was expected and what was found."""
