"""What kinectnet may replace: one rule for every command's output (DESIGN.md, Files).

Every folder kinectnet writes — a capture, a recording, an internal calibration, a demo run, a
plan — carries a marker, :data:`MARKER` (``kinectnet-output.json``), that lists every file the
folder holds (relative path → bytes). Every single file it writes starts with a ``# kinectnet``
line. ``--overwrite`` then replaces an existing output only if

- it is a folder kinectnet wrote (its marker is there) and holds nothing the marker does not
  list (a user's ``notes.txt`` or ``sub/`` inside it stops the replacement), or a file whose
  first line is kinectnet's;
- it is not the current folder nor one of its parents, and not an input of the run nor a folder
  holding one (``--out CAPTURE/..`` with ``CAPTURE`` as input).

Without ``--overwrite`` an existing non-empty folder or an existing file is refused. Each refusal
is an :class:`~calib.errors.OutputError` that names the path, what was found and the flag.

The replacement itself happens only once the new output is complete (:func:`swap_into_place`:
the old folder is moved aside, the new one takes its name, only then is the old one removed), so
an interrupted run leaves the old output exactly as it was.

:func:`prepare_out_dir` is what every command calls before its work: it applies these rules and
says which folder to write into (for a resumable run replacing an earlier one, the staging
folder beside it).

Digests (:func:`file_digest`, :func:`verify_files`) let a resumed run check that what an earlier
run recorded is still there and unchanged.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import secrets
import shutil
from pathlib import Path
from typing import Iterable

from calib.atomic import atomic_write_text, ensure_writable_dir, fsync_dir
from calib.errors import ModelError, OutputError

__all__ = ["MARKER", "OVERWRITE_FLAG", "FILE_HEADER", "check_folder_target", "check_file_target",
           "check_name_length", "write_marker", "read_marker", "folder_files", "file_digest", "digests",
           "verify_files", "swap_into_place", "is_kinectnet_file", "marker_path", "prepare_out_dir",
           "staging_dir"]

MARKER = "kinectnet-output.json"
OVERWRITE_FLAG = "--overwrite"
#: First characters of every single file kinectnet writes (rig, calibration, camera_info YAML).
FILE_HEADER = "# kinectnet"
#: Characters the writers add to a name for their temporary siblings (``.<name>.partial-xxxxxxxx``,
#: ``.<name>.<12 hex>.tmp``, ``.<name>.old-xxxxxxxx``): a name must leave room for them.
TEMP_NAME_EXTRA = 24
_MARKER_FORMAT = 1
#: What older kinectnet outputs held instead of the marker.
_LEGACY_MARKERS = ("stages.json", "frames.yaml", "INDEX.txt", "plan.json", "search.json", "internal_report.json")


def _show(items: list[str], n: int = 3) -> str:
    return ", ".join(items[:n]) + (f" and {len(items) - n} more" if len(items) > n else "")


def marker_path(folder) -> Path:
    """Where a folder's kinectnet marker file lies (``folder / MARKER``)."""
    return Path(folder) / MARKER


# --- the marker ---------------------------------------------------------------------------------
def folder_files(folder) -> dict[str, int]:
    """Every file under ``folder`` (relative POSIX path → bytes), the marker left out.

    Symbolic links are listed as files (with the size of the link), never followed."""
    folder = Path(folder)
    out = {}
    for root, dirs, files in os.walk(folder):
        for name in files + [d for d in dirs if os.path.islink(os.path.join(root, d))]:
            p = Path(root) / name
            rel = p.relative_to(folder).as_posix()
            if rel != MARKER:
                out[rel] = os.lstat(p).st_size
    return dict(sorted(out.items()))


def write_marker(folder, kind: str, files: dict[str, int] | None = None, **info) -> Path:
    """Write ``folder``'s marker.

    Parameters
    ----------
    folder : str or os.PathLike
        A folder kinectnet is writing (or has just written).
    kind : str
        What it is: ``capture``, ``recording``, ``internal calibration``, ``experiment``, ``plan``…
    files : dict, optional
        The files kinectnet wrote there (relative path → bytes). Default: every file the folder
        holds now — right for a folder filled out of sight (a writer's partial folder), wrong for
        one the user can reach meanwhile (a run's folder, which records its stages' files).
    **info
        Plain JSON values to keep with it (the command, the settings).
    """
    doc = {"kinectnet_output": _MARKER_FORMAT, "kind": kind, **info,
           "files": folder_files(folder) if files is None else dict(sorted(files.items()))}
    return atomic_write_text(marker_path(folder), json.dumps(doc, indent=1) + "\n")


def read_marker(folder) -> dict | None:
    """The marker's content, or None where the folder has none or it cannot be read as one."""
    p = marker_path(folder)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(doc, dict) or not isinstance(doc.get("files"), dict):
        return None
    return doc


# --- the checks -----------------------------------------------------------------------------------
def check_name_length(path, what: str = "output") -> None:
    """Refuse a path the file system cannot hold with kinectnet's temporary names beside it.

    Raises
    ------
    OutputError
        A component longer than the file system's name limit less :data:`TEMP_NAME_EXTRA`, or the
        whole path longer than its path limit (names the lengths).
    """
    p = Path(os.path.abspath(path))
    probe = next((q for q in [p, *p.parents] if os.path.exists(q)), Path("/"))  # False, not OSError, for a long name
    try:
        name_max = os.pathconf(probe, "PC_NAME_MAX")
        path_max = os.pathconf(probe, "PC_PATH_MAX")
    except (OSError, ValueError, AttributeError):
        name_max, path_max = 255, 4096
    limit = name_max - TEMP_NAME_EXTRA
    for part in p.parts:
        if len(part.encode()) > limit:
            # the name, not the whole path, first: a path of 300 characters would hide the reason
            raise OutputError(f"{what} name too long: {part[:24]}… is {len(part.encode())} bytes long; at most "
                              f"{limit} fit (the file system allows {name_max}, and kinectnet's temporary name "
                              f"beside it adds {TEMP_NAME_EXTRA}): choose a shorter name")
    if len(str(p).encode()) + TEMP_NAME_EXTRA > path_max:
        raise OutputError(f"{what} path too long: {len(str(p).encode())} bytes; at most "
                          f"{path_max - TEMP_NAME_EXTRA} fit: choose a shorter path ({str(p)[:40]}…)")


def _is_within(inner: Path, outer: Path) -> bool:
    return inner == outer or outer in inner.parents


def _check_not_cwd_or_input(target: Path, path, what: str, inputs: Iterable) -> None:
    cwd = Path(os.path.abspath(os.getcwd()))
    if _is_within(cwd, target):
        where = "the current folder" if cwd == target else f"a parent of the current folder {cwd}"
        raise OutputError(f"{what} {path} is {where}; kinectnet never replaces it: choose a new folder "
                          f"(--out run1 writes into ./run1)")
    for i in inputs:
        if i is None:
            continue
        ip = Path(os.path.abspath(i))
        if _is_within(ip, target):
            rel = "is" if ip == target else "holds"
            raise OutputError(f"{what} {path} {rel} this run's input {i}; kinectnet never replaces its own "
                              f"input: choose another output")


def check_folder_target(path, *, overwrite: bool, what: str = "output folder", inputs: Iterable = (),
                        kind: str | None = None) -> None:
    """Check that ``path`` may receive a new output folder (see the module docstring).

    A missing or empty folder always may. An existing non-empty one may only with ``overwrite``,
    and then only if it is kinectnet's own, holds nothing else, and is neither the current
    folder (or a parent of it) nor an input (or a folder holding one).

    Parameters
    ----------
    path : str or os.PathLike
        The output folder.
    overwrite : bool
        Whether ``--overwrite`` was given.
    what : str
        How messages name it (``output folder``, ``capture folder``…).
    inputs : iterable of paths
        The run's inputs (files or folders).
    kind : str, optional
        The marker's kind the new output has: an output of another kind is not replaced (a
        demo run never takes the place of a capture).

    Raises
    ------
    OutputError
        Names the folder, what stops the replacement and the flag.
    """
    check_name_length(path, what)
    target = Path(os.path.abspath(path))
    if not (target.exists() or target.is_symlink()):
        return
    if target.is_symlink():
        raise OutputError(f"{what} {path} is a symbolic link; expected a folder (kinectnet does not replace "
                          f"links): choose another folder")
    if not target.is_dir():
        raise OutputError(f"{what} {path} is a file, expected a folder")
    try:
        entries = sorted(os.listdir(target))
    except OSError as e:
        raise OutputError(f"{what} {path} cannot be read ({e.strerror or e})") from e
    # even empty: the new folder takes the target's place, and a shell's current folder would be
    # left a deleted one
    _check_not_cwd_or_input(target, path, what, inputs)
    if not entries:
        return
    if not overwrite:
        raise OutputError(f"{what} {path} exists and is not empty ({len(entries)} entries); refusing to replace "
                          f"it: pass {OVERWRITE_FLAG} to replace a folder kinectnet wrote, or choose another folder")
    marker = read_marker(target)
    legacy = [n for n in _LEGACY_MARKERS if n in entries]
    if marker is None and legacy:
        raise OutputError(f"{OVERWRITE_FLAG}: {what} {path} was written by an older kinectnet (it has {legacy[0]} "
                          f"but no {MARKER}), so what else it holds cannot be told; kinectnet replaces only what it "
                          f"knows it wrote: remove it yourself to start again, or choose another folder")
    if marker is None:
        raise OutputError(f"{OVERWRITE_FLAG}: {what} {path} is not a folder kinectnet wrote (no readable {MARKER}; "
                          f"it holds {_show(entries)}); kinectnet replaces only its own output: move it away "
                          f"yourself or choose another folder")
    if kind is not None and marker.get("kind") != kind:
        raise OutputError(f"{OVERWRITE_FLAG}: {what} {path} holds kinectnet's {marker.get('kind')}, not an earlier "
                          f"{kind}; {OVERWRITE_FLAG} replaces an output only with one of its kind: choose another "
                          f"folder")
    foreign = _foreign(target, marker)
    if foreign:
        raise OutputError(f"{OVERWRITE_FLAG}: {what} {path} holds {len(foreign)} "
                          f"entr{'y' if len(foreign) == 1 else 'ies'} "
                          f"kinectnet did not write ({_show(foreign)}); refusing to replace it: move "
                          f"{'it' if len(foreign) == 1 else 'them'} out first, or choose another folder")


#: kinectnet's own temporary names (a writer's partial folder, an atomic write's temporary file, a
#: folder moved aside, a run being replaced): left behind only by a killed process, never foreign.
_TEMP_NAME = re.compile(r"\..+\.(partial-[0-9a-f]{8}|old-[0-9a-f]{8}|[0-9a-f]{12}\.tmp|replacing)")


def _foreign(folder: Path, marker: dict) -> list[str]:
    """Entries under ``folder`` that its marker does not list (folders named once, with '/');
    kinectnet's own temporary names are not counted."""
    listed = set(marker["files"])
    dirs = {str(Path(r).parent.as_posix()) for r in listed}
    dirs |= {q.as_posix() for r in list(dirs) for q in Path(r).parents}
    foreign = []
    for root, ds, fs in os.walk(folder):
        rel_root = Path(root).relative_to(folder)
        for d in list(ds):
            rel = (rel_root / d).as_posix()
            if _TEMP_NAME.fullmatch(d):
                ds.remove(d)
            elif os.path.islink(os.path.join(root, d)):
                if rel not in listed:
                    foreign.append(rel)
                ds.remove(d)
            elif rel not in dirs:
                foreign.append(rel + "/")
                ds.remove(d)
        for f in fs:
            rel = (rel_root / f).as_posix()
            if rel != MARKER and rel not in listed and not _TEMP_NAME.fullmatch(f):
                foreign.append(rel)
    return sorted(foreign)


def is_kinectnet_file(path) -> bool:
    """Whether the file at ``path`` starts with kinectnet's header line (:data:`FILE_HEADER`)."""
    try:
        with open(path, "rb") as f:
            return f.read(len(FILE_HEADER)) == FILE_HEADER.encode()
    except OSError:
        return False


def check_file_target(path, *, overwrite: bool, what: str = "output file", inputs: Iterable = ()) -> None:
    """Check that ``path`` may receive a new output file: missing, or with ``overwrite`` a file
    kinectnet wrote (first line :data:`FILE_HEADER`) that is not one of the run's inputs.

    Raises
    ------
    OutputError
        A folder, an existing file without ``overwrite``, a file of someone else's, an input.
    """
    check_name_length(path, what)
    p = Path(os.path.abspath(path))
    if p.is_dir():
        raise OutputError(f"{what} {path} is a folder, expected a file path")
    if not (p.exists() or p.is_symlink()):
        return
    if not overwrite:
        raise OutputError(f"{what} {path} exists; refusing to replace it: pass {OVERWRITE_FLAG} to replace a file "
                          f"kinectnet wrote, or choose another name")
    for i in inputs:
        if i is not None and _is_within(p, Path(os.path.abspath(i))):
            raise OutputError(f"{what} {path} is this run's input (in {i}); kinectnet never replaces its own input: "
                              f"choose another name")
    if p.is_symlink() or not is_kinectnet_file(p):
        raise OutputError(f"{OVERWRITE_FLAG}: {what} {path} was not written by kinectnet (its first line is not "
                          f"'{FILE_HEADER} …'); kinectnet replaces only its own files: choose another name")


# --- the one decision before the work ------------------------------------------------------------
def staging_dir(out) -> Path:
    """Where a resumable run that replaces ``out`` is made, beside it, until it is complete."""
    out = Path(out)
    return out.parent / f".{out.name}.replacing"


def prepare_out_dir(out, *, overwrite: bool, resume: bool = False, marker_kind: str, inputs: Iterable = (),
                    what: str = "output folder", resume_file: str | None = None) -> Path:
    """Apply the output policy (module docstring) to ``out`` before any work; return the folder
    to write into.

    Two kinds of output:

    - one a writer puts in place whole (:class:`calib.output_folder.PartialFolderWriter`: a
      capture, an internal calibration, a fusion, a plan; ``resume_file`` None): only checked
      (:func:`check_folder_target`); nothing is created, ``out`` is returned, and the writer
      checks again when it puts its folder in place;
    - a run written stage by stage that ``resume`` goes on with (the experiment; ``resume_file``
      the book it keeps there, ``stages.json``): the folder is created and returned — ``out``
      itself for a new run and for ``resume``, and for ``overwrite`` of an earlier run the
      staging folder beside it (:func:`staging_dir`), which the caller puts in place
      (:func:`swap_into_place`) only once the run is complete; ``resume`` after an interrupted
      ``overwrite`` goes on in that staging folder.

    Parameters
    ----------
    out : str or os.PathLike
        The output folder (messages name it as given).
    overwrite : bool
        ``--overwrite``: replace an earlier output of ``marker_kind`` that kinectnet wrote.
    resume : bool
        ``--resume``: go on with an interrupted run (only where ``resume_file`` is given).
    marker_kind : str
        The new output's marker kind (:func:`write_marker`); an output of another kind is never
        replaced.
    inputs : iterable of paths
        The run's inputs: never replaced, nor a folder holding one.
    what : str
        How messages name the folder.
    resume_file : str, optional
        The file an earlier run of a resumable output leaves in its folder.

    Returns
    -------
    Path
        The folder to write into.

    Raises
    ------
    ModelError
        ``overwrite`` and ``resume`` together; ``resume`` of an output that cannot be resumed.
    OutputError
        Every refusal of :func:`check_folder_target`, and for ``resume`` a folder without
        ``resume_file``; each names the folder and the flag.
    """
    if resume_file is None:
        if resume:
            raise ModelError(f"--resume: a {marker_kind} is written whole or not at all; there is nothing to "
                             f"resume: run without --resume")
        check_folder_target(out, overwrite=overwrite, what=what, inputs=inputs, kind=marker_kind)
        return Path(out)
    out = Path(out)
    check_name_length(out, what)
    if overwrite and resume:
        raise ModelError("--overwrite and --resume: choose one (--resume goes on with an interrupted run, "
                         "--overwrite starts a new one in place of an earlier run)")
    if out.exists() and not out.is_dir():
        raise OutputError(f"output {out} is a file, expected a folder")
    staging = staging_dir(out)
    if resume:
        if (staging / resume_file).is_file():
            return staging        # an interrupted --overwrite: go on with the new run
        if not (out / resume_file).is_file():
            raise OutputError(f"--resume: {out} holds no {resume_file} of an earlier run; run without --resume "
                              f"to start one")
        return out
    if not (out.is_dir() and any(out.iterdir())):
        ensure_writable_dir(out)
        return out
    if not overwrite:
        raise OutputError(f"{what} {out} exists and is not empty; pass {OVERWRITE_FLAG} to replace a run "
                          f"kinectnet wrote, or --resume to finish an interrupted one")
    check_folder_target(out, overwrite=True, what=what, inputs=inputs, kind=marker_kind)
    if staging.exists():
        if read_marker(staging) is None:
            raise OutputError(f"{OVERWRITE_FLAG}: {staging} (where the new run is made) exists and is not "
                              f"kinectnet's; move it away")
        shutil.rmtree(staging)     # an earlier replacement, abandoned: the earlier run is still in out
    ensure_writable_dir(staging)
    return staging


# --- digests --------------------------------------------------------------------------------------
def file_digest(path) -> dict:
    """{"bytes": size, "sha256": hex digest} of one file."""
    h = hashlib.sha256()
    n = 0
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            h.update(chunk)
            n += len(chunk)
    return {"bytes": n, "sha256": h.hexdigest()}


def digests(folder, rels: Iterable[str]) -> dict[str, dict]:
    """:func:`file_digest` of each relative path under ``folder``."""
    folder = Path(folder)
    return {r: file_digest(folder / r) for r in sorted(rels)}


def verify_files(folder, recorded: dict) -> list[str]:
    """What differs between ``recorded`` (relative path → {"bytes", "sha256"}) and ``folder`` now:
    one phrase per file (``calibration/rig_exact.yaml is missing``), empty when all are intact."""
    folder = Path(folder)
    problems = []
    for rel, d in sorted(recorded.items()):
        p = folder / rel
        if not p.is_file():
            problems.append(f"{rel} is missing")
            continue
        size = p.stat().st_size
        if size != d.get("bytes"):
            problems.append(f"{rel} has {size} bytes, {d.get('bytes')} were written")
        elif file_digest(p)["sha256"] != d.get("sha256"):
            problems.append(f"{rel} was changed since it was written (its SHA-256 differs)")
    return problems


# --- the swap --------------------------------------------------------------------------------------
def swap_into_place(new: Path, target: Path, what: str = "output folder") -> None:
    """Put the complete folder ``new`` at ``target`` (a sibling of it), replacing what is there.

    The old folder is moved aside first and removed only once ``new`` has its name; if the rename
    fails the old one goes back. No moment exists without a complete folder at ``target``.

    Raises
    ------
    OutputError
        The rename failed (the old folder is then unchanged).
    """
    new, target = Path(new), Path(target)
    old = None
    try:
        if target.is_dir() and os.listdir(target):
            old = target.parent / f".{target.name}.old-{secrets.token_hex(4)}"
            os.rename(target, old)
        os.replace(new, target)  # onto a missing or empty folder: one atomic step
    except OSError as e:
        if old is not None and not target.exists():
            os.rename(old, target)
        raise OutputError(f"cannot put the {what} {target} in place: {e.strerror or e}; an existing folder "
                          f"is unchanged") from e
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    fsync_dir(target.parent)
