"""The input checks of public entry points: raw depth, images, point arrays.

Each check refuses what its caller cannot use with :class:`calib.errors.ImageInputError` (a
``ValueError``), whose message says what was expected, what was found and, where ``where`` is
given, where (``"sensor 'K1'"``, ``"view 3"``, a file): ``"<where>: expected <what> …, found …"``.
Each returns the array as the caller then uses it.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from calib.errors import ImageInputError
from calib.kinect import RAW_INVALID   # the largest raw value: 11 bits, 2047 = no data

__all__ = ["check_raw_depth", "check_image", "check_points"]


def _head(where: str) -> str:
    return f"{where}: " if where else ""


def _shape_text(shape: Sequence[int | None]) -> str:
    """``(None, 3)`` → ``"(N, 3)"``: each free axis a letter, N first."""
    letters = iter("NMKL")
    return "(" + ", ".join(next(letters) if n is None else str(n) for n in shape) + ")"


def _shape_fits(found: tuple[int, ...], shape: Sequence[int | None]) -> bool:
    return len(found) == len(shape) and all(n is None or n == f for n, f in zip(shape, found))


def check_raw_depth(raw, shape: tuple[int, int] = (480, 640), what: str = "raw depth", where: str = "") -> np.ndarray:
    """Refuse anything but a Kinect raw depth image: 11-bit integers, 2047 = no data.

    Parameters
    ----------
    raw : ndarray, shape ``shape``, integer dtype
        Raw depth (or raw disparity) as the sensor outputs it, values 0..2047. A list, a float
        array (depth in metres or millimetres) or values above 2047 (millimetres from OpenNI)
        are refused.
    shape : (int, int)
        (rows, columns) expected: the depth (IR) camera's (height, width).
    what : str
        What the array is, for the message ("raw depth", "raw disparity").
    where : str
        Where it comes from (a sensor, a view, a file), put first in the message; "" for none.

    Returns
    -------
    ndarray (rows, columns) uint16
        ``raw`` itself where it is uint16, else a uint16 copy (the values are the same).

    Raises
    ------
    ImageInputError
        Not an ndarray, not of integer dtype, not of ``shape``, or values outside 0..2047.
    """
    head = _head(where)
    expected = f"{what} of shape {tuple(shape)}, 11-bit integers (uint16, 2047 = no data)"
    if not isinstance(raw, np.ndarray):
        raise ImageInputError(f"{head}expected {expected}, found {type(raw).__name__}")
    if raw.dtype.kind not in "ui":
        hint = " (depth in metres or millimetres? pass the sensor's raw values)" if raw.dtype.kind == "f" else ""
        raise ImageInputError(f"{head}expected {expected}, found dtype {raw.dtype}{hint}")
    if raw.shape != tuple(shape):
        raise ImageInputError(f"{head}expected {expected}, found shape {raw.shape}")
    if raw.size:
        lo, hi = int(raw.min()), int(raw.max())
        if lo < 0 or hi > RAW_INVALID:
            raise ImageInputError(f"{head}expected {expected}, found values {lo}..{hi}: not 11-bit raw "
                                  f"depth (millimetres from OpenNI?)")
    return raw.astype(np.uint16, copy=False)


def check_image(img, *, shape: tuple[int, int] | None = None, channels: int | None = None, dtype=None,
                what: str = "image", where: str = "") -> np.ndarray:
    """Refuse an image of the wrong size, number of channels or dtype.

    Parameters
    ----------
    img : ndarray (H, W) or (H, W, C)
        The image; a list or a bool array is refused.
    shape : (int, int), optional
        (H, W) expected; None for any size.
    channels : int, optional
        1 for a one-channel image (H, W) (IR, grey, Bayer), C ≥ 2 for (H, W, C) (3: RGB); None
        for either form.
    dtype : numpy dtype or sequence of them, optional
        The dtypes accepted; None for any integer or float dtype.
    what : str
        What the image is, for the message ("an RGB image", "IR image").
    where : str
        Where it comes from (a sensor, a view, a file), put first in the message; "" for none.

    Returns
    -------
    ndarray
        ``img`` itself.

    Raises
    ------
    ImageInputError
        Naming the form expected (e.g. ``(480, 640, 3) uint8``) and the shape or dtype found.
    """
    head = _head(where)
    h, w = ("H", "W") if shape is None else (str(shape[0]), str(shape[1]))
    if channels is None:
        form = f"({h}, {w}) or ({h}, {w}, C)"
    elif channels == 1:
        form = f"({h}, {w})"
    else:
        form = f"({h}, {w}, {channels})"
    dtypes = None if dtype is None else tuple(np.dtype(d) for d in (dtype if isinstance(dtype, (list, tuple))
                                                                     else (dtype,)))
    if dtypes is not None:
        form += " " + " or ".join(str(d) for d in dtypes)
    expected = f"{what} {form}"
    if not isinstance(img, np.ndarray):
        raise ImageInputError(f"{head}expected {expected}, found {type(img).__name__}")
    if dtypes is not None and img.dtype not in dtypes or dtypes is None and img.dtype.kind not in "uif":
        raise ImageInputError(f"{head}expected {expected}, found dtype {img.dtype}")
    if channels is None:
        ok = img.ndim == 2 or img.ndim == 3 and img.shape[2] >= 1
    elif channels == 1:
        ok = img.ndim == 2
    else:
        ok = img.ndim == 3 and img.shape[2] == channels
    if not ok or shape is not None and img.shape[:2] != tuple(shape):
        raise ImageInputError(f"{head}expected {expected}, found shape {img.shape}")
    return img


def check_points(P, shape: Sequence[int | None] = (None, 3), *, what: str = "points", where: str = "",
                 finite: bool = False) -> np.ndarray:
    """Refuse an array of points (or pixels, or corners) of the wrong shape or type.

    Parameters
    ----------
    P : array_like
        The points; anything ``numpy.asarray`` takes, of integer or float dtype.
    shape : sequence of int or None
        The shape expected, None for an axis of any length: ``(None, 3)`` for points (N, 3),
        ``(48, 2)`` for the 48 corners of an 8×6 board.
    what : str
        What the array is, for the message ("points", "truth corners").
    where : str
        Where it comes from (a sensor, a view, a file), put first in the message; "" for none.
    finite : bool
        Refuse NaN and infinite values too.

    Returns
    -------
    ndarray float64
        ``P`` as float64 (itself where it already is a float64 array).

    Raises
    ------
    ImageInputError
        Naming the shape expected (``(N, 3)``) and the shape and dtype found, or how many rows
        hold NaN or inf.
    """
    head = _head(where)
    p = np.asarray(P)
    expected = f"{what} {_shape_text(shape)}"
    if not _shape_fits(p.shape, shape) or p.dtype.kind not in "uif":
        raise ImageInputError(f"{head}expected {expected}, found shape {p.shape}, dtype {p.dtype}")
    p = p.astype(np.float64, copy=False)
    if finite and p.size and not np.isfinite(p).all():
        bad = ~np.isfinite(p).reshape(len(p), -1).all(axis=1) if p.ndim else np.array([True])
        raise ImageInputError(f"{head}expected {expected} of finite values, found NaN or inf in "
                              f"{int(bad.sum())} of {len(bad)} rows")
    return p
