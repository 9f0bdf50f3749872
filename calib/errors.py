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


class CalibrationFileError(RigFileError):
    """A calibration file (Kinect calibration YAML, ROS camera_info YAML, OpenCV FileStorage) is
    missing or malformed: the message names the file, the key and what was expected vs found.
    A :class:`RigFileError`, so one ``except RigFileError`` catches every bad input file."""


class OutputError(KinectnetError, OSError):
    """An output folder or file cannot be written."""


class BoardNotFoundError(KinectnetError):
    """The calibration board was not found in an image that needed it."""


class NotEnoughViewsError(KinectnetError):
    """Too few usable views to calibrate: the message names the camera and the counts."""


class ImageSetError(KinectnetError, ValueError):
    """Images that cannot be used together: mixed sizes, IR and RGB sets that do not pair up."""


class ImageInputError(KinectnetError, ValueError):
    """An image or array handed to calibration code has the wrong shape, type or values for the
    sensor model it goes with (e.g. raw depth that is not 11-bit integers, an RGB image whose
    size is not the colour camera's): the message says what was expected and what was found."""


class NetworkGraphError(KinectnetError):
    """The board placements do not connect the sensors into one network."""


class PoseNotFoundError(KinectnetError):
    """A board's pose could not be solved from its corners (PnP failed): names the sensor, the
    placement and the camera."""


class PlacementError(KinectnetError):
    """No board placement meets what was asked (both sensors of a pair seeing it whole, a sheet
    above the floor, the board found): names the pair or sensor and how many draws were tried.
    Between two sensors, it means the pair shares no overlap."""


class ArgumentError(KinectnetError, ValueError):
    """An argument outside the values a function takes (an option not among its choices, a count
    below 1, a name that cannot be a file name): the message names the argument, what it takes
    and what was found. A ``ValueError``, as the builtin it replaces."""


class ArgumentTypeError(KinectnetError, TypeError):
    """An argument of the wrong type (a camera model where a Kinect model is needed, text where
    bytes are): the message names the argument, the type expected and the type found. A
    ``TypeError``, as the builtin it replaces."""


class SettingError(KinectnetError, ValueError):
    """An environment variable of ours (``KINECTNET_THREADS``, ``KINECTNET_DRJIT_TARGET``,
    ``KINECTNET_VARIANT``) whose value is not what it takes: the message names the variable, the
    form expected and the value found."""
