"""Finding a rig by name or file: ``paper`` or ``ring`` (built in) or a rig YAML path."""
from __future__ import annotations

from pathlib import Path

from calib.errors import RigFileError
from calib.rig import Rig

BUILT_IN = ("paper", "ring")


def get_rig(name_or_path: str | Path) -> Rig:
    """The built-in rig ``name_or_path`` or the rig in that YAML file.

    Raises
    ------
    RigFileError
        For an unknown name that is not an existing file, or a malformed file.
    """
    s = str(name_or_path)
    if s == "paper":
        from scenes.paper_rig import paper_rig
        return paper_rig()
    if s == "ring":
        from scenes.ring_rig import ring_rig
        return ring_rig()
    p = Path(s)
    if p.suffix.lower() in (".yaml", ".yml") or p.exists():
        from calib.rig_yaml import load_rig
        return load_rig(p)
    raise RigFileError(f"unknown rig '{s}': expected one of the built-in rigs {list(BUILT_IN)} "
                       f"or the path of a rig YAML file")
