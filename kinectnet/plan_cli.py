"""``kinectnet plan``: analyse a layout, or search for one (the command line's planning part).

    kinectnet plan --rig RIG.yaml --vehicle car [--out DIR] [--trials 3] [--no-predict]
    kinectnet plan search --vehicle car --sensors 5 [--height 1.0] [--area X0 X1 Y0 Y1]
                          [--workers 2 | --serial | --scheduler ADDRESS] [--confirm] [--out DIR]
"""
from __future__ import annotations

import sys
from kinectnet.errors import UsageError

__all__ = ["add_plan_parser"]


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
    pl.add_argument("--vehicle", default="car", help="car, van, or a mesh file (metres, x along the vehicle, z up)")
    pl.add_argument("--out", metavar="DIR", help="write the report, JSON and pictures here")
    pl.add_argument("--range", nargs=2, type=positive_float, default=WORKING_RANGE_M, metavar=("NEAR", "FAR"),
                    help=f"working range of depth, m (default: {WORKING_RANGE_M[0]:g} {WORKING_RANGE_M[1]:g})")
    pl.add_argument("--overlap", nargs=2, type=float, default=OVERLAP_WANTED_M, metavar=("MIN", "MAX"),
                    help=f"overlap wanted between calibrated pairs, m (default: {OVERLAP_WANTED_M[0]:g} "
                         f"{OVERLAP_WANTED_M[1]:g})")
    pl.add_argument("--spacing", type=positive_float, default=None,
                    help=f"surface sample spacing, m (default: {SAMPLE_SPACING_M:g} analysis, 0.05 search)")
    pl.add_argument("--trials", type=positive_int, default=3, help="analysis: noise trials of the predicted errors")
    pl.add_argument("--no-predict", action="store_true",
                    help="analysis: skip the predicted errors (≈ 5 s to set up, then ≈ 3 s a trial)")
    pl.add_argument("--seed", type=seed, default=0, help="seeds the prediction and the search")
    # search
    pl.add_argument("--sensors", type=int, help="search: the sensor budget (≥ 2)")
    pl.add_argument("--height", nargs="+", type=positive_float, default=[1.0], metavar="M",
                    help="search: mounting height, m, or a range LOW HIGH (default: 1.0, the paper's)")
    pl.add_argument("--pitch", nargs=2, type=float, default=(0.0, 0.0), metavar=("LOW", "HIGH"),
                    help="search: range of the optical axis's elevation, degrees (default: 0 0, level)")
    pl.add_argument("--area", nargs=4, type=float, default=(-6.0, 6.0, -4.0, 0.0),
                    metavar=("X_MIN", "X_MAX", "Y_MIN", "Y_MAX"),
                    help="search: floor area where sensors may stand, world m (default: -6 6 -4 0, the −y side "
                         "and beyond the ends)")
    pl.add_argument("--max-slots", type=positive_int, default=None, metavar="N",
                    help="search: at most N time slots for the projectors (default: any number)")
    pl.add_argument("--population", type=positive_int, default=48, help="search: candidates per generation")
    pl.add_argument("--generations", type=positive_int, default=12, help="search: generations")
    g = pl.add_mutually_exclusive_group()
    g.add_argument("--workers", type=positive_int, default=2, help="search: local Dask cluster workers (default: 2)")
    g.add_argument("--scheduler", metavar="ADDRESS", help="search: an existing Dask scheduler (tcp://host:8786)")
    g.add_argument("--serial", action="store_true", help="search: evaluate in this process, no Dask")
    pl.add_argument("--compare", default="paper", metavar="RIG",
                    help="search: a layout to compare the winner with (default: paper; 'none' to skip)")
    pl.add_argument("--confirm", action="store_true",
                    help="search: render the winner's (and the compared layout's) scan with the full simulation")
    pl.add_argument("--overwrite", action="store_true",
                    help="replace --out if it holds an earlier plan (a folder kinectnet wrote, holding nothing else)")
    pl.set_defaults(func=_cmd_plan)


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
        from calib.output_policy import prepare_out_dir
        prepare_out_dir(args.out, overwrite=args.overwrite, inputs=_inputs(args), marker_kind="plan")


def _cmd_plan(args) -> int:
    if args.action == "search":
        return _cmd_plan_search(args)
    if not args.rig:
        raise UsageError("plan: expected --rig (the layout to analyse: 'paper', a rig YAML or a layout YAML), "
                             "or the action 'search'")
    if args.sensors is not None:
        raise UsageError("plan: --sensors is the search's budget; use `kinectnet plan search --sensors N`")
    _check_out(args)
    from scenes.rigs import get_rig
    from planner.analysis import SAMPLE_SPACING_M, analyse_layout, vehicle_geometry
    from planner.report import format_analysis, format_prediction, write_plan

    rig = get_rig(args.rig)
    vg = vehicle_geometry(args.vehicle, args.spacing or SAMPLE_SPACING_M)
    an = analyse_layout(rig, vg, tuple(args.range), tuple(args.overlap))
    print(format_analysis(an))
    pred = None
    if not args.no_predict:
        if an.unlinked:
            print(f"(no predicted errors: sensors {an.unlinked} are not linked to the reference)\n")
        else:
            from planner.prediction import predict_errors
            bar = _progress(args.trials, "predicting errors")
            pred = predict_errors(an, trials=args.trials, seed=args.seed, progress=lambda p: bar.update(1))
            bar.close()
            print(format_prediction(pred))
    if args.out:
        paths = write_plan(args.out, an, pred, overwrite=args.overwrite, inputs=_inputs(args))
        print(f"plan written to {args.out}: " + ", ".join(p.name for p in paths.values()))
    return 0


def _cmd_plan_search(args) -> int:
    from planner.analysis import analyse_layout
    from planner.search import SEARCH_SPACING_M, SearchConstraints, SearchProblem, evaluations, search_layouts
    from scenes.layout_file import rig_from_mounts
    from planner.report import format_analysis, format_search, write_search

    if args.sensors is None:
        raise UsageError("plan search: expected --sensors N, the sensor budget (the paper uses 5)")
    if args.rig:
        raise UsageError("plan search: --rig is for analysing a layout; the search places the sensors itself "
                             "(compare with a layout via --compare)")
    if len(args.height) not in (1, 2):
        raise UsageError(f"plan search: --height takes one height or LOW HIGH, found {len(args.height)} values")
    _check_out(args)
    height = (args.height[0], args.height[-1])
    constraints = SearchConstraints(args.sensors, height, tuple(args.pitch), tuple(args.area), tuple(args.range),
                                    tuple(args.overlap), max_slots=args.max_slots)
    problem = SearchProblem(str(args.vehicle), constraints, args.spacing or SEARCH_SPACING_M)
    vg = problem.geometry()                       # a bad vehicle fails here, before any worker starts
    client = None
    evaluate = None
    if not args.serial:
        from planner.dask_search import connect, dask_evaluator, local_client
        client = connect(args.scheduler) if args.scheduler else local_client(args.workers)
        where = args.scheduler or f"a local Dask cluster of {args.workers} workers"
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
    mounts = result.mounts()
    rig = rig_from_mounts(mounts, mounts[len(mounts) // 2].name, name="searched")
    best = analyse_layout(rig, vg, constraints.range_m, constraints.overlap_m)
    baseline = None
    if args.compare and args.compare != "none":
        from scenes.rigs import get_rig
        baseline = analyse_layout(get_rig(args.compare), vg, constraints.range_m, constraints.overlap_m)
    confirmed = confirmed_base = None
    if args.confirm:
        from planner.dask_search import confirm_layout
        print("confirming with the full simulation…", file=sys.stderr)
        confirmed = confirm_layout(rig, vg, constraints.range_m, seed=args.seed)
        if baseline is not None:
            confirmed_base = confirm_layout(baseline.rig, vg, constraints.range_m, seed=args.seed)
    text = format_search(result, best, baseline, confirmed, confirmed_base) + "\n" + format_analysis(best)
    print(text)
    if args.out:
        paths = write_search(args.out, result, best, text, overwrite=args.overwrite, inputs=_inputs(args))
        print(f"search written to {args.out}: " + ", ".join(p.name for p in paths.values()))
    return 0 if result.best.feasible else 1
