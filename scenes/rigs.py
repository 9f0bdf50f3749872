"""Finding a rig by name or file: ``paper`` or ``ring`` (built in), a rig YAML path or a layout
YAML path."""
from __future__ import annotations

from pathlib import Path

from calib.errors import RigFileError
from calib.rig import Rig

BUILT_IN = ("paper", "paper-real-units", "ring")


def get_rig(name_or_path: str | Path) -> Rig:
    """The built-in rig ``name_or_path`` or the rig in that YAML file: a rig file
    (``calib.rig_yaml``) or a planner's layout file (``scenes.layout_file``, nominal Kinects).

    Raises
    ------
    RigFileError
        For an unknown name that is not an existing file, or a malformed file.
    """
    s = str(name_or_path)
    if s == "paper":
        from scenes.paper_rig import paper_rig
        return paper_rig()
    if s == "paper-real-units":
        from scenes.paper_rig import real_units_rig
        return real_units_rig()
    if s == "ring":
        from scenes.ring_rig import ring_rig
        return ring_rig()
    p = Path(s)
    from scenes.layout_file import is_layout_file, load_layout
    if is_layout_file(p):
        return load_layout(p)
    if p.suffix.lower() in (".yaml", ".yml") or p.exists():
        _check_schema_key(p)
        from calib.rig_yaml import load_rig
        return load_rig(p)
    raise RigFileError(f"unknown rig '{s}': expected one of the built-in rigs {list(BUILT_IN)} "
                       f"or the path of a rig YAML file")


#: The top-level keys that say which kind of file a rig YAML is.
SCHEMA_KEYS = ("kinectnet_rig", "kinectnet_layout")


def _check_schema_key(path: Path) -> None:
    """A file with neither schema key at its top level but one close to either (a typo such as
    ``kinectnet_layot``): an unknown key with a did-you-mean, not a rig file's missing key."""
    from calib import yaml_checks as yc
    if not path.is_file():
        return
    try:
        head = path.read_text(errors="replace")[:4096]
    except OSError:
        return
    keys = [line.split(":", 1)[0].strip() for line in head.splitlines()
            if line[:1].isalpha() and ":" in line]
    if any(k in SCHEMA_KEYS for k in keys):
        return
    for k in keys:
        close = yc.closest(k, SCHEMA_KEYS)
        if close and k.startswith("kinectnet"):
            raise yc.err(str(path), k, f"unknown key (did you mean {close!r}?); a rig file starts with "
                                       f"'kinectnet_rig: 1', a layout file with 'kinectnet_layout: 1'")
