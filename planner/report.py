"""The planner's report: a layout's analysis (and its predicted errors) as text, JSON and pictures,
and a search's outcome with the layout it found.

Everything printed is also in ``report.md`` beside the PNGs and ``plan.json`` (the same figures
as numbers). A plan folder is written whole or not at all (files atomically, the folder created
first), so an interrupted run leaves what it finished.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from calib.atomic import atomic_write_json, atomic_write_text
from calib.output_folder import PartialFolderWriter
from calib.rig_yaml import save_rig
from calib.tables import Table
from planner.analysis import UNREACHABLE_FACES, LayoutAnalysis
from planner.placements import format_placements
from planner.prediction import INTERVAL_SHARE, QUANTITIES
from planner.search import ALTERNATIVES, MIN_ANGLE_DEG, MIN_POSITION_M, layout_distance
from scenes.layout_file import save_layout

__all__ = ["format_analysis", "format_verdict", "format_prediction", "format_search", "format_bounds", "write_plan",
           "write_search", "format_alternatives", "alternative_file", "format_comparison"]

#: What a figure the analysis could not work out (a sensor that sees nothing has no depth) reads as.
MISSING = "—"


def _fmt(v: float, spec: str, unit: str) -> str:
    """``v`` formatted with ``spec`` and its unit, or :data:`MISSING` for NaN."""
    return f"{v:{spec}} {unit}" if np.isfinite(v) else MISSING


def format_bounds(lo: float, hi: float, unit: str, sep: str = "–") -> str:
    """A constraint's bounds: "1 m" when both ends are one value, else "0.8–1.6 m" (degrees unspaced)."""
    v = f"{lo:g}" if lo == hi else f"{lo:g}{sep}{hi:g}"
    return f"{v}{'' if unit == '°' else ' '}{unit}"


def format_verdict(an: LayoutAnalysis) -> list[str]:
    """The verdict's lines: "meets every constraint", or every constraint it misses; then what the
    analysis could not check."""
    near, far = an.range_m
    lo, hi = an.overlap_wanted_m
    if an.meets_every_constraint:
        L = ["**Verdict: meets every constraint** (every sensor sees the vehicle within "
             f"{near:g}–{far:g} m and none nearer, every sensor linked to the reference by calibratable pairs "
             f"overlapping {lo:g}–{hi:g} m, no sensor in another's view, the vehicle measurable"
             + (f", coverage ≥ {100 * an.min_coverage:g} %" if an.min_coverage is not None else "") + ")."]
    else:
        n = len(an.problems)
        L = [f"**Verdict: misses {n} constraint{'s' if n > 1 else ''}:**", ""] + [f"- {p}" for p in an.problems]
    if an.notes:
        L += ["", "Not checked: " + "; ".join(an.notes) + "."]
    return L


def _coverage_lines(an: LayoutAnalysis) -> list[str]:
    """The coverage paragraph and its table: per face its area, the area seen, the share of the
    face and of the reachable surface; the unreachable faces (facing the floor) apart."""
    vg = an.vehicle
    reach, area, seen = vg.reachable_area_m2, vg.face_area_m2(), an.face_seen_m2()
    away = [f for f in UNREACHABLE_FACES if f in area]
    L = [f"**Coverage: {100 * an.coverage:.1f} %** of the reachable surface ({reach:.1f} m²: the "
         f"{vg.total_area_m2:.1f} m² that can return depth less {sum(area[f] for f in away):.1f} m² facing the floor, "
         "which no sensor on the floor can see) is seen within range by at least one sensor. By face "
         "(wheels: tyres and arch interiors; the other faces by their normal):", ""]
    rows = [[f, f"{area[f]:.2f} m²", f"{seen[f]:.2f} m²", f"{100 * seen[f] / area[f]:.1f} %",
             f"{100 * seen[f] / reach:.1f} %" if f not in away else "unreachable"] for f in area]
    L += Table("", ["face", "area", "seen in range", "% of the face", "% of the reachable surface"], rows).markdown()
    if vg.wheel_centres_m is None:
        L += ["", "A mesh's wheels are not told apart from its body: its ends and underside include them."]
    return L


def _seen_share(an: LayoutAnalysis, low: int, high: float = np.inf) -> float:
    """The share of the reachable surface's area seen in range by ``low``…``high`` sensors."""
    vg = an.vehicle
    A, c = vg.area_m2[vg.reachable], an.count[vg.reachable]
    return float(A[(c >= low) & (c <= high)].sum() / A.sum())


def format_analysis(an: LayoutAnalysis) -> str:
    """The analysis as Markdown-friendly text: coverage, ranges, overlaps, pairs, interference."""
    vg, near, far = an.vehicle, *an.range_m
    lo, hi = an.overlap_wanted_m
    L = [f"## Layout '{an.rig.name}' around the {vg.name}",
         "",
         f"Vehicle: {vg.length_m * 1e3:.0f} × {vg.width_m * 1e3:.0f} × {vg.height_m * 1e3:.0f} mm (length × width × "
         f"height); {vg.total_area_m2:.1f} m² of surface that can return depth, {len(vg)} samples "
         f"{vg.spacing_m * 100:.0f} cm apart. Working range {near:g}–{far:g} m.",
         "",
         *_coverage_lines(an)]
    counts = [_seen_share(an, k, k) for k in range(4)] + [_seen_share(an, 4)]
    L += ["", "Seen by 0 / 1 / 2 / 3 / ≥ 4 sensors: " + " / ".join(f"{100 * c:.1f} %" for c in counts) + ".", "",
          "**Sensors** (depth z along each optical axis; median and share by depth pixels):", ""]
    rows = [[n, "(" + ", ".join(f"{v:.2f}" for v in r.position_m) + ")", _fmt(r.z_min_m, ".2f", "m"),
             _fmt(r.z_median_m, ".2f", "m"), _fmt(r.z_max_m, ".2f", "m"), f"{100 * r.in_range_share:.0f} %",
             f"{r.area_in_range_m2:.2f} m² ({100 * r.coverage:.1f} %)", f"{r.only_here_m2:.2f} m²",
             _fmt(r.sigma_z_median_mm, ".1f", "mm")] for n, r in an.sensors.items()]
    L += Table("", ["sensor", "position (m)", "nearest", "median", "farthest", "readings in range",
                    "surface seen in range", "only it sees", "median σ(z)"], rows).markdown()
    L += ["", f"**Overlaps** between neighbours (surface both see within range; size = its extent along its "
              f"longest horizontal direction; wanted {lo:g}–{hi:g} m) and where the board can stand:", ""]
    tree = {frozenset(p) for p in an.calibration_pairs}
    rows = []
    for (a, b) in an.neighbour_pairs:
        o, bp = an.overlaps[(a, b)], an.boards[(a, b)]
        ok = "yes" if bp.calibratable else f"no: {bp.why_not}"
        mark = ("yes" + ("" if lo <= o.size_m <= hi else " (size outside the wanted band)")) \
            if frozenset((a, b)) in tree else ""
        rows.append([f"({a}, {b})", f"{o.size_m:.2f} m", f"{o.area_m2:.2f} m²", f"{len(bp.centres)} of {bp.tried}",
                     ok, mark])
    L += Table("", ["pair", "overlap size", "area", "board positions", "calibratable", "calibrated"], rows).markdown()
    L += ["", "Calibration tree from the reference " + an.rig.reference + ": "
          + (", ".join(f"({a}, {b})" for a, b in an.calibration_pairs) or "none")
          + (f"; **not linked: {an.unlinked}**" if an.unlinked else "") + ".", ""]
    L += _placements_lines(an)
    shares = sorted(((v, k) for k, v in an.lit_share.items() if v > 0), reverse=True)
    L += ["**Interference**: share of what one sensor measures that another's projector lights "
          "(pairs ≥ 1 % must not project together):", "",
          ", ".join(f"{b} on {a} {100 * v:.0f} %" for v, (a, b) in shares[:12]) or "none", "",
          "Interfering pairs: " + (", ".join(f"({a}, {b})" for a, b in an.interference_pairs) or "none")
          + ". Time slots: " + " then ".join("[" + ", ".join(s) + "]" for s in an.slots) + ".", ""]
    sig = an.sigma_z_m[np.isfinite(an.sigma_z_m)]
    if len(sig):
        L.append(f"Depth noise σ(z) of the best sensor on each seen point: median {np.median(sig) * 1e3:.1f} mm, "
                 f"90 % below {np.quantile(sig, 0.9) * 1e3:.1f} mm.")
    L += [""] + format_verdict(an)
    return "\n".join(L) + "\n"


def _placements_lines(an: LayoutAnalysis) -> list[str]:
    """The board placements' section (planner.placements), as lines; none without a calibrated pair."""
    text = format_placements(an.board_placements, an.rig)
    return text.split("\n") if text else []


def _cannot_measure(an: LayoutAnalysis | None) -> dict:
    """Quantity → why the analysis says the layout cannot measure it (``measurement_problems``)."""
    out = {}
    for problem in (an.measurement_problems if an is not None else ()):
        for q in QUANTITIES:
            if problem.startswith(f"the {q} cannot be measured"):
                out.setdefault(q, problem.split(": ", 1)[-1])
    return out


def format_prediction(pred, analysis: LayoutAnalysis | None = None) -> str:
    """Predicted errors (``planner.prediction.PredictedErrors``) as a table: per dimension the
    mean error and the interval that holds 80 % of full simulations' outcomes, the RMS and the
    spread over the trials. A dimension the analysis (``analysis``) says the layout cannot
    measure gets that reason and no figure, so the two never disagree."""
    how = ("true sensor poses (the sensors' part alone)" if pred.link_sigma is None else
           f"a calibration error of {pred.link_sigma.translation_mm:g} mm and {pred.link_sigma.rotation_deg:g}° "
           f"(1σ) per calibrated pair")
    share = f"{100 * INTERVAL_SHARE:.0f} %"
    L = [f"**Predicted measurement errors** ({pred.trials} trials of the σ(z) scan; {how}; the interval holds "
         f"{share} of full simulations' outcomes, calibrated against them: docs/planning.md):", ""]
    cannot = _cannot_measure(analysis)
    rows = []
    for q in pred.quantities.values():
        if q.name in cannot:
            rows.append([q.name, f"{q.truth_mm:.0f} mm", MISSING, MISSING, MISSING, MISSING,
                         f"cannot be measured: {cannot[q.name]}"])
            continue
        if q.mean_mm != q.mean_mm:                       # NaN: no trial measured it
            rows.append([q.name, f"{q.truth_mm:.0f} mm", MISSING, MISSING, MISSING, MISSING,
                         f"cannot be measured: no trial measured it ({q.why_failed})"])
            continue
        lo, hi = q.interval_mm
        rows.append([q.name, f"{q.truth_mm:.0f} mm", f"{q.mean_mm:+.1f} mm",
                     f"{lo:+.1f} … {hi:+.1f} mm" if lo == lo else MISSING,
                     f"{q.rms_mm:.1f} mm ({q.rms_percent:.2f} %)", f"{q.sd_mm:.1f} mm",
                     f"{q.failed}: {q.why_failed}" if q.failed else "0"])
    rows += [[q, MISSING, MISSING, MISSING, MISSING, MISSING, "cannot be measured: no true value to compare with (a "
              "mesh file gives no wheel positions)" if q == "wheelbase" else "cannot be measured: no true value"]
             for q in QUANTITIES if q not in pred.quantities]
    L += Table("", ["dimension", "truth", "mean (light simulation)", f"{share} interval (calibrated)", "RMS error",
                    "spread (1σ)", "failed"], rows).markdown()
    return "\n".join(L) + "\n"


def format_search(result, analysis: LayoutAnalysis | None = None, baseline: LayoutAnalysis | None = None,
                  confirmed=None, confirmed_baseline=None) -> str:
    """A search's outcome: the constraints, the winner and why the runner-up lost, and against
    a baseline layout (the paper's) when given."""
    c = result.problem.constraints
    b = result.best
    L = [f"## Layout search: {c.sensors} sensors around the {result.problem.vehicle}", "",
         f"Constraints: mounted at {format_bounds(*c.mount_height_m, 'm')}, pitch "
         f"{format_bounds(*c.pitch_deg, '°', '…')}, on the floor x {c.floor_area_m[0]:g}…{c.floor_area_m[1]:g}, "
         f"y {c.floor_area_m[2]:g}…"
         f"{c.floor_area_m[3]:g} m, depth {c.range_m[0]:g}–{c.range_m[1]:g} m, calibrated overlaps "
         f"{c.overlap_m[0]:g}–{c.overlap_m[1]:g} m"
         + (f", at most {c.max_slots} time slot{'s' if c.max_slots > 1 else ''}" if c.max_slots is not None else "")
         + ".", "",
         f"{result.evaluated} layouts evaluated in {result.seconds:.1f} s "
         f"({result.evaluated / max(result.seconds, 1e-9):.1f} per second); best coverage per generation: "
         + ", ".join("–" if not np.isfinite(v) else f"{100 * v:.1f} %" for v in result.generations) + ".", ""]
    if b.feasible:
        L.append(f"**Best: candidate {b.index}, coverage {100 * b.coverage:.2f} %**, every constraint met.")
    else:
        L.append(f"**No layout met every constraint.** The nearest, candidate {b.index} "
                 f"(coverage {100 * b.coverage:.2f} %), breaks: " + "; ".join(b.violations))
        L += ["", f"Its layout is written as `{INFEASIBLE_LAYOUT}` (and `{INFEASIBLE_RIG}`), not `{LAYOUT}`: it is "
              "no layout to mount; loosen the constraints or give more sensors and search again."]
    L += [""] + Table("", ["sensor", "position (m)", "yaw", "pitch"],
                      [[m.name, f"({', '.join(f'{v:.2f}' for v in m.position_m)})", f"{m.yaw_deg:.1f}°",
                        f"{m.pitch_deg:.1f}°"] for m in result.mounts()]).markdown()
    L += ["", "Calibrated pairs and their overlaps: "
          + ", ".join(f"({a}, {bb}) {s:.2f} m" for a, bb, s in b.tree_overlaps_m)
          + (". Time slots: " + " then ".join("[" + ", ".join(s) + "]" for s in analysis.slots)
             if analysis is not None else "") + ".", "",
          f"Runner-up: {result.why_runner_up_lost()}.", ""]
    if baseline is not None:
        L.append(f"Against the layout '{baseline.rig.name}': its coverage is {100 * baseline.coverage:.2f} % "
                 f"(analysed with the same samples).")
    if confirmed is not None:
        L += ["", "**Confirmed by the full simulation** (dot pattern, correlation, noise; each sensor alone): "
              f"{100 * confirmed.coverage:.1f} % of the reachable surface got depth within range"
              + (f", against {100 * confirmed_baseline.coverage:.1f} % for '{baseline.rig.name}'"
                 if confirmed_baseline is not None and baseline is not None else "")
              + ". Measured from its scan: "
              + ", ".join(f"{q} {v:.1f} mm ({confirmed.errors_mm[q]:+.1f})" for q, v in confirmed.measured_mm.items()
                          if np.isfinite(v))
              + ("; " + "; ".join(confirmed.notes) if confirmed.notes else "") + "."]
    return "\n".join(L) + "\n"


#: A search's layout files: the winner's when it meets every constraint, else the nearest's.
LAYOUT, RIG = "layout.yaml", "rig.yaml"
INFEASIBLE_LAYOUT, INFEASIBLE_RIG = "best_infeasible.yaml", "best_infeasible_rig.yaml"


def searched_under(result, candidate=None) -> dict:
    """What a search ran under, for its layout file's ``searched_under:`` key: the vehicle (name or
    mesh path, its units), the sample spacing, every constraint, and whether the layout (``candidate``,
    default the winner) met them."""
    c = result.problem.constraints
    cons = {f.name: (list(v) if isinstance(v, tuple) else v)
            for f in dataclasses.fields(c) for v in [getattr(c, f.name)]}
    return {"vehicle": str(result.problem.vehicle), "mesh_units": getattr(result.problem, "mesh_units", "m"),
            "spacing_m": float(result.problem.spacing_m), "constraints": cons,
            "feasible": bool((candidate or result.best).feasible),
            "coverage": round(float((candidate or result.best).coverage), 4)}


def alternative_file(alt) -> str:
    """The layout file of a search's alternative (``planner.search.Alternative``, rank ≥ 2):
    ``alternative_2.yaml``, or ``alternative_2_infeasible.yaml`` for one that breaks a constraint
    (as :data:`INFEASIBLE_LAYOUT`: no layout to mount)."""
    return f"alternative_{alt.rank}{'' if alt.result.feasible else '_infeasible'}.yaml"


def format_alternatives(alternatives, analyses: dict, evaluated: int, best: LayoutAnalysis | None = None) -> str:
    """The search's distinct alternatives (``planner.search.distinct_alternatives``; the first is
    the winner): per alternative after the winner a short section — its file, coverage by face,
    how it differs from the winner, its verdict. ``analyses``: rank → the alternative's
    :class:`LayoutAnalysis` (of its rounded mounts, as its file holds them); ``best`` the winner's."""
    rest = list(alternatives)[1:]
    n_ok = sum(a.result.feasible for a in rest)
    L = ["## Alternatives: the next best layouts that differ meaningfully", "",
         f"Taken in rank order from all {evaluated} layouts evaluated (those that meet every constraint first, by "
         f"coverage), each differing from every better one by a sensor moved ≥ {MIN_POSITION_M:g} m or turned ≥ "
         f"{MIN_ANGLE_DEG:g}° (the sensors matched one to one), or by another calibration tree "
         "(docs/planning.md)."]
    if len(rest) < ALTERNATIVES - 1:
        L += ["", f"**Only {len(rest) + 1} distinct layout{'s' if rest else ''} {'were' if rest else 'was'} "
              f"evaluated** (of the {ALTERNATIVES} wanted): every other candidate is within those thresholds of a "
              "better one."]
    if rest and n_ok < len(rest):
        L += ["", f"{'None' if n_ok == 0 else f'Only {n_ok}'} of the {len(rest)} alternatives meets every "
              "constraint: an alternative that does not is written as `alternative_N_infeasible.yaml`, no layout "
              "to mount."]
    for alt in rest:
        an = analyses[alt.rank]
        faces = ", ".join(f"{f} {100 * v:.1f} %" for f, v in an.coverage_by_face.items())
        L += ["", f"### Alternative {alt.rank}: candidate {alt.result.index}, coverage {100 * an.coverage:.2f} %"
              + (f" (the best layout: {100 * best.coverage:.2f} %)" if best is not None else ""), "",
              f"File: `{alternative_file(alt)}`. Coverage by face (% of the face): {faces}.", "",
              f"Differs from the best layout: {alt.from_winner.describe('the best layout')}.", "",
              "Calibrated pairs: " + (", ".join(f"({a}, {b}) {an.overlap(a, b).size_m:.2f} m"
                                                for a, b in an.calibration_pairs) or "none") + ".", ""]
        L += format_verdict(an)
    return "\n".join(L) + "\n"


def format_comparison(a: LayoutAnalysis, b: LayoutAnalysis, pred_a=None, pred_b=None,
                      labels: tuple = ("A", "B")) -> str:
    """Two layouts' analyses side by side (``kinectnet plan --rig A --compare B``): sensors,
    coverage per face, overlaps of the calibrated pairs, the tree, slots, predicted errors (where
    both were predicted) and the verdicts; then how B differs from A (``planner.search.layout_distance``)
    and what each misses."""
    la, lb = labels
    head = ["", f"A: {la} ('{a.rig.name}')", f"B: {lb} ('{b.rig.name}')"]

    def both(f):
        return [f(a), f(b)]

    def tree(an):
        return ", ".join(f"({p}, {q})" for p, q in an.calibration_pairs) or "none"

    def overlaps(an):
        s = [an.overlap(p, q).size_m for p, q in an.calibration_pairs]
        return f"{min(s):.2f}–{max(s):.2f} m" if s else MISSING

    def seen2(an):
        return f"{100 * _seen_share(an, 2):.1f} %"

    def sigma(an):
        sig = an.sigma_z_m[np.isfinite(an.sigma_z_m)]
        return f"{np.median(sig) * 1e3:.1f} mm" if len(sig) else MISSING

    def verdict(an):
        return "meets every constraint" if an.meets_every_constraint else \
            f"misses {len(an.problems)} constraint{'s' if len(an.problems) > 1 else ''}"

    rows = [["sensors", *both(lambda an: f"{len(an.rig.names)}: {', '.join(an.rig.names)}")],
            ["coverage (reachable surface)", *both(lambda an: f"{100 * an.coverage:.1f} %")]]
    faces = list(a.coverage_by_face) + [f for f in b.coverage_by_face if f not in a.coverage_by_face]
    rows += [[f"{f} (% of the face)", *both(lambda an, f=f: f"{100 * an.coverage_by_face[f]:.1f} %"
                                             if f in an.coverage_by_face else MISSING)] for f in faces]
    rows += [["seen by ≥ 2 sensors", *both(seen2)],
             ["calibration tree", *both(tree)],
             ["calibrated overlaps", *both(overlaps)],
             ["not linked", *both(lambda an: ", ".join(an.unlinked) or "none")],
             ["sensors in another's view", *both(lambda an: str(len(an.in_view)))],
             ["time slots", *both(lambda an: str(len(an.slots)))],
             ["median σ(z)", *both(sigma)]]
    if pred_a is not None and pred_b is not None:
        cannot = (_cannot_measure(a), _cannot_measure(b))
        for q in QUANTITIES:
            cells = []
            for k, pred in enumerate((pred_a, pred_b)):
                e = pred.quantities.get(q)
                if e is None or q in cannot[k] or e.mean_mm != e.mean_mm:
                    cells.append("cannot be measured")
                else:
                    lo, hi = e.interval_mm
                    cells.append(f"{e.mean_mm:+.1f} mm ({lo:+.1f} … {hi:+.1f})")
            rows.append([f"predicted {q} error (80 % interval)", *cells])
    rows.append(["verdict", *both(verdict)])
    L = [f"## Comparison: A {la} against B {lb} (the same vehicle, samples and range)", ""]
    L += Table("", head, rows).markdown()
    L += ["", "How B differs from A: " + layout_distance(a.rig, b.rig, a.calibration_pairs,
                                                          b.calibration_pairs).describe("A") + "."]
    for k, an in (("A", a), ("B", b)):
        if not an.meets_every_constraint:
            L += ["", f"{k} misses:"] + [f"- {p}" for p in an.problems]
    return "\n".join(L) + "\n"


def _figures(an: LayoutAnalysis, out: Path) -> list[Path]:
    from planner import figures as pf
    return [pf.layout_from_above(an, out / "layout_from_above.png"),
            pf.coverage_views(an, out / "coverage_views.png"),
            pf.sensor_coverage_views(an, out / "sensor_views.png"),
            pf.noise_map(an, out / "noise_map.png")]


class _PlanFolderWriter(PartialFolderWriter):
    """A plan's folder, put in place whole (:mod:`calib.output_folder`)."""

    _what = "output folder"
    _folder = "output folder"
    _a_what = "a plan folder"
    _writer = "plan writer"
    _kind = "plan"


def _written(w: _PlanFolderWriter, paths: dict) -> dict:
    """The paths as they are once the folder is in place."""
    return {k: w.path / p.name for k, p in paths.items()}


def write_plan(out, an: LayoutAnalysis, prediction=None, figures: bool = True, *, overwrite: bool = False,
               inputs=(), compared=None) -> dict:
    """Write ``plan.json``, ``report.md`` and (``figures``) the PNGs as the folder ``out``, put in
    place whole (an existing one replaced only with ``overwrite``, under the output policy,
    :mod:`calib.output_policy`); returns {what: path}. ``compared``: (analysis, prediction or None,
    labels) of a layout compared with ``an`` (:func:`format_comparison`), in the report after the
    analysis and in ``plan.json`` as ``compared_with``."""
    with _PlanFolderWriter(out, overwrite=overwrite, inputs=inputs) as w:
        tmp = w.partial_path
        paths = {}
        text = format_analysis(an) + ("\n" + format_prediction(prediction, an) if prediction is not None else "")
        if compared is not None:
            b, pred_b, labels = compared
            text += "\n" + format_comparison(an, b, prediction, pred_b, labels)
        if figures:
            pics = _figures(an, tmp)
            text += "\n" + "\n".join(f"![{p.stem}]({p.name})" for p in pics) + "\n"
            paths.update({p.stem: p for p in pics})
        summary = {"analysis": an.summary(), "prediction": None if prediction is None else prediction.summary()}
        if compared is not None:
            summary["compared_with"] = {
                "layout": str(compared[2][1]), "analysis": compared[0].summary(),
                "prediction": None if compared[1] is None else compared[1].summary(),
                "distance": layout_distance(an.rig, compared[0].rig, an.calibration_pairs,
                                            compared[0].calibration_pairs).summary()}
        paths["plan.json"] = atomic_write_json(tmp / "plan.json", summary)
        paths["report.md"] = atomic_write_text(tmp / "report.md", text)
    return _written(w, paths)


def write_search(out, result, analysis: LayoutAnalysis, text: str, figures: bool = True, *,
                 overwrite: bool = False, inputs=(), alternatives=(), alternative_analyses=None) -> dict:
    """Write the search's outcome as the folder ``out`` (put in place whole, as :func:`write_plan`):
    ``layout.yaml`` (mounts, rounded to 1 mm and 0.1°, with the vehicle and constraints under
    ``searched_under:``), ``rig.yaml`` (the full rig file, nominal Kinects; give ``analysis`` the
    rounded mounts, :func:`scenes.layout_file.rounded_mounts`, so that both files are what it
    analysed), ``search.json`` (every candidate ranked), ``report.md`` and the best layout's
    pictures. When no layout met every constraint the two layout files are
    ``best_infeasible.yaml`` and ``best_infeasible_rig.yaml``. ``alternatives``
    (``planner.search.distinct_alternatives``, the winner first) with ``alternative_analyses`` (rank →
    analysis of the rounded mounts): each after the winner as :func:`alternative_file`, and all in
    ``search.json`` as ``alternatives``."""
    lay, rig_name = (LAYOUT, RIG) if result.best.feasible else (INFEASIBLE_LAYOUT, INFEASIBLE_RIG)
    with _PlanFolderWriter(out, overwrite=overwrite, inputs=inputs) as w:
        tmp = w.partial_path
        paths = {lay: save_layout(tmp / lay, analysis.rig, searched_under=searched_under(result)),
                 rig_name: save_rig(analysis.rig, tmp / rig_name)}
        alt_json = []
        for alt in alternatives:
            entry = {"rank": alt.rank, "index": alt.result.index, "feasible": alt.result.feasible,
                     "coverage": alt.result.coverage, "violations": list(alt.result.violations)}
            if alt.rank == 1:
                entry["file"] = lay
            else:
                an_alt = alternative_analyses[alt.rank]
                entry["file"] = alternative_file(alt)
                paths[entry["file"]] = save_layout(tmp / entry["file"], an_alt.rig,
                                                   searched_under=searched_under(result, alt.result))
                entry.update(analysis=an_alt.summary(), from_winner=alt.from_winner.summary(),
                             differs=alt.from_winner.describe("the best layout"))
            alt_json.append(entry)
        if figures:
            pics = _figures(analysis, tmp)
            text += "\n" + "\n".join(f"![{p.stem}]({p.name})" for p in pics) + "\n"
            paths.update({p.stem: p for p in pics})
        ranked = [{"index": r.index, "coverage": r.coverage, "feasible": r.feasible, "penalty": r.penalty,
                   "violations": list(r.violations), "genes": [list(g) for g in r.genes]} for r in result.ranked]
        paths["search.json"] = atomic_write_json(tmp / "search.json", {
            "evaluated": result.evaluated, "seconds": result.seconds, "generations": result.generations,
            "best_analysis": analysis.summary(), "alternatives": alt_json, "ranked": ranked})
        paths["report.md"] = atomic_write_text(tmp / "report.md", text)
    return _written(w, paths)
