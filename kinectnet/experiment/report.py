"""The experiment's report: ``results.json`` (every number of Tables 1–3 and the rest),
``report.md`` with its pictures, and the plain-text tables the command line prints.

Everything here is read back from the files the stages wrote, so the report of a resumed run is
the report of the whole run.
"""
from __future__ import annotations

from dataclasses import asdict

import numpy as np

from calib.atomic import atomic_write_json as write_json
from calib.atomic import atomic_write_text
from calib.tables import Table, num
from kinectnet import figures
from kinectnet.experiment.records import (DIMENSIONS, FloorRecord, FusionRecord, NetworkRecord, RenderCheck,
                                          ScanRecord, read_internal_report, read_record, table1_from_internal,
                                          table2_from_internal)
from scenes.paper_rig import TABLE1_IR, TABLE1_RGB

__all__ = ["PAPER_TABLE3", "build_results", "write_report", "format_tables", "table3_text"]

#: The paper's Table 3 (real Kinects): actual and model (mm), error (%).
PAPER_TABLE3 = {
    "car": {"height": (1460, 1471, 0.75), "length": (4300, 4391, 2.11), "wheelbase": (2550, 2603, 2.07)},
    "van": {"height": (1748, 1764, 0.91), "length": (5093, 5206, 2.21), "wheelbase": (3030, 3101, 2.34)},
}
#: The issue's bounds for the exact method (% of the true dimension).
EXACT_GOALS_PCT = {"height": 0.3, "length": 0.5, "wheelbase": 0.5}


def _paper_table1() -> dict:
    return {s: {"ir": TABLE1_IR[s][4], "rgb": TABLE1_RGB[s][4]} for s in TABLE1_IR}


def _json(record):
    return None if record is None else record.to_json()


def build_results(ctx) -> dict:
    """Every number of the run as one JSON-safe dict (``results.json``), from the records the
    stages wrote (:mod:`kinectnet.experiment.records`) and ``calibrate internal``'s report."""
    internal = read_internal_report(ctx.internal_dir / "internal_report.json")
    paper_rms = _paper_table1() if ctx.rig.name == "paper" else {}
    table1 = {s: r.to_json() for s, r in table1_from_internal(internal, paper_rms).items()}
    table2 = {s: r.to_json() for s, r in table2_from_internal(internal).items()}
    table3, surface, icp, interference, parts, mesh, schedule, fused = {}, {}, {}, {}, {}, {}, {}, {}
    parts_absent = {}
    for v in ctx.vehicles:
        f = read_record(FusionRecord, ctx.out / f"fusion_{v.name}.json")
        for method, m in (f.methods if f else {}).items():
            table3.setdefault(method, {})[v.name] = {d: m.dimensions[d].to_json() for d in DIMENSIONS}
            fused.setdefault(method, {})[v.name] = {
                "ply": m.ply, "points": m.points, "sensors": m.sensors, "sensors_missing": m.sensors_missing,
                "measurement_error": m.error, "wheelbase_from_tyres": _json(m.wheelbase_from_tyres), "floor": m.floor}
        surface[v.name] = _json(f and f.surface)
        icp[v.name] = _json(f and f.icp)
        mesh[v.name] = _json(f and f.mesh)
        sc = read_record(ScanRecord, ctx.out / f"scan_{v.name}.json")
        interference[v.name] = _json(sc and sc.interference)
        parts[v.name] = sc.depth_on_parts_fraction if sc else None
        parts_absent[v.name] = sc.parts_absent if sc else []
        schedule[v.name] = _json(sc and sc.schedule)
    return {
        "kinectnet_results": 1,
        "render_check": _json(read_record(RenderCheck, ctx.out / "render_check.json")),
        "rig": ctx.rig.name, "reference": ctx.rig.reference,
        "vehicles": {v.name: {"source": v.source, "truth": v.truth.to_json()} for v in ctx.vehicles},
        "settings": asdict(ctx.settings),
        "seconds": ctx.total_seconds, "stage_seconds": ctx.stage_seconds,
        "table1": table1, "table2": table2,
        "network": _json(read_record(NetworkRecord, ctx.network_json)),
        "floor": _json(read_record(FloorRecord, ctx.out / "floor.json")),
        "table3": table3,
        "paper_table3": {v: {d: dict(zip(("truth_mm", "model_mm", "error_pct"), x)) for d, x in dims.items()}
                         for v, dims in PAPER_TABLE3.items()},
        "exact_goals_pct": EXACT_GOALS_PCT,
        "fused": fused, "surface": surface, "icp": icp, "mesh": mesh,
        "interference": interference, "depth_on_parts_fraction": parts, "parts_absent": parts_absent,
        "schedule": schedule,
    }


# --- text ----------------------------------------------------------------------------------------
def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return Table("", header, rows).text(rule=True)


def table1_text(res: dict) -> list[str]:
    """Table 1 (IR and RGB intrinsics per sensor, px: estimate, error against the truth, RMS and the
    paper's RMS) as text lines, from :func:`build_results`'s dict ``res``."""
    out = []
    for cam, label in (("ir", "IR"), ("rgb", "RGB")):
        rows = []
        for s, t in res["table1"].items():
            c = t[cam]
            e = c["estimate"]
            er = c["error"] or {}
            rows.append([s] + [f"{num(e[k], 1)} ({num(er.get(k), 2, True)})"
                               for k in ("fx_px", "fy_px", "cx_px", "cy_px")]
                        + [num(c["rms_px"], 3), num(c["paper_rms_px"], 3)])
        out += [f"Table 1 — {label} camera intrinsics (px): estimate (error against the truth)"]
        out += _table(["sensor", "f_x", "f_y", "O_x", "O_y", "RMS px", "paper RMS px"], rows) + [""]
    return out


def render_check_text(res: dict) -> list[str]:
    """The render check (board corners OpenCV found against the true corners, RMS px) as text lines
    from ``res``; empty when the run has none."""
    rc = res.get("render_check")
    if not rc:
        return []
    rows = [[s, f"{c['ir']['found']}/{c['ir']['images']}", num(c["ir"]["rms_px"], 3), str(c["ir"]["over_1px"]),
             f"{c['rgb']['found']}/{c['rgb']['images']}", num(c["rgb"]["rms_px"], 3), str(c["rgb"]["over_1px"])]
            for s, c in rc["sensors"].items()]
    return ([f"The renders against their truth: board corners found by OpenCV in the first {rc['views_per_sensor']} "
             f"views per sensor, RMS distance from the true corners (px)"]
            + _table(["sensor", "IR found", "IR RMS", "IR >1 px", "RGB found", "RGB RMS", "RGB >1 px"], rows) + [""])


def table2_text(res: dict) -> list[str]:
    """Table 2 (each sensor's RGB↔IR extrinsics: translation cm, rotation degrees, estimate and
    error, and the translation error in mm) as text lines, from ``res``."""
    rows = []
    for s, t in res["table2"].items():
        e, er = t["estimate"], t["error"] or {}
        rows.append([s] + [f"{num(e[k], 3 if k.endswith('cm') else 4)} "
                           f"({num(er.get(k), 3 if k.endswith('cm') else 4, True)})"
                           for k in ("Tx_cm", "Ty_cm", "Tz_cm", "Rx_deg", "Ry_deg", "Rz_deg")]
                    + [num((t["error_mm_deg"] or {}).get("translation_mm"), 2)])
    return (["Table 2 — RGB↔IR extrinsics: estimate (error), translation cm, rotation degrees"]
            + _table(["sensor", "T_x", "T_y", "T_z", "R_x", "R_y", "R_z", "|Δt| mm"], rows) + [""])


def network_text(res: dict) -> list[str]:
    """The network calibration (each sensor's pose error in the reference's frame, mm and degrees, by the
    exact and the paper's method, with its chain) as text lines from ``res``; empty when the run has none."""
    net = res.get("network")
    if not net:
        return []
    rows = []
    for s, d in net["sensors"].items():
        ex, pa = d["exact"], d["paper"]
        rows.append([s, f"{num(ex['translation_mm'], 2)} mm {num(ex['rotation_deg'], 3)}°",
                     f"{num(ex['sigma_mm'], 2)} mm", f"{num(pa['translation_mm'], 1)} mm {num(pa['rotation_deg'], 2)}°",
                     d["chain"]])
    return ([f"Network calibration — every sensor's pose in {net['reference']}'s frame, error against the truth"]
            + _table(["sensor", "exact method", "exact 1σ", "paper's method", "chain"], rows) + [""])


def table3_text(res: dict) -> list[str]:
    """Table 3 (each vehicle's height, length and wheelbase: truth, model mm and error % per method,
    and the paper's real Kinects) as text lines, from ``res``."""
    out = ["Table 3 — reconstruction compared with the truth (mm; error %)"]
    vehicles = list(res["vehicles"])
    header = ["", *[f"{v} {d}" for v in vehicles for d in DIMENSIONS]]
    rows = [["truth"] + [num(res["vehicles"][v]["truth"][f"{d}_mm"], 0) for v in vehicles for d in DIMENSIONS]]
    for method in ("exact", "exact_icp", "exact_nominal_depth", "paper"):
        t = res["table3"].get(method)
        if not t:
            continue
        label = {"exact": "exact method", "exact_icp": "exact + ICP",
                 "exact_nominal_depth": "exact, depth not calibrated", "paper": "paper's method"}[method]
        rows.append([f"{label}: model"] + [num(t.get(v, {}).get(d, {}).get("model_mm"),
                                              1) for v in vehicles for d in DIMENSIONS])
        rows.append([f"{label}: error %"] + [num(t.get(v, {}).get(d, {}).get("error_pct"),
                                                2) for v in vehicles for d in DIMENSIONS])
    pt = res["paper_table3"]
    rows.append(["paper (real Kinects): model"] + [num(pt[v][d]["model_mm"],
                                                      0) if v in pt else "—" for v in vehicles for d in DIMENSIONS])
    rows.append(["paper (real Kinects): error %"] + [num(pt[v][d]["error_pct"],
                                                        2) if v in pt else "—" for v in vehicles for d in DIMENSIONS])
    return out + _table(header, rows) + [""]


def _pct(v):
    return None if v is None else 100 * v


def floor_text(res: dict) -> list[str]:
    """The floor calibration the heights are measured from, against the truth."""
    f = res.get("floor") or {}
    out = []
    for method, m in (f.get("methods") or {}).items():
        if m.get("error"):
            out.append(f"floor ({method} method): not found in the empty bay ({m['error']}); its scans are "
                       f"measured from their own floor points")
        else:
            out.append(f"floor ({method} method): {m['points']} points of the empty bay, {f['frames_per_sensor']} "
                       f"depth frames per sensor; against the true floor it is tilted {num(m['tilt_error_deg'], 2)}° "
                       f"and {num(abs(m['offset_error_at_origin_mm']), 1)} mm "
                       f"{'below' if m['offset_error_at_origin_mm'] > 0 else 'above'} it at the bay's centre")
    return out + ([""] if out else [])


def extras_text(res: dict) -> list[str]:
    """Per vehicle, one line of the rest, from ``res``: depth lost to interference (%), the share of
    pixels with depth per part, parts absent from a mesh, surface agreement, ICP's verdict, the wheelbase
    from the tyres and each method's missing sensors or failed measurement; empty when there is nothing to say."""
    out = []
    for v in res["vehicles"]:
        i = res["interference"].get(v) or {}
        g = res["depth_on_parts_fraction"].get(v) or {}
        s = res["surface"].get(v) or {}
        c = res["icp"].get(v) or {}
        bits = []
        if i:
            sc = res["schedule"].get(v) or {}
            slots = " / ".join(",".join(x["sensors"]) for x in sc.get("slots", []))
            bits.append(f"depth lost in the overlap regions: every projector on "
                        f"{num(_pct(i.get('all_on_lost_fraction')), 1)} %, "
                        f"in this run's slots ({slots}) {num(_pct(i.get('slotted_lost_fraction')), 2)} %, in the "
                        f"paper's "
                        f"slots {num(_pct(i.get('paper_slots_lost_fraction')), 2)} %")
        if g:
            bits.append("share of pixels with depth: " + ", ".join(f"{k} {num(_pct(x), 1)} %" for k, x in g.items()))
        gone = (res.get("parts_absent") or {}).get(v) or []
        if gone:
            bits.append(f"the mesh names no {', '.join(gone)} (objects named {v}_windshield, {v}_tyre_… and so on): "
                        f"those parts are absent from the scene and from these figures")
        if s:
            bits.append(f"body points within 3σ(z) of the true surface {num(_pct(s.get('within_3sigma_fraction')), 1)} "
                        f""
                        f"%")
        if c:
            bits.append(f"ICP: {c.get('verdict', '—')}")
        for method, per in res["fused"].items():
            f = per.get(v) or {}
            t = f.get("wheelbase_from_tyres") or {}
            if t.get("model_mm") is not None:
                bits.append(f"{method} method: wheelbase from the tyres' outlines {num(t['model_mm'], 1)} mm "
                            f"({num(t.get('error_pct'), 2)} %)")
            if f.get("sensors_missing"):
                bits.append(f"{method} method: sensors without calibration, left out of its cloud: "
                            f"{', '.join(f['sensors_missing'])}")
            if f.get("measurement_error"):
                bits.append(f"{method} method: {f['measurement_error']}")
        if bits:
            out.append(f"{v}: " + "; ".join(bits))
    return out + ([""] if out else [])


def format_tables(res: dict) -> str:
    """Tables 1, 2, the network and Table 3, as the command line prints them."""
    return "\n".join(table1_text(res) + table2_text(res) + network_text(res) + table3_text(res) + floor_text(res)
                     + extras_text(res))


# --- Markdown + pictures ---------------------------------------------------------------------------
def _pictures(ctx, res: dict) -> dict:
    """Draw the rig from above and the reprojection errors (the per-vehicle pictures are drawn
    by the fusion stage); returns name → relative path."""
    pics = {}
    # the first vehicle's footprint and the slots its scan ran in (the stages' own record)
    first = ctx.vehicles[0]
    V = np.concatenate([np.asarray(o.shape.vertices) @ o.T_world_obj[:3, :3].T + o.T_world_obj[:3, 3]
                        for o in first.objects if hasattr(o.shape, "vertices")])
    lo, hi = V[:, :2].min(0), V[:, :2].max(0)
    outline = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    slots = [x["sensors"] for x in (res["schedule"].get(first.name) or {}).get("slots", [])]
    pics["rig"] = figures.rig_from_above(ctx.rig, ctx.figures / "rig_from_above.png", pairs=ctx.overlap_pairs,
                                         slots=slots, outline_xy=outline)
    rms = {s: {cam: t[cam]["rms_px"] for cam in ("ir", "rgb")} for s, t in res["table1"].items()}
    if rms:
        paper = {s: {cam: t[cam]["paper_rms_px"] for cam in ("ir", "rgb")} for s, t in res["table1"].items()}
        pics["reprojection"] = figures.reprojection_errors(rms, ctx.figures / "reprojection_errors.png",
                                                           paper if any(p["ir"] for p in paper.values()) else None)
    return {k: str(p.relative_to(ctx.out)) for k, p in pics.items()}


def _md_block(lines: list[str]) -> str:
    return "```\n" + "\n".join(lines) + "\n```"


def write_report(ctx) -> None:
    """Write ``results.json`` and ``report.md`` (with the rig and reprojection pictures)."""
    res = build_results(ctx)
    pics = _pictures(ctx, res)
    res["figures"] = pics | {f"{v.name}_{k}": f"figures/{v.name}_{k}.png" for v in ctx.vehicles
                             for k in ("fused", "measurement") if (ctx.figures / f"{v.name}_{k}.png").is_file()}
    write_json(ctx.out / "results.json", res)
    md = ["# kinectnet: the paper's experiment in simulation", "",
          f"Rig `{res['rig']}` (reference {res['reference']}), vehicles {', '.join(res['vehicles'])}; "
          f"{ctx.settings.internal_views} board views per sensor for the internal calibration, "
          f"{ctx.settings.per_pair} placements per overlapping pair for the network calibration, seed "
          f"{ctx.settings.seed}. Whole run: {num(res['seconds'], 0)} s "
          f"({', '.join(f'{k} {v:.0f} s' for k, v in res['stage_seconds'].items())}).", "",
          "## The rig", "", f"![rig from above]({pics['rig']})", "",
          "Fields of view within the paper's working range (0.8–3 m), coloured by time slot; dashed: the "
          "pairs calibrated (the overlap graph).", "",
          "## Internal calibration (paper Tables 1 and 2)", "",
          _md_block(render_check_text(res) + table1_text(res) + table2_text(res)), ""]
    if "reprojection" in pics:
        md += [f"![reprojection errors]({pics['reprojection']})", ""]
    md += ["## Network calibration", "", _md_block(network_text(res)), "",
           "## The vehicles (paper Table 3)", "", _md_block(table3_text(res) + floor_text(res) + extras_text(res)), ""]
    for v in ctx.vehicles:
        for k, title in (("fused", "fused cloud, six views (as the paper's Fig. 9)"), ("measurement", "measurement")):
            rel = res["figures"].get(f"{v.name}_{k}")
            if rel:
                md += [f"### {v.name}: {title}", "", f"![{v.name} {k}]({rel})", ""]
    md += ["Files: `results.json` (every number above), `calibration/` (Kinect and rig calibration files), "
           + ", ".join(f"`{v.name}.ply`" for v in ctx.vehicles) + " (exact method) and `*_paper.ply` (paper's "
                                                                  "method), "
           "`capture/` (the rendered captures, readable by `kinectnet calibrate`).", ""]
    atomic_write_text(ctx.out / "report.md", "\n".join(md))
