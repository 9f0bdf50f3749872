"""Errors of the hardware layer: capture folders, devices, streams, the USB protocol."""
from calib.errors import KinectnetError


class CaptureFolderError(KinectnetError, ValueError):
    """A capture folder (or a frame given to its writer) is not what the format says: the
    message names the file or frame, what was expected and what was found."""


class DeviceError(KinectnetError):
    """A device could not be used: the message says which device, what went wrong and what to do."""


class NoDeviceError(DeviceError):
    """No Kinect where one was expected (none attached, or none with the serial asked for)."""


class DevicePermissionError(DeviceError, PermissionError):
    """The operating system does not let us open the device (udev rules on Linux)."""


class DeviceBusyError(DeviceError):
    """Another program holds the device's interface."""


class DeviceDisconnected(DeviceError):
    """The device went away (unplugged) while in use."""


class StreamError(DeviceError, ValueError):
    """A stream was used wrongly: unknown, not running, or not allowed with another."""


class FrameTimeout(DeviceError, TimeoutError):
    """No whole frame arrived in time."""


class ProtocolError(DeviceError):
    """The device answered outside the protocol (bad magic, wrong tag, a NAK)."""


class PackingError(KinectnetError, ValueError):
    """Packed Kinect pixel data (11-bit depth, 10-bit IR) or an array to pack is not what the
    format needs: the message says what was expected (byte count, shape, dtype, value range)
    and what was found."""


class RecordingError(KinectnetError, ValueError):
    """A recording folder (fakenect layout plus kinectnet's extras), or a frame given to its
    writer, is not what the format says: the message names the file (and line of INDEX.txt),
    what was expected and what was found."""
