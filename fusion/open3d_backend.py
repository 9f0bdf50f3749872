"""The one place that imports Open3D.

Open3D's Linux wheel links against ``libusb-1.0.so.0`` (for its RealSense support), which a
bare machine does not have: ``import open3d`` then fails with "libusb-1.0.so.0: cannot open
shared object file". The ``libusb-package`` wheel ships that library (PyUSB uses it too). Loading
it first with ``RTLD_GLOBAL`` puts its symbols and its soname in the process, so the dynamic
linker resolves Open3D's dependency from it without any system package or LD_LIBRARY_PATH.

Use ``from fusion.open3d_backend import open3d; o3d = open3d()`` everywhere; never
``import open3d`` directly.
"""
from __future__ import annotations

import ctypes
import sys

from fusion.errors import Open3DUnavailableError

__all__ = ["Open3DUnavailableError", "load_libusb", "open3d"]

_MODULE = None
_LIBUSB = None


def load_libusb() -> str | None:
    """Load the libusb shared library of the ``libusb-package`` wheel into the process, once.

    Returns
    -------
    str or None
        The library's path, or None when ``libusb-package`` is not installed or ships no
        library for this platform (then a system libusb, if any, has to do).

    Raises
    ------
    Open3DUnavailableError
        If the shipped library exists but cannot be loaded.
    """
    global _LIBUSB
    if _LIBUSB is not None:
        return _LIBUSB
    try:
        import libusb_package
    except ImportError:
        return None
    path = libusb_package.get_library_path()
    if path is None:
        return None
    try:
        ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
    except OSError as e:
        raise Open3DUnavailableError(f"cannot load libusb from the libusb-package wheel at {path}: {e}") from e
    _LIBUSB = str(path)
    return _LIBUSB


def open3d():
    """The ``open3d`` module, imported once after libusb is loaded.

    Raises
    ------
    Open3DUnavailableError
        If Open3D is not installed or fails to import; the message carries the reason (for a
        missing shared library: which one).
    """
    global _MODULE
    if _MODULE is not None:
        return _MODULE
    libusb = load_libusb() if sys.platform.startswith("linux") else None
    try:
        import open3d as o3d
    except ImportError as e:
        hint = ("" if libusb else "; libusb-package is not installed or ships no library here, "
                "and Open3D's wheel needs libusb-1.0.so.0")
        raise Open3DUnavailableError(f"cannot import Open3D: {e}{hint}") from e
    _MODULE = o3d
    return o3d
