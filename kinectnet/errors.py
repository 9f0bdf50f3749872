"""Errors of the front (the end-to-end runs): each a :class:`calib.errors.KinectnetError`."""
from pathlib import Path

from calib.errors import ImageInputError, KinectnetError


class ExperimentError(KinectnetError):
    """The experiment cannot run as asked (names the stage, the sensor or the vehicle)."""


class RecordError(ExperimentError):
    """A stage's file is not the record it should be (a field missing, of the wrong kind): names
    the file and the field (``kinectnet.experiment.records``)."""


class VehicleNotVisibleError(ExperimentError):
    """No sensor of the rig sees the vehicle within its working range."""


class ImageFileError(ImageInputError):
    """An image file that cannot be read or decoded: the message names the file."""


class CalibrationFailedError(KinectnetError):
    """OpenCV's solver gave up on a set of views (degenerate poses, e.g. every view the same):
    the message names the camera or sensor and OpenCV's reason."""


class CaptureAborted(KinectnetError):
    """The operator stopped the capture (the frames before are kept: :class:`CaptureInterrupted`)."""


class CaptureInterrupted(KinectnetError):
    """A capture stopped half-way; the frames before were saved (``path``, ``frames``)."""

    def __init__(self, message: str, path: Path, frames: int):
        super().__init__(message)
        self.path, self.frames = path, frames


class UsageError(KinectnetError):
    """Command-line arguments that do not go together (names the flags and what to give instead)."""


class ScanError(KinectnetError):
    """A scan capture that lacks what is asked of it (no depth), or whose vehicle cannot be measured."""
