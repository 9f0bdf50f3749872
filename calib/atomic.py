"""Atomic file writes: an interrupted run never leaves a half-written file (DESIGN.md, Files).

The data goes to a temporary file in the target's own folder (so the final rename never crosses
a file system), is flushed and fsync'ed, then ``os.replace`` puts it in place in one step. On any
failure the temporary file is removed and an existing target is left exactly as it was.

Failures to write raise :class:`calib.errors.OutputError`, whose message names the path and the
reason.
"""
from __future__ import annotations

import json
import math
import os
import secrets
import stat
from pathlib import Path

import numpy as np

from calib.errors import ArgumentTypeError, OutputError

__all__ = ["atomic_write_bytes", "atomic_write_text", "atomic_write_json", "json_text", "ensure_writable_dir"]

_TEMP_SUFFIX = ".tmp"


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc) or type(exc).__name__


def _open_temp(folder: Path, name: str) -> tuple[int, Path]:
    """Create a new temporary file next to the target; mode 0o666 minus the umask, as a plain
    ``open`` would give (``tempfile.mkstemp`` would give 0o600)."""
    for _ in range(100):
        tmp = folder / f".{name}.{secrets.token_hex(6)}{_TEMP_SUFFIX}"
        try:
            return os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name in {folder}")


def fsync_dir(folder) -> None:
    """Make renames into ``folder`` durable; a no-op where the platform or file system cannot."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically.

    Parameters
    ----------
    path : str or os.PathLike
        The target file. Its folder must exist and be writable (see :func:`ensure_writable_dir`).
    data : bytes
        The complete new content.

    Returns
    -------
    Path
        The target path.

    Raises
    ------
    OutputError
        If the folder is missing or not writable, the target is a folder, or writing or renaming
        fails. The target is then untouched and no temporary file is left behind.
    """
    path = Path(path)
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ArgumentTypeError(f"atomic_write_bytes needs bytes, got {type(data).__name__}")
    folder = path.parent
    if path.is_dir():
        raise OutputError(f"cannot write {path}: it is a folder, expected a file path")
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise OutputError(f"cannot write {path}: its folder {folder} {what}")
    try:
        fd, tmp = _open_temp(folder, path.name)
    except OSError as e:
        raise OutputError(f"cannot write {path}: cannot create a file in folder {folder} "
                          f"({_reason(e)})") from e
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        try:
            # Keep the permissions of the file we replace.
            os.chmod(tmp, stat.S_IMODE(os.stat(path).st_mode))
        except FileNotFoundError:
            pass
        os.replace(tmp, path)
    except BaseException as e:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(e, OSError):
            raise OutputError(f"cannot write {path}: {_reason(e)}; the existing file, if any, "
                              f"is unchanged") from e
        raise
    fsync_dir(folder)
    return path


def atomic_write_text(path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically, encoded as ``encoding`` (no newline translation).

    See :func:`atomic_write_bytes` for the guarantees and the errors.
    """
    if not isinstance(text, str):
        raise ArgumentTypeError(f"atomic_write_text needs str, got {type(text).__name__}")
    return atomic_write_bytes(path, text.encode(encoding))


def _finite(doc):
    """NaN and ±inf → None throughout (strict JSON has neither), numpy scalars and arrays →
    Python, tuples → lists."""
    if isinstance(doc, dict):
        return {k: _finite(v) for k, v in doc.items()}
    if isinstance(doc, (list, tuple)):
        return [_finite(v) for v in doc]
    if isinstance(doc, np.ndarray):
        return _finite(doc.tolist())
    if isinstance(doc, np.generic):
        doc = doc.item()
    if isinstance(doc, float) and not math.isfinite(doc):
        return None
    return doc


def json_text(doc) -> str:
    """``doc`` as the strict JSON every result file of ours is (indent 2, a final newline): NaN
    and infinities as null — a figure that could not be measured, not a crash or a ``NaN`` that
    strict readers refuse — numpy values as plain numbers."""
    return json.dumps(_finite(doc), indent=2, allow_nan=False) + "\n"


def atomic_write_json(path, doc) -> Path:
    """Write ``doc`` as :func:`json_text` to ``path`` atomically (:func:`atomic_write_bytes`)."""
    return atomic_write_text(path, json_text(doc))


def ensure_writable_dir(path) -> Path:
    """Create the folder ``path`` (and its parents) if needed and check that files can be
    created in it.

    Writability is checked by creating and removing a probe file, not with ``os.access``,
    which says yes to root even where writing will fail (read-only mounts, /proc).

    Returns
    -------
    Path
        The folder.

    Raises
    ------
    OutputError
        If the folder cannot be created (e.g. a parent is a file or not writable), ``path`` is
        a file, or the folder is not writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"output folder {path} is a file, expected a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create output folder {path}: {_reason(e)}") from e
    try:
        fd, probe = _open_temp(path, "kinectnet-write-probe")
    except OSError as e:
        raise OutputError(f"output folder {path} is not writable ({_reason(e)})") from e
    os.close(fd)
    try:
        os.unlink(probe)
    except OSError:
        pass
    return path
