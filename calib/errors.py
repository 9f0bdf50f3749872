"""kinectnet's exception types.

Every message says what was expected, what was found, and where (which file and key, which
sensor, which image, which pair). All derive from :class:`KinectnetError`, so a caller (the
command line) can catch ours apart from programming errors.
"""


class KinectnetError(Exception):
    """Base of every error kinectnet raises on purpose."""


class ModelError(KinectnetError, ValueError):
    """A sensor model (camera, Kinect, rig) was given impossible or inconsistent values."""


class RigFileError(KinectnetError, ValueError):
    """A rig or calibration file is malformed: the message names the file, the key path and
    what was expected there."""


class OutputError(KinectnetError, OSError):
    """An output folder or file cannot be written."""
