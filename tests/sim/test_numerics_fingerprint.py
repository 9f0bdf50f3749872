"""sim.numerics_fingerprint: the fixed scene renders, on this machine, what it rendered on the
machine of the same CPU model that stored its fingerprint, tests/data/numerics_fingerprint_<model>.json
(``sim.numerics_fingerprint.cpu_model``, LLVM's name: znver3, skylake-avx512, znver5; the three render
a few counts apart, docs/numerics.md). A model with none stored skips and says how to store one.

Tolerances: the integer figures (pixel counts and sums of the raw depth, IR and colour images)
and the images' digests are equal; the board's 48 corners in the IR and colour images within
1e-4 px. With the numerics pinned (calib.cpu_dispatch) a machine renders the same bits as the
one of its model that stored the fingerprint, so a difference here means the numerics changed —
a library version, a pin that did not take, new code in the renderer's path — and the failure
says which figure moved. When the change is meant (a renderer change), store the new fingerprint
with ``.venv/bin/python bench/bench_numerics.py --write-fingerprint`` on each model stored (it
names the file) and say in the commit which figures moved. A model no machine is at hand for keeps
the figures that did not move and drops those that did (``not_stored`` in its file says why):
they are not compared, and the test warns that they are missing, until that model stores them.
"""
import json
import warnings
from pathlib import Path

import pytest

from sim.numerics_fingerprint import compare, cpu_model, fingerprint, not_compared, stored_fingerprint_file

STORED = stored_fingerprint_file(Path(__file__).parents[1] / "data")


@pytest.fixture(scope="module")
def now():
    return fingerprint()


def test_the_numerics_are_pinned(now):
    n = now["numerics"]
    assert n["drjit"]["state"].startswith(("pinned", "set by")) and n["drjit"]["width"] == 8, n
    assert all(n[lib] in ("pinned", "set in the environment") for lib in ("numpy", "openblas", "opencv")), n


def test_the_fixed_scene_renders_as_stored(now):
    if not STORED.is_file():
        pytest.skip(f"no fingerprint stored for this CPU's model ({cpu_model()}): store one with "
                    f"bench/bench_numerics.py --write-fingerprint")
    stored = json.loads(STORED.read_text(encoding="utf-8"))
    if not now["numerics"]["drjit"]["state"].startswith("pinned"):
        pytest.skip(f"the numerics are not pinned on this machine ({now['numerics']['drjit']}): the stored "
                    f"fingerprint holds for the pinned target only")
    moved = compare(now, stored)
    assert not moved, ("the numerics changed (docs/numerics.md): " + "; ".join(moved)
                       + f". Stored on {stored['numerics']['drjit']}, now {now['numerics']['drjit']}")
    assert now["board_ir_corners_px"] is not None and now["board_rgb_corners_px"] is not None
    missing = not_compared(now, stored)
    if missing:
        warnings.warn(f"{STORED.name} holds no {', '.join(missing)} ({stored.get('not_stored', 'not stored')}); "
                      f"the rest is as stored", UserWarning, stacklevel=1)


def test_a_figure_not_stored_is_not_compared_and_is_named():
    stored = {"plane_raw_sum": 5, "digests": {"board_rgb": "ab"}, "board_ir_corners_px": None}
    now = {"plane_raw_sum": 5, "board_raw_sum": 7, "digests": {"board_rgb": "ab", "board_raw": "cd"},
           "board_ir_corners_px": None, "board_rgb_corners_px": [[0.0, 0.0]]}
    assert compare(now, stored) == []
    assert not_compared(now, stored) == ["board_raw_sum", "board_rgb_corners_px", "digest board_raw"]
    assert compare(dict(now, plane_raw_sum=6), stored) == ["plane_raw_sum: 6 now, 5 stored"]
