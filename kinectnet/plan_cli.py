"""``kinectnet plan``: analyse a layout, or search for one (the command line's planning part).

    kinectnet plan --rig RIG.yaml --vehicle car [--compare OTHER] [--out DIR] [--trials 3] [--no-predict]
    kinectnet plan search --vehicle car --sensors 5 [--height 1.0] [--area X0 X1 Y0 Y1]
                          [--workers N | --serial | --scheduler ADDRESS] [--confirm] [--out DIR]

Exit status: 0 the layout (the search's winner) meets every constraint; 1 it misses one (the
report, written all the same, lists them); 2 bad input (one line naming the flag or file).
Every flag is checked before any work starts.
"""
from __future__ import annotations

import math
import os
import sys

from kinectnet.errors import UsageError

__all__ = ["add_plan_parser"]

#: The search's flags with a default (the analysis refuses any other value: it takes --rig's layout as it is).
_SEARCH_DEFAULTS = {"height": [1.0], "pitch": (0.0, 0.0), "area": (-6.0, 6.0, -4.0, 0.0)}


def add_plan_parser(sub) -> None:
    """Add ``plan`` (and ``plan search``) to the command line's sub-parsers."""
    from kinectnet.arg_types import positive_float, positive_int, seed
    from planner.analysis import OVERLAP_WANTED_M, SAMPLE_SPACING_M, WORKING_RANGE_M
    pl = sub.add_parser(
        "plan", help="plan a sensor layout: coverage, ranges, overlaps, calibratable pairs, interference, "
                     "predicted errors; or search for the best layout",
        description="Without an action: analyse the layout of --rig around --vehicle and write its report "
                    "(report.md, plan.json, pictures) to --out. With 'search': search sensor positions and "
                    "orientations for the layout with the best coverage that meets the constraints, evaluating "
                    "candidates in parallel on Dask (a local cluster by default, --scheduler for an existing one).")
    pl.add_argument("action", nargs="?", choices=("search",), help="search for a layout instead of analysing one")
    pl.add_argument("--rig", help="analysis: the layout: 'paper', a rig YAML or a layout YAML (docs/planning.md)")
    pl.add_argument("--vehicle", default="car", help="car, van, or a mesh file (x along the vehicle, z up; "
                                                     "units: --mesh-units)")
    pl.add_argument("--mesh-units", choices=("m", "cm", "mm"), default="m",
                    help="the --vehicle mesh file's length unit (default: m); a mesh whose size is no vehicle's "
                         "(0.5–20 m long) in it is refused with the units that fit")
    pl.add_argument("--out", metavar="DIR", help="write the report, JSON and pictures here")
    pl.add_argument("--range", nargs=2, type=positive_float, default=WORKING_RANGE_M, metavar=("NEAR", "FAR"),
                    help=f"working range of depth, m (default: {WORKING_RANGE_M[0]:g} {WORKING_RANGE_M[1]:g})")
    pl.add_argument("--overlap", nargs=2, type=float, default=OVERLAP_WANTED_M, metavar=("MIN", "MAX"),
                    help=f"overlap wanted between calibrated pairs, m (default: {OVERLAP_WANTED_M[0]:g} "
                         f"{OVERLAP_WANTED_M[1]:g})")
    pl.add_argument("--spacing", type=positive_float, default=None,
                    help=f"surface sample spacing, m (default: {SAMPLE_SPACING_M:g} analysis, 0.05 search)")
    pl.add_argument("--trials", type=positive_int, default=3, help="analysis: noise trials of the predicted errors")
    pl.add_argument("--min-coverage", type=float, default=None, metavar="PERCENT",
                    help="analysis: the coverage wanted, %% of the surface; less is a missed constraint")
    pl.add_argument("--no-predict", action="store_true",
                    help="analysis: skip the predicted errors (≈ 5 s to set up, then ≈ 3 s a trial)")
    pl.add_argument("--seed", type=seed, default=0, help="seeds the prediction and the search")
    # search
    pl.add_argument("--sensors", type=int, help="search: the sensor budget (≥ 2)")
    pl.add_argument("--height", nargs="+", type=positive_float, default=_SEARCH_DEFAULTS["height"], metavar="M",
                    help="search: mounting height, m, or a range LOW HIGH (default: 1.0, the paper's)")
    pl.add_argument("--pitch", nargs=2, type=float, default=_SEARCH_DEFAULTS["pitch"], metavar=("LOW", "HIGH"),
                    help="search: range of the optical axis's elevation, degrees (default: 0 0, level)")
    pl.add_argument("--area", nargs=4, type=float, default=_SEARCH_DEFAULTS["area"],
                    metavar=("X_MIN", "X_MAX", "Y_MIN", "Y_MAX"),
                    help="search: floor area where sensors may stand, world m (default: -6 6 -4 0, the −y side "
                         "and beyond the ends)")
    pl.add_argument("--max-slots", type=positive_int, default=None, metavar="N",
                    help="search: at most N time slots for the projectors (default: any number)")
    pl.add_argument("--population", type=positive_int, default=48, help="search: candidates per generation")
    pl.add_argument("--generations", type=positive_int, default=12, help="search: generations")
    g = pl.add_mutually_exclusive_group()
    g.add_argument("--workers", type=positive_int, default=None,
                   help="search: evaluate on a local Dask cluster of N workers (default: serial on a machine of "
                        f"≤ {SERIAL_CORES} cores, where the cluster is slower, else {DEFAULT_WORKERS} workers)")
    g.add_argument("--scheduler", metavar="ADDRESS", help="search: an existing Dask scheduler (tcp://host:8786)")
    g.add_argument("--serial", action="store_true", help="search: evaluate in this process, no Dask")
    pl.add_argument("--compare", default=None, metavar="RIG",
                    help="analysis: a second layout (built-in rig name, rig or layout YAML) analysed beside --rig and "
                         "compared with it in a table; search: a layout to compare the winner with (default: paper; "
                         "'none' to skip)")
    pl.add_argument("--confirm", action="store_true",
                    help="search: render the winner's (and the compared layout's) scan with the full simulation")
    pl.add_argument("--overwrite", action="store_true",
                    help="replace --out if it holds an earlier plan (a folder kinectnet wrote, holding nothing else)")
    pl.set_defaults(func=_cmd_plan)


#: On this many cores or fewer a local Dask cluster evaluates slower than one process
#: (bench/bench_plan.py: a serial evaluation already uses every core through Dr.Jit's threads).
SERIAL_CORES = 2
DEFAULT_WORKERS = 2


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:                     # not on Linux
        return os.cpu_count() or 1


def _bounds(flag: str, values, lo_limit: float | None = None, hi_limit: float | None = None, what: str = "") -> None:
    """``flag LOW HIGH``: finite, LOW ≤ HIGH, inside the open limits; else a UsageError naming it."""
    shown = " ".join(f"{v:g}" for v in values)
    if not all(math.isfinite(v) for v in values):
        raise UsageError(f"{flag} {shown}: expected finite numbers, found {shown}")
    if values[0] > values[-1]:
        raise UsageError(f"{flag} {shown}: expected LOW ≤ HIGH, found {values[0]:g} > {values[-1]:g}")
    for v in values:
        if (lo_limit is not None and v <= lo_limit) or (hi_limit is not None and v >= hi_limit):
            raise UsageError(f"{flag} {shown}: expected values {what}, found {v:g}")


def _check_common(args) -> None:
    """Flags both modes take, checked before any work."""
    _bounds("--range", args.range, 0.0, None, "> 0 m")
    if args.range[0] == args.range[1]:
        raise UsageError(f"--range {args.range[0]:g} {args.range[1]:g}: expected NEAR < FAR, found an empty range")
    _bounds("--overlap", args.overlap, None, None)
    if args.overlap[0] < 0:
        raise UsageError(f"--overlap {args.overlap[0]:g} {args.overlap[1]:g}: expected sizes ≥ 0 m, found "
                         f"{args.overlap[0]:g}")


def _progress(total: int, desc: str):
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit="step", file=sys.stderr, leave=False, dynamic_ncols=True)


def _inputs(args) -> list:
    """The plan's input files (a rig or layout file, a vehicle mesh): never replaced by --out."""
    from kinectnet.arg_types import file_inputs
    return file_inputs(args.rig, args.vehicle, args.compare)


def _check_out(args):
    """The output policy (calib.output_policy) before the work, not after it."""
    if args.out:
        from calib.errors import KinectnetError
        from calib.output_policy import prepare_out_dir
        try:
            prepare_out_dir(args.out, overwrite=args.overwrite, inputs=_inputs(args), marker_kind="plan")
        except KinectnetError as e:
            raise type(e)(f"--out: {e}") from e


def _cmd_plan(args) -> int:
    if args.action == "search":
        return _cmd_plan_search(args)
    if not args.rig:
        raise UsageError("plan: expected --rig (the layout to analyse: 'paper', a rig YAML or a layout YAML), "
                             "or the action 'search'")
    if args.sensors is not None:
        raise UsageError("plan: --sensors is the search's budget; use `kinectnet plan search --sensors N`")
    search_only = [f"--{k}" for k, v in _SEARCH_DEFAULTS.items() if list(getattr(args, k)) != list(v)]
    search_only += [f for f, v in (("--max-slots", args.max_slots is not None), ("--workers", args.workers is not None),
                                   ("--scheduler", args.scheduler is not None), ("--confirm", args.confirm)) if v]
    if search_only:
        raise UsageError(f"plan: {', '.join(search_only)} appl{'ies' if len(search_only) == 1 else 'y'} to "
                         f"`kinectnet plan search` only (the analysis takes the layout of --rig as it is)")
    _check_common(args)
    if args.min_coverage is not None and not 0 <= args.min_coverage <= 100:
        raise UsageError(f"--min-coverage {args.min_coverage:g}: expected a percentage 0–100, found "
                         f"{args.min_coverage:g}")
    _check_out(args)
    from scenes.rigs import get_rig
    from planner.analysis import SAMPLE_SPACING_M, analyse_layout, vehicle_geometry
    from planner.report import format_analysis, format_comparison, format_prediction, write_plan

    rig = get_rig(args.rig)
    # the compared layout is read before any work too: a bad --compare fails in a second, not after A's analysis
    other = get_rig(args.compare) if args.compare not in (None, "none") else None
    vg = vehicle_geometry(args.vehicle, args.spacing or SAMPLE_SPACING_M, mesh_units=args.mesh_units)
    min_cov = None if args.min_coverage is None else args.min_coverage / 100
    an = analyse_layout(rig, vg, tuple(args.range), tuple(args.overlap), min_coverage=min_cov)
    print(format_analysis(an))
    pred = _predict(args, an)
    if pred is not None:
        print(format_prediction(pred, an))
    compared = None
    if other is not None:
        # the same samples, range, overlap band and coverage wanted: the two differ by their layouts alone
        an_b = analyse_layout(other, vg, tuple(args.range), tuple(args.overlap), min_coverage=min_cov)
        pred_b = _predict(args, an_b, f"'{args.compare}'") if pred is not None else None
        compared = (an_b, pred_b, (args.rig, args.compare))
        print(format_comparison(an, an_b, pred, pred_b, compared[2]))
    if args.out:
        paths = write_plan(args.out, an, pred, overwrite=args.overwrite, inputs=_inputs(args), compared=compared)
        print(f"plan written to {args.out}: " + ", ".join(p.name for p in paths.values()))
    return 0 if an.meets_every_constraint else 1


def _predict(args, an, what: str = ""):
    """The predicted errors of ``an`` (None with --no-predict, or when a sensor is not linked: said so)."""
    if args.no_predict:
        return None
    if an.unlinked:
        print(f"(no predicted errors{' for ' + what if what else ''}: sensors {an.unlinked} are not linked to "
              f"the reference)\n")
        return None
    from planner.prediction import predict_errors
    bar = _progress(args.trials, "predicting errors" + (f" for {what}" if what else ""))
    pred = predict_errors(an, trials=args.trials, seed=args.seed, progress=lambda p: bar.update(1))
    bar.close()
    return pred


def _cmd_plan_search(args) -> int:
    from planner.analysis import analyse_layout
    from planner.errors import LayoutError
    from planner.search import (MAX_PITCH_DEG, SEARCH_SPACING_M, SearchConstraints, SearchProblem, check_floor_area,
                                distinct_alternatives, evaluations, search_layouts)
    from planner.report import INFEASIBLE_LAYOUT, format_alternatives, format_analysis, format_search, write_search

    if args.sensors is None:
        raise UsageError("plan search: expected --sensors N, the sensor budget (the paper uses 5)")
    if args.rig:
        raise UsageError("plan search: --rig is for analysing a layout; the search places the sensors itself "
                             "(compare with a layout via --compare)")
    if len(args.height) not in (1, 2):
        raise UsageError(f"plan search: --height takes one height or LOW HIGH, found {len(args.height)} values")
    if args.min_coverage is not None:
        raise UsageError("plan search: --min-coverage is the analysis's; the search takes the best coverage it finds")
    _bounds("--height", args.height)
    _bounds("--pitch", args.pitch, -MAX_PITCH_DEG, MAX_PITCH_DEG,
            f"within ±{MAX_PITCH_DEG:g}° (a Kinect looking straight up or down has no yaw)")
    x0, x1, y0, y1 = args.area
    if not all(math.isfinite(v) for v in args.area) or not (x0 < x1 and y0 < y1):
        raise UsageError(f"--area {x0:g} {x1:g} {y0:g} {y1:g}: expected X_MIN < X_MAX and Y_MIN < Y_MAX (world m), "
                         f"found " + ("x" if not x0 < x1 else "y") + " bounds in the wrong order or equal")
    _check_common(args)
    _check_out(args)
    height = (args.height[0], args.height[-1])
    try:
        constraints = SearchConstraints(args.sensors, height, tuple(args.pitch), tuple(args.area),
                                        tuple(args.range), tuple(args.overlap), max_slots=args.max_slots)
    except LayoutError as e:
        raise UsageError(f"plan search: {e}") from e
    problem = SearchProblem(str(args.vehicle), constraints, args.spacing or SEARCH_SPACING_M, args.mesh_units)
    vg = problem.geometry()                       # a bad vehicle fails here, before any worker starts
    try:
        check_floor_area(problem)
    except LayoutError as e:
        raise UsageError(f"--area {x0:g} {x1:g} {y0:g} {y1:g}: {str(e).removeprefix('floor_area_m: ')}") from e
    client = None
    evaluate = None
    workers = args.workers
    if not args.serial and not args.scheduler and workers is None:
        if _cores() <= SERIAL_CORES:
            print(f"evaluating serially in this process: on {_cores()} cores a local Dask cluster is slower "
                  f"(bench/bench_plan.py); --workers N starts one all the same", file=sys.stderr)
        else:
            workers = DEFAULT_WORKERS
    if args.scheduler or workers is not None:
        from planner.dask_search import connect, dask_evaluator, local_client
        client = connect(args.scheduler) if args.scheduler else local_client(workers)
        where = args.scheduler or f"a local Dask cluster of {workers} workers"
        print(f"evaluating on {where}", file=sys.stderr)
        evaluate = dask_evaluator(client, problem)
    bar = _progress(evaluations(args.population, args.generations), "searching layouts")
    try:
        result = search_layouts(problem, evaluate, args.population, args.generations, args.seed,
                                progress=lambda p: bar.update(p.done - bar.n))
    finally:
        bar.close()
        if client is not None:
            cluster = getattr(client, "cluster", None)
            client.close()
            if cluster is not None and not args.scheduler:
                cluster.close()
    best = _analyse_searched(result.mounts(), "searched", vg, constraints)
    baseline = None
    compare = "paper" if args.compare is None else args.compare
    if compare != "none":
        from scenes.rigs import get_rig
        baseline = analyse_layout(get_rig(compare), vg, constraints.range_m, constraints.overlap_m)
    confirmed = confirmed_base = None
    if args.confirm:
        from planner.dask_search import confirm_layout
        print("confirming with the full simulation…", file=sys.stderr)
        confirmed = confirm_layout(best.rig, vg, constraints.range_m, seed=args.seed)
        if baseline is not None:
            confirmed_base = confirm_layout(baseline.rig, vg, constraints.range_m, seed=args.seed)
    # the next best layouts that differ meaningfully, each analysed as its file holds it
    alternatives = distinct_alternatives(result)
    alt_analyses = {alt.rank: _analyse_searched(alt.mounts, f"alternative {alt.rank}", vg, constraints)
                    for alt in alternatives[1:]}
    text = (format_search(result, best, baseline, confirmed, confirmed_base) + "\n" + format_analysis(best)
            + "\n" + format_alternatives(alternatives, alt_analyses, result.evaluated, best))
    print(text)
    if args.out:
        paths = write_search(args.out, result, best, text, overwrite=args.overwrite, inputs=_inputs(args),
                             alternatives=alternatives, alternative_analyses=alt_analyses)
        print(f"search written to {args.out}: " + ", ".join(p.name for p in paths.values()))
        if not result.best.feasible:
            print(f"no layout met every constraint: the nearest is {args.out}/{INFEASIBLE_LAYOUT}, not layout.yaml")
    return 0 if result.best.feasible else 1


def _analyse_searched(mounts, name: str, vg, constraints):
    """The analysis of a searched layout as its file holds it (rounded to 1 mm and 0.1°: what is
    analysed, reported and written is one layout; the middle sensor its reference), its verdict
    holding the search's own constraints too (floor area, height, pitch, slots …)."""
    from planner.analysis import analyse_layout
    from planner.search import add_search_constraints
    from scenes.layout_file import rig_from_mounts, rounded_mounts
    mounts = rounded_mounts(mounts)
    rig = rig_from_mounts(mounts, mounts[len(mounts) // 2].name, name=name)
    return add_search_constraints(analyse_layout(rig, vg, constraints.range_m, constraints.overlap_m), constraints)
