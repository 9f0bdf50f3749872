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


class DuplicateSerialError(DeviceError):
    """Two or more attached Kinects report the same serial, so a serial cannot choose one.

    Build it with :meth:`naming`, which says where each of them is on USB and what to do.
    """

    @classmethod
    def naming(cls, serial: str, where, context: str = "") -> "DuplicateSerialError":
        """The error for ``serial``, reported by the devices ``where`` (objects with ``bus``
        and ``address``, e.g. :class:`hardware.device.DeviceInfo`); ``context`` goes first
        (e.g. "rig 'R': sensor K2").

        The advice depends on why: an all-zero serial is a model 1473 / Kinect for Windows whose
        audio device (the serial it is known by) was not read; any other is two units that
        really share one (a refurbished or cloned unit), which only unplugging one resolves.
        """
        n = len(where)
        count = {2: "two", 3: "three"}.get(n, str(n))
        places = ", ".join(f"bus {w.bus} address {w.address}" for w in where)
        if serial and set(serial) == {"0"}:     # hardware.protocol.ZERO_SERIAL (errors import nothing of hardware's)
            advice = ("their cameras report the all-zero serial of a model 1473 / Kinect for Windows, and the "
                      "serial they are known by, their audio device's (045E:02AD, 02BE on a Kinect for Windows), "
                      "could not be read: check that `lsusb` lists an audio device beside each camera and that "
                      "your user may open it (a udev rule for 02ad / 02be), then replug them")
        else:
            advice = ("kinectnet chooses a Kinect by its serial, so it cannot tell these apart: unplug all but "
                      "one of them (use the others in another rig, or on another computer)")
        head = f"{context}: " if context else ""
        return cls(f"{head}{count} attached Kinects report serial {serial} ({places}): {advice}")


class DeviceDisconnected(DeviceError):
    """The device went away (unplugged) while in use."""


class StreamError(DeviceError, ValueError):
    """A stream was used wrongly: unknown, not running, or not allowed with another."""


class FrameTimeout(DeviceError, TimeoutError):
    """No whole frame arrived in time."""


class ProtocolError(DeviceError):
    """The device answered outside the protocol (bad magic, wrong tag, a NAK)."""


class PackingError(KinectnetError, ValueError):
    """Packed Kinect pixel data (11-bit depth, 10-bit IR), the packet slots of a transfer, or an
    array to pack is not what the format needs: the message says what was expected (byte count,
    shape, dtype, value range) and what was found."""


class RecordingError(KinectnetError, ValueError):
    """A recording folder (fakenect layout plus kinectnet's extras), or a frame given to its
    writer, is not what the format says: the message names the file (and line of INDEX.txt),
    what was expected and what was found."""
