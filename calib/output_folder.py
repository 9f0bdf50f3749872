"""Writing a folder all at once or not at all: the life cycle every folder writer shares.

A writer (:class:`hardware.capture_folder.CaptureWriter`, :class:`hardware.recording.RecordingWriter`,
the internal calibration's and the planner's) fills a hidden sibling folder ``.<name>.partial-XXXX``
and, when it is complete, renames it onto the target in one step (DESIGN.md, Files: writes are
atomic). So an interrupted run never leaves a half-written folder and never damages an existing one:

- on opening, the target is checked by the output policy (:func:`calib.output_policy.check_folder_target`:
  a file, a non-empty folder without ``overwrite``, or with it a folder kinectnet did not write
  or that holds anything else, is refused) and its missing parent folders are created;
- on closing, the folder's marker (:data:`calib.output_policy.MARKER`) is written listing its
  files, the target is checked again (it may have appeared meanwhile), an existing folder is
  moved aside, the partial folder takes its name, and only then is the old one removed;
- :meth:`~PartialFolderWriter.close_beside` instead keeps what was written so far (an interrupted
  capture) under a new name beside an existing target, never in its place;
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

from calib.errors import OutputError
from calib.output_policy import check_folder_target, swap_into_place, write_marker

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
        Replace an existing non-empty folder kinectnet wrote (only once the new one is complete).
    inputs : sequence of paths
        The run's inputs: the target may not be one of them or hold one.
    marker_info : dict
        Plain JSON values for the folder's marker (the command, the settings).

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
    #: The marker's ``kind``.
    _kind = "output"

    def __init__(self, path, *, overwrite: bool = False, inputs=(), marker_info: dict | None = None):
        self.path = Path(path)
        self.overwrite = overwrite
        self.inputs = tuple(inputs)
        self.marker_info = dict(marker_info or {})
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
        return self._put_partial(self._checked_target)

    def close_beside(self, label: str = "interrupted") -> Path:
        """Keep what was written so far: at the target if it is missing or empty, else under a
        new name beside it (``<name>.<label>``, ``<name>.<label>-2``…), never in its place.

        Returns
        -------
        Path
            Where the folder now is.
        """
        def beside(target: Path) -> Path:
            if not (target.exists() or target.is_symlink()) or (target.is_dir() and not os.listdir(target)):
                return target
            n = 1
            while True:
                alt = target.parent / (f"{target.name}.{label}" + (f"-{n}" if n > 1 else ""))
                if not (alt.exists() or alt.is_symlink()):
                    return alt
                n += 1
        return self._put_partial(beside)

    def _checked_target(self, target: Path) -> Path:
        self._check_target(target)  # it may have appeared while the folder was filled
        return target

    def _put_partial(self, where) -> Path:
        """Finish the folder, mark it, and rename it to ``where(target)``; the path as the caller
        names it (relative where the writer's path is). Any failure aborts the writer."""
        self._require_open()
        try:
            self._finish(self.partial_path)
            write_marker(self.partial_path, self._kind, **self.marker_info)
            target = self._target()
            dest = where(target)
            swap_into_place(self.partial_path, dest, self._what)
        except BaseException:
            self.abort()
            raise
        self.partial_path = None
        self._created_parents = []  # they hold the folder now: never remove them
        self._closed = True
        return self.path if dest == target else self.path.parent / dest.name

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
        check_folder_target(self.path, overwrite=self.overwrite, what=self._folder, inputs=self.inputs,
                            kind=self._kind)

    def _remove_created_parents(self) -> None:
        for p in self._created_parents:
            try:
                p.rmdir()  # only if still empty: another writer may have put something there
            except OSError:
                break
        self._created_parents = []
