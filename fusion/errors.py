"""fusion's exception types (all :class:`calib.errors.KinectnetError`, so the command line
catches them apart from programming errors). Each message says what was expected, what was
found, and which sensor or pair."""
from __future__ import annotations

from calib.errors import KinectnetError

__all__ = ["FusionInputError", "EmptyCloudError", "MeasurementError", "Open3DUnavailableError"]


class FusionInputError(KinectnetError, ValueError):
    """Frames and rig that do not go together: a frame for a sensor the rig does not have, a
    sensor without a usable pose, a frame that is not (raw depth, RGB)."""


class EmptyCloudError(KinectnetError, ValueError):
    """No point to work with: no depth in any frame, or nothing left after a selection."""


class MeasurementError(KinectnetError, ValueError):
    """The vehicle cannot be measured from the cloud: no floor plane, no vehicle points above
    it, no tyres found; the message says which step and what it found."""


class Open3DUnavailableError(KinectnetError, ImportError):
    """Open3D (or the libusb it needs) cannot be loaded (:mod:`fusion.open3d_backend`)."""
