"""Writing a folder all at once or not at all: the life cycle both folder writers share.

A writer (:class:`hardware.capture_folder.CaptureWriter`, :class:`hardware.recording.RecordingWriter`)
fills a hidden sibling folder ``.<name>.partial-XXXX`` and, when it is complete, renames it onto
the target in one step (DESIGN.md, Files: writes are atomic). So an interrupted run never leaves a
half-written folder and never damages an existing one:

- on opening, the target is checked (a file, or a non-empty folder without ``overwrite``, is
  refused) and its missing parent folders are created;
- on closing, the target is checked again (it may have appeared meanwhile), an existing folder is
  moved aside, the partial folder takes its name, and only then is the old one removed;
- on aborting (any exception in the ``with`` block, KeyboardInterrupt included), the partial folder
  and the parent folders this writer created are removed; the target is untouched.

:class:`PartialFolderWriter` holds that life cycle; a writer adds its own files through two hooks,
:meth:`~PartialFolderWriter._fill` (at opening) and :meth:`~PartialFolderWriter._finish` (before
the rename), and names itself in the messages through four class attributes.
"""
from __future__ import annotations

import os
import secrets
import shutil
from pathlib import Path
from typing import Self

from calib.atomic import fsync_dir
from calib.errors import OutputError

__all__ = ["PartialFolderWriter", "os_reason"]


def os_reason(e: OSError) -> str:
    """The short reason of an OSError for a message (``No space left on device``)."""
    return e.strerror or str(e) or type(e).__name__


class PartialFolderWriter:
    """Base of a writer that puts a whole folder in place or nothing. Use as a context manager.

    Subclasses set the words their messages use (the tests pin each writer's messages):

    ``_what``
        The output after "the": ``output folder`` → "cannot write the output folder out/run1: …".
    ``_folder``
        An existing target: ``output folder`` → "output folder out/run1 is a file, …".
    ``_a_what``
        The output with its article: ``a capture folder`` → "cannot write a capture folder at /: …".
    ``_writer``
        The writer: ``capture writer`` → "capture writer for out/run1 is not open (…)".

    Parameters
    ----------
    path : str or os.PathLike
        The folder to create.
    overwrite : bool
        Replace an existing non-empty folder (only once the new one is complete).

    Attributes
    ----------
    path : Path
        The target, as given.
    partial_path : Path or None
        The hidden partial folder while the writer is open; None before opening and after closing
        or aborting.
    """

    _what = "output folder"
    _folder = "output folder"
    _a_what = "an output folder"
    _writer = "writer"

    def __init__(self, path, *, overwrite: bool = False):
        self.path = Path(path)
        self.overwrite = overwrite
        self.partial_path: Path | None = None
        self._created_parents: list[Path] = []
        self._closed = False

    # --- hooks ------------------------------------------------------------------------------
    def _fill(self, partial: Path) -> None:
        """Write what belongs in the folder from the start; on an exception the writer aborts."""

    def _finish(self, partial: Path) -> None:
        """Write the last files before the rename; on an exception the writer aborts."""

    # --- life cycle -------------------------------------------------------------------------
    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False

    def open(self) -> None:
        """Check the target and create the partial folder (called by ``with``).

        Raises
        ------
        OutputError
            The target is a file, or a non-empty folder and ``overwrite`` is False, or its parent
            cannot be created or written.
        """
        target = self._target()
        self._check_target(target)
        parent = target.parent
        missing = []
        p = parent
        while not p.exists() and p != p.parent:
            missing.append(p)
            p = p.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OutputError(f"cannot create the folder {parent} for the {self._what} {self.path}: "
                              f"{os_reason(e)}") from e
        self._created_parents = missing  # deepest first: removed in this order on abort
        if not parent.is_dir():
            self._remove_created_parents()
            raise OutputError(f"cannot write the {self._what} {self.path}: {parent} is not a folder")
        for _ in range(100):
            # A random name: two writers aimed at the same target never share a partial folder.
            partial = parent / f".{target.name}.partial-{secrets.token_hex(4)}"
            try:
                partial.mkdir()
                break
            except FileExistsError:
                continue
            except OSError as e:
                self._remove_created_parents()
                raise OutputError(f"cannot write the {self._what} {self.path}: cannot create a folder "
                                  f"in {parent} ({os_reason(e)})") from e
        else:
            self._remove_created_parents()
            raise OutputError(f"cannot write the {self._what} {self.path}: no free temporary name in {parent}")
        self.partial_path = partial
        try:
            self._fill(partial)
        except BaseException:
            self.abort()
            raise

    def abort(self) -> None:
        """Remove the partial folder (and parents the writer created); the target is untouched."""
        if self.partial_path is not None:
            shutil.rmtree(self.partial_path, ignore_errors=True)
            self.partial_path = None
        self._remove_created_parents()
        self._closed = True

    def close(self) -> Path:
        """Write the last files and put the folder in place; returns the target path.

        Raises
        ------
        OutputError
            The writer is not open, a write fails, or the target cannot be replaced (then an
            existing folder is unchanged and the partial folder is removed).
        """
        self._require_open()
        try:
            self._finish(self.partial_path)
            target = self._target()
            self._check_target(target)  # it may have appeared while the folder was filled
            self._put_in_place(self.partial_path, target)
        except BaseException:
            self.abort()
            raise
        self.partial_path = None
        self._created_parents = []  # they hold the folder now: never remove them
        self._closed = True
        return self.path

    def _require_open(self) -> None:
        if self.partial_path is None:
            raise OutputError(f"{self._writer} for {self.path} is not open "
                              f"({'already closed' if self._closed else 'use it in a with statement'})")

    # --- the target ---------------------------------------------------------------------------
    def _target(self) -> Path:
        # Absolute, so that ``.`` or ``..`` have a name and a parent to put the partial folder in.
        target = Path(os.path.abspath(self.path))
        if not target.name:
            raise OutputError(f"cannot write {self._a_what} at {self.path}: expected a folder name")
        return target

    def _check_target(self, target: Path) -> None:
        if not (target.exists() or target.is_symlink()):
            return
        if not target.is_dir():
            raise OutputError(f"{self._folder} {self.path} is a file, expected a folder")
        try:
            entries = os.listdir(target)
        except OSError as e:
            raise OutputError(f"{self._folder} {self.path} cannot be read ({os_reason(e)})") from e
        if entries and not self.overwrite:
            raise OutputError(f"{self._folder} {self.path} exists and is not empty ({len(entries)} entries); "
                              f"refusing to replace it: choose another folder or allow overwriting")

    def _remove_created_parents(self) -> None:
        for p in self._created_parents:
            try:
                p.rmdir()  # only if still empty: another writer may have put something there
            except OSError:
                break
        self._created_parents = []

    def _put_in_place(self, partial: Path, target: Path) -> None:
        old = None
        try:
            if target.is_dir() and os.listdir(target):
                # Move the old folder aside rather than deleting it first: if the rename below
                # fails, it goes back, and no moment exists without a complete folder.
                old = target.parent / f".{target.name}.old-{secrets.token_hex(4)}"
                os.rename(target, old)
            os.replace(partial, target)  # onto a missing or empty folder: one atomic step
        except OSError as e:
            if old is not None and not target.exists():
                os.rename(old, target)
            raise OutputError(f"cannot put the {self._what} {self.path} in place: {os_reason(e)}; "
                              f"an existing folder is unchanged") from e
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        fsync_dir(target.parent)  # make the rename durable
