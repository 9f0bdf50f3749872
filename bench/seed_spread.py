"""The spread over seeds of every figure the statistical tests assert, against its bound.

A tolerance set from the one value a machine printed for the test's own seed breaks on the next
seed, or on the next machine (docs/numerics.md). This runs the suite's statistical test modules
again on other seeds — the same tests, nothing copied: with ``KINECTNET_SEED_OFFSET=k`` every seed
a test draws through ``tests.seeds.seed`` moves to a set of its own — and with
``KINECTNET_MARGINS`` set, ``tests/conftest.py`` records the values of every assert (those that
pass, and the one that fails). For each comparison of two numbers (``err <= TOL``,
``share >= MIN``, ``a < b``) it prints the value at the test's own seed (offset 0), the range
over all offsets, the bound, and how much of the bound the worst seed uses — for a share that
must reach a floor (``≥ 0.95``), how much of the part it may miss (``1 − 0.95``) the worst seed
misses; and the bound each tolerance would need (the worst seed with 25 % to spare).

    .venv/bin/python bench/seed_spread.py                      # 11 offsets (0 = the suite's seeds)
    .venv/bin/python bench/seed_spread.py --offsets 0-10 --modules tests/fusion/test_floor_file.py
    .venv/bin/python bench/seed_spread.py --tabulate out/seed_spread    # the table again, no runs

Writes ``OUT/offset-K/margins-*.jsonl`` (the raw records), ``OUT/spread.json`` and
``OUT/spread.md``. Runs take what the modules take per offset (the statistical modules: about
half the suite's time each).
"""
from __future__ import annotations

import argparse
import ast
import json
import math
import os
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The modules whose asserts compare a seed-dependent estimate with the truth (renders with noise,
#: sampled poses or placements, Monte-Carlo draws). The others assert exact or deterministic
#: results, which no seed moves.
STATISTICAL_MODULES = (
    "tests/calib/test_board_network.py",
    "tests/calib/test_corners.py",
    "tests/calib/test_external_plane.py",
    "tests/calib/test_extrinsics_rgb_ir.py",
    "tests/calib/test_internal.py",
    "tests/calib/test_intrinsics.py",
    "tests/calib/test_network_calibration.py",
    "tests/calib/test_planar_target.py",
    "tests/calib/test_pose_chain.py",
    "tests/calib/test_registration.py",
    "tests/fusion/test_cloud.py",
    "tests/fusion/test_floor_file.py",
    "tests/fusion/test_icp.py",
    "tests/fusion/test_measure.py",
    "tests/fusion/test_mesh.py",
    "tests/hardware/test_sim_device.py",
    "tests/planner/test_prediction.py",
    "tests/kinectnet/test_network.py",
    "tests/kinectnet/test_scan_capture.py",
    "tests/scenes/test_vehicles.py",
    "tests/sim/test_depth.py",
    "tests/sim/test_geometry.py",
    "tests/sim/test_interference.py",
    "tests/sim/test_matching.py",
    "tests/sim/test_noise.py",
)

HEADROOM = 1.25     # a bound should hold the worst seed with this factor to spare
TIGHT = 0.9         # a bound the worst seed uses more of than this is flagged

_OPS = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">="}
_NUMERIC_CALLS = {"float", "int", "abs", "float64", "float32", "float16", "int64", "int32", "int16", "int8",
                  "uint64", "uint32", "uint16", "uint8", "intp", "bool_"}


def _number(node) -> float | None:
    """The value of an expression made of numbers only (as pytest prints them), else None."""
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return float(node.value)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        v = _number(node.operand)
        return None if v is None else (-v if isinstance(node.op, ast.USub) else v)
    if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub, ast.Mult, ast.Div)):
        a, b = _number(node.left), _number(node.right)
        if a is None or b is None:
            return None
        if isinstance(node.op, ast.Add):
            return a + b
        if isinstance(node.op, ast.Sub):
            return a - b
        if isinstance(node.op, ast.Mult):
            return a * b
        return a / b if b != 0 else None
    if isinstance(node, ast.Call) and len(node.args) == 1 and not node.keywords:
        f = node.func
        name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else None
        if name in _NUMERIC_CALLS:
            v = _number(node.args[0])
            return None if v is None else (abs(v) if name == "abs" else v)
    return None


def comparisons(expl: str) -> list[tuple[float, str, float]]:
    """The comparisons of two numbers in an assert's explanation (its first line, as pytest
    prints it: ``(np.float64(0.43) <= 0.5 and 3.9 <= 8.0)``), in order: (left, op, right)."""
    tree = None
    # the first line holds the comparison; a compound one (``a and b``) goes on over the lines
    # that do not begin with "+" (those say where each value came from)
    lines = [ln for ln in expl.splitlines() if ln.strip() and not ln.lstrip().startswith("+")]
    for text in (expl.split("\n", 1)[0], " ".join(ln.strip() for ln in lines)):
        try:
            tree = ast.parse(text.strip(), mode="eval")
            break
        except SyntaxError:
            continue
    if tree is None:
        return []
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare):
            terms = [node.left] + list(node.comparators)
            for op, lhs, rhs in zip(node.ops, terms[:-1], terms[1:]):
                a, b = _number(lhs), _number(rhs)
                if type(op) in _OPS and a is not None and b is not None and math.isfinite(a) and math.isfinite(b):
                    out.append((a, _OPS[type(op)], b))
    return out


def load_records(folder: Path) -> list[dict]:
    """Every record of every offset under ``folder`` (``offset-K/margins-*.jsonl``)."""
    recs = []
    for f in sorted(folder.glob("offset-*/margins-*.jsonl")):
        for line in f.read_text(encoding="utf-8").splitlines():
            if line.strip():
                recs.append(json.loads(line))
    return recs


def spread(records: list[dict]) -> list[dict]:
    """One row per compared pair of numbers: its values per offset, which side is the bound (the
    side no seed moves), and how much of the bound the worst seed uses."""
    seen = defaultdict(lambda: defaultdict(int))     # (offset, nodeid, lineno) → occurrences so far
    rows: dict = {}
    for r in records:
        key0 = (r["nodeid"], r["lineno"])
        k = seen[r["offset"]][key0]
        seen[r["offset"]][key0] += 1
        for j, (a, op, b) in enumerate(comparisons(r["expl"])):
            key = (r["nodeid"], r["lineno"], k, j)
            row = rows.setdefault(key, {"nodeid": r["nodeid"], "lineno": r["lineno"], "occurrence": k,
                                        "index": j, "orig": r["orig"], "op": op, "values": {}, "failed": set()})
            row["values"][r["offset"]] = (a, b)
            if r.get("failed"):
                row["failed"].add(r["offset"])
    out = []
    for row in rows.values():
        vals = row["values"]
        lefts = {v[0] for v in vals.values()}
        rights = {v[1] for v in vals.values()}
        upper = row["op"] in ("<", "<=")
        if len(rights) == 1 and len(lefts) > 1:
            bound_side, bound = "right", next(iter(rights))
            measured = [v[0] for v in vals.values()]
            is_upper = upper
        elif len(lefts) == 1 and len(rights) > 1:
            bound_side, bound = "left", next(iter(lefts))
            measured = [v[1] for v in vals.values()]
            is_upper = not upper
        elif len(lefts) == 1 and len(rights) == 1:
            bound_side, bound = "constant", next(iter(rights))
            measured = [next(iter(lefts))]
            is_upper = upper
        else:
            bound_side, bound, measured, is_upper = "both vary", None, [v[0] for v in vals.values()], upper
        use, share = None, False
        if bound is not None and not is_upper and 0.5 <= bound < 1 and all(0 <= m <= 1 for m in measured):
            # a share that must reach a floor (≥ 95 % within 3σ): what counts is the part it may
            # miss, 1 − share, against the 1 − bound allowed
            share = True
            use = max((1 - m) / (1 - bound) for m in measured)
        elif bound is not None and bound > 0 and all(m > 0 for m in measured):
            use = max(m / bound for m in measured) if is_upper else max(bound / m for m in measured)
        elif bound is None:
            # a measured figure against another (method A beats method B): the worst seed's ratio
            ratios = [(a / b if upper else b / a) for a, b in vals.values() if a > 0 and b > 0]
            use = max(ratios) if len(ratios) == len(vals) else None
        out.append({**row, "failed": sorted(row["failed"]), "bound_side": bound_side, "bound": bound,
                    "upper": is_upper, "share": share, "measured_min": min(measured), "measured_max": max(measured),
                    "at_own_seed": (vals[0][0] if bound_side in ("right", "constant", "both vary") else vals[0][1])
                    if 0 in vals else None, "offsets": len(vals), "worst_use": use})
    return sorted(out, key=lambda r: (r["nodeid"], r["lineno"], r["occurrence"], r["index"]))


def _fmt(x) -> str:
    if x is None:
        return "—"
    if x == 0 or 1e-3 <= abs(x) < 1e5:
        return f"{x:.4g}"
    return f"{x:.3e}"


def table(rows: list[dict], only_statistical: bool = True) -> str:
    """The Markdown table: rows whose value moves with the seed (or that failed, or that use more
    than :data:`TIGHT` of their bound on the one seed they ran)."""
    head = ("| test | line | assert | bound | own seed | min … max over seeds | worst use | needs | |\n"
            "|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        moves = r["measured_min"] != r["measured_max"]
        tight = r["worst_use"] is not None and r["worst_use"] > TIGHT
        if only_statistical and not (moves or r["failed"] or tight):
            continue
        needs = None
        if r["bound"] is not None and r["worst_use"] is not None:
            if r["share"]:
                needs = 1 - (1 - r["measured_min"]) * HEADROOM
            else:
                needs = r["measured_max"] * HEADROOM if r["upper"] else r["measured_min"] / HEADROOM
        flag = "FAILED on offsets " + ",".join(map(str, r["failed"])) if r["failed"] else \
            ("tight" if moves and r["worst_use"] is not None and r["worst_use"] * HEADROOM > 1 else "")
        test = r["nodeid"].split("::", 1)[-1]
        orig = r["orig"].replace("|", "\\|").replace("\n", " ")
        if len(orig) > 70:
            orig = orig[:67] + "..."
        occ = f" #{r['occurrence']}" if r["occurrence"] else ""
        lines.append(f"| {r['nodeid'].split('::')[0].removeprefix('tests/')}::{test} | {r['lineno']}{occ} | `{orig}` "
                     f""
                     f"| {r['op'] if r['bound_side'] in ('right', 'constant') else ''} {_fmt(r['bound'])} | "
                     f"{_fmt(r['at_own_seed'])} "
                     f"| {_fmt(r['measured_min'])} … {_fmt(r['measured_max'])} ({r['offsets']}) "
                     f"| {_fmt(r['worst_use'])} | {_fmt(needs)} | {flag} |")
    return "\n".join(lines)


def parse_offsets(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-", 1)
            out.extend(range(int(a), int(b) + 1))
        elif part.strip():
            out.append(int(part))
    if not out or min(out) < 0:
        raise SystemExit(f"--offsets: expected offsets ≥ 0 such as 0-10 or 0,3,5, found {text!r}")
    return out


def run_offset(offset: int, modules, out: Path, workers: int) -> tuple[int, float]:
    """Run ``modules`` with seed offset ``offset``, recording into ``out/offset-<offset>``."""
    folder = out / f"offset-{offset}"
    folder.mkdir(parents=True, exist_ok=True)
    for f in folder.glob("margins-*.jsonl"):
        f.unlink()
    env = dict(os.environ, KINECTNET_SEED_OFFSET=str(offset), KINECTNET_MARGINS=str(folder))
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--no-header"]
    if workers > 1:
        cmd += ["-n", str(workers), "--dist", "loadfile"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd + list(modules), cwd=ROOT, env=env, capture_output=True, text=True)
    (folder / "pytest.log").write_text(proc.stdout + proc.stderr, encoding="utf-8")
    return proc.returncode, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--offsets", default="0-10", help="seed offsets to run (0 = the suite's own seeds); default 0-10")
    ap.add_argument("--modules", nargs="+", default=list(STATISTICAL_MODULES),
                    help="test modules (default: the statistical ones)")
    ap.add_argument("--workers", type=int, default=2, help="pytest-xdist workers per run (default 2)")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "seed_spread", help="folder of records and tables")
    ap.add_argument("--tabulate", type=Path, help="only tabulate the records already in this folder")
    ap.add_argument("--all", action="store_true", help="list every comparison, not only those a seed moves")
    args = ap.parse_args(argv)
    out = args.tabulate or args.out
    if not args.tabulate:
        for off in parse_offsets(args.offsets):
            rc, dt = run_offset(off, args.modules, out, args.workers)
            print(f"offset {off}: pytest exit {rc} in {dt:.0f} s", flush=True)
    rows = spread(load_records(out))
    md = table(rows, only_statistical=not args.all)
    out.mkdir(parents=True, exist_ok=True)
    (out / "spread.json").write_text(json.dumps(rows, indent=1, default=list), encoding="utf-8")
    (out / "spread.md").write_text(md + "\n", encoding="utf-8")
    print(md)
    print(f"\n{len(rows)} comparisons recorded; the table lists those a seed moves, that failed, or that use "
          f"> {TIGHT:.0%} of their bound; 'needs' is the worst seed with {HEADROOM - 1:.0%} to spare "
          f"(written to {out / 'spread.md'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
