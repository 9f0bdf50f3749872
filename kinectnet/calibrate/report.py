"""The internal calibration's report: the numbers (``internal_report.json``) and the tables
(text and Markdown: Tables 1 and 2, accuracy against the truth of a render, the views).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from calib.camera import CameraModel
from calib.evaluation import camera_errors, transform_errors
from calib.internal import InternalCalibration
from calib.intrinsics import IntrinsicsResult
from calib.tables import Table, num
from kinectnet.calibrate.inputs import GOALS, PAPER_TRIALS, PAPER_VIEWS, _show
from kinectnet.calibrate.results import InternalRun, SensorCalibration
from scenes.paper_rig import table2_from_T_rgb_ir


# --- the numbers of the report --------------------------------------------------------------------
def _f(v) -> float | None:
    """A JSON-safe float (NaN → None)."""
    v = float(v)
    return v if math.isfinite(v) else None


def _camera_dict(c: CameraModel) -> dict:
    k1, k2, p1, p2, k3 = (float(x) for x in c.dist)
    return {"fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy, "k1": k1, "k2": k2, "p1": p1, "p2": p2, "k3": k3,
            "width": c.width, "height": c.height}


def _table2(T_rgb_ir: np.ndarray) -> dict:
    """Table 2's six numbers, read as ``scenes.paper_rig`` reads the paper's."""
    row = table2_from_T_rgb_ir(T_rgb_ir)
    return dict(zip(("Tx_cm", "Ty_cm", "Tz_cm", "Rx_deg", "Ry_deg", "Rz_deg"), row))


def _intrinsics_dict(r: IntrinsicsResult, final: CameraModel, views, truth: CameraModel | None) -> dict:
    d = {
        "estimate": _camera_dict(final),
        "zhang": _camera_dict(r.camera),
        "rms_px": _f(r.rms_px),
        "views_used": list(r.views_used),
        "views_rejected": dict(r.views_rejected),
        "per_view_rms_px": {k: _f(v) for k, v in r.per_view_rms_px.items()},
        "std": None if r.std is None else {k: _f(v) for k, v in r.std.items()},
        "trials": [{"rms_px": _f(t.rms_px), "views": list(t.views)} for t in r.trials],
        "mode": r.mode,
        "truth": None, "errors": None,
    }
    if truth is not None:
        seen = np.concatenate([views.corners[n] for n in r.views_used if n in views.corners])
        d["truth"] = _camera_dict(truth)
        d["errors"] = {k: _f(v) for k, v in camera_errors(final, truth, within=seen).items()}
        d["errors"].update({p: _f(d["estimate"][p] - d["truth"][p]) for p in ("fx", "fy", "k1", "k2", "p1", "p2",
                                                                              "k3")})
    return d


def sensor_summary(sc: SensorCalibration) -> dict:
    """Every number of one sensor's calibration (JSON-safe): both cameras with their RMS, views,
    standard deviations and trials, T_rgb_ir in each stage and as Table 2, and — for a render —
    the truth beside each and the errors."""
    cal: InternalCalibration = sc.calibration
    truth = sc.truth
    ext = cal.extrinsics
    k = cal.kinect
    stages = {"eq1": ext.T_rgb_ir_eq1, "refined_fixed_intrinsics": ext.T_rgb_ir}
    if cal.joint is not None:
        stages["joint"] = cal.joint.T_rgb_ir
    t = {
        "estimate": {"T_rgb_ir": k.T_rgb_ir.tolist(), "table2": _table2(k.T_rgb_ir)},
        "final_stage": "joint" if cal.joint is not None else "refined_fixed_intrinsics",
        "stages": {n: {"T_rgb_ir": T.tolist(), "table2": _table2(T)} for n, T in stages.items()},
        "pairs": len(ext.per_pair),
        "eq1_rejected": list(ext.rejected),
        "eq1_spread_mm": _f(ext.spread_mm),
        "eq1_spread_deg": _f(ext.spread_deg),
        "refined_rms_px": _f(ext.refined_rms_px),
        "joint_rms_px": None if cal.joint is None else _f(cal.joint.rms_px),
        "joint_pairs": None if cal.joint is None else len(cal.joint.pairs),
        "truth": None, "errors": None,
    }
    if truth is not None:
        t["truth"] = {"T_rgb_ir": truth.T_rgb_ir.tolist(), "table2": _table2(truth.T_rgb_ir)}
        t["errors"] = {"final": {k_: _f(v) for k_, v in transform_errors(k.T_rgb_ir, truth.T_rgb_ir).items()}}
        t["errors"].update({n: {k_: _f(v) for k_, v in transform_errors(T, truth.T_rgb_ir).items()}
                            for n, T in stages.items()})
        t["errors"]["table2"] = {p: t["estimate"]["table2"][p] - t["truth"]["table2"][p] for p in t["truth"]["table2"]}
    skipped = {}
    for cam, r in (("IR", cal.ir), ("RGB", cal.rgb)):
        for n, why in r.views_rejected.items():
            skipped.setdefault(n, []).append(f"{cam}: {why}")
    return {
        "sensor": sc.sensor,
        "mode": cal.mode,
        "pairs": len(sc.pairs.pairs),
        "unused_frames": dict(sc.pairs.unused),
        "skipped_views": {n: "; ".join(v) for n, v in skipped.items()},
        "seed": list(sc.seed),
        "seconds": _f(sc.seconds),
        "ir": _intrinsics_dict(cal.ir, k.ir, cal.ir_views, None if truth is None else truth.ir),
        "rgb": _intrinsics_dict(cal.rgb, k.rgb, cal.rgb_views, None if truth is None else truth.rgb),
        "T_rgb_ir": t,
        "depth": _depth_dict(sc),
        "depth_skipped": dict(sc.depth_skipped),
        "has_truth": truth is not None,
    }


def _depth_dict(sc: SensorCalibration) -> dict | None:
    """The unit's fitted depth model (None without depth frames), with the truth's beside it."""
    d = sc.depth
    if d is None:
        return None
    out = {"dc": [float(v) for v in d.dc], "dc_sigma": [_f(v) for v in d.dc_sigma],
           # dc_sigma's two parts: the views' bootstrap, and the board distances' scale (the pose
           # camera's focal σ, the larger one from 16 views)
           "dc_sigma_views": None if d.dc_sigma_views is None else [_f(v) for v in d.dc_sigma_views],
           "scale_sigma_percent": _f(100 * d.scale_sigma), "fb_px_m": float(d.fb),
           "doff_kdu": float(d.doff), "distortion_degree": int(d.distortion_degree),
           "alpha1_per_kdu": float(d.alpha1), "residual_kdu": float(d.residual_kdu), "views": len(d.views),
           "pixels": int(d.pixels), "truth": None, "error_percent": None,
           # the distortion degree's choice: each degree's residual on the views it was not fitted to
           "held_out_kdu": None if d.held_out_kdu is None else {str(k): float(v) for k, v in d.held_out_kdu.items()}}
    if sc.truth is not None:
        t = sc.truth.depth
        tdc = list(t.dc)
        out["truth"] = {"dc": tdc, "fb_px_m": float(t.fb), "doff_kdu": float(t.doff)}
        out["error_percent"] = [100 * (float(a) / b - 1) for a, b in zip(d.dc, tdc)]
    return out


def internal_report_dict(run: InternalRun) -> dict:
    """The whole run's numbers (what ``internal_report.json`` holds)."""
    sensors = [sensor_summary(sc) for sc in run.sensors]
    return {
        "kinectnet_internal_report": 1,
        "capture": str(run.capture),
        "capture_source": run.source,
        "rig": run.rig.name,
        "mode": run.mode,
        "seed": run.seed,
        "board": {"inner_corners": list(run.board.pattern_size), "square_size_mm": run.board.square_size_m * 1000,
                  "from": run.board.source},
        "paper_protocol": {"trials": PAPER_TRIALS, "views": PAPER_VIEWS} if run.mode == "paper" else None,
        "truth": all(s["has_truth"] for s in sensors),
        "goals": dict(GOALS),
        "table2_convention": "T_ir_rgb = inverse(T_rgb_ir): translation in cm (the RGB camera in the IR frame), "
                             "rotation R = Rz(R_z) Ry(R_y) Rx(R_x) in degrees",
        "poses": "rig.yaml holds the estimated Kinect models at the capture rig's poses (internal "
                 "calibration does not estimate poses)",
        "sensors": sensors,
        "skipped_sensors": dict(run.skipped_sensors),
        "files": [str(p) for p in run.files],
        "seconds": _f(run.total_s),
    }


# --- formatting -------------------------------------------------------------------------------------
def _verdict(value, goal) -> str:
    if value is None:
        return ""
    return "ok" if abs(value) <= goal else "OVER"


def _tables(report: dict) -> list[Table]:
    sensors = report["sensors"]
    truth_any = any(s["has_truth"] for s in sensors)
    out = []
    for cam, camname in (("ir", "IR"), ("rgb", "RGB")):
        rows = []
        for s in sensors:
            c = s[cam]
            e = c["estimate"]
            rows.append([s["sensor"], *(num(e[p], 2) for p in ("fx", "fy", "cx", "cy")), num(c["rms_px"], 3)])
            if c["std"]:
                rows.append([f"{s['sensor']} ±1σ", *(num(c["std"].get(p), 2) for p in ("fx", "fy", "cx", "cy")), ""])
            if c["truth"]:
                t = c["truth"]
                rows.append([f"{s['sensor']} truth", *(num(t[p], 2) for p in ("fx", "fy", "cx", "cy")), ""])
                rows.append([f"{s['sensor']} error", *(num(e[p] - t[p], 2, True) for p in ("fx", "fy", "cx", "cy")),
                             ""])
        out.append(Table(f"Intrinsic parameters of {camname} camera in pixels",
                          ["sensor", f"f_x {camname}", f"f_y {camname}", f"O_x {camname}", f"O_y {camname}", "Error"],
                          rows))
    for cam, camname in (("ir", "IR"), ("rgb", "RGB")):
        rows = []
        ks = ("k1", "k2", "p1", "p2", "k3")
        for s in sensors:
            c = s[cam]
            e = c["estimate"]
            rows.append([s["sensor"], *(num(e[p], 4) for p in ks), num(c["rms_px"], 3)])
            if c["std"]:
                rows.append([f"{s['sensor']} ±1σ", *(num(c["std"].get(p), 4) for p in ks), ""])
            if c["truth"]:
                t = c["truth"]
                rows.append([f"{s['sensor']} truth", *(num(t[p], 4) for p in ks), ""])
                rows.append([f"{s['sensor']} error", *(num(e[p] - t[p], 4, True) for p in ks), ""])
        out.append(Table(f"Distortion parameters of {camname} camera",
                          ["sensor", *(f"{k[0]}_{k[1]} {camname}" for k in ks), "Error"], rows))
    rows = []
    t2 = ("Tx_cm", "Ty_cm", "Tz_cm", "Rx_deg", "Ry_deg", "Rz_deg")
    for s in sensors:
        t = s["T_rgb_ir"]
        rows.append([s["sensor"], *(num(t["estimate"]["table2"][p], 4) for p in t2)])
        if t["truth"]:
            rows.append([f"{s['sensor']} truth", *(num(t["truth"]["table2"][p], 4) for p in t2)])
            rows.append([f"{s['sensor']} error", *(num(t["errors"]["table2"][p], 4, True) for p in t2)])
    out.append(Table("Translation (cm) and rotation (degree) between RGB and IR",
                      ["sensor", "T_x", "T_y", "T_z", "R_x", "R_y", "R_z"], rows,
                      "T: the RGB camera's position in the IR frame (T_ir_rgb); R = Rz·Ry·Rx of T_ir_rgb"))
    if truth_any:
        g = report["goals"]
        rows = []
        for s in sensors:
            for cam, camname in (("ir", "IR"), ("rgb", "RGB")):
                e = s[cam]["errors"]
                if not e:
                    continue
                worst = [_verdict(e["fx_pct"], g["focal_pct"]), _verdict(e["fy_pct"], g["focal_pct"]),
                         _verdict(e["cx_px"], g["principal_px"]), _verdict(e["cy_px"], g["principal_px"]),
                         _verdict(e["distortion_px"], g["distortion_px"]),
                         _verdict(e.get("distortion_seen_px"), g["distortion_px"])]
                rows.append([s["sensor"], camname, num(e["fx_pct"], 3, True), num(e["fy_pct"], 3, True),
                             num(e["cx_px"], 2, True), num(e["cy_px"], 2, True), num(e["distortion_px"], 3),
                             num(e.get("distortion_seen_px"), 3), "OVER" if "OVER" in worst else "ok"])
        out.append(Table("Accuracy against the truth: intrinsics",
                          ["sensor", "camera", "f_x %", "f_y %", "O_x px", "O_y px", "dist. px (image)",
                           "dist. px (seen)", "goals"], rows,
                          f"goals: |f| ≤ {g['focal_pct']} %, |O| ≤ {g['principal_px']} px, distortion effect ≤ "
                          f"{g['distortion_px']} px (max over a grid of the whole image / of the part the "
                          f"board's corners covered)"))
        rows = []
        labels = {"final": "final", "eq1": "Eq. 1 (combined)", "refined_fixed_intrinsics": "refined, intrinsics "
                                                                                           "fixed",
                  "joint": "joint refinement"}
        for s in sensors:
            t = s["T_rgb_ir"]
            if not t["errors"]:
                continue
            for n in ("eq1", "refined_fixed_intrinsics", "joint", "final"):
                if n not in t["errors"]:
                    continue
                e = t["errors"][n]
                label = labels[n] + (f" (= {labels[t['final_stage']]})" if n == "final" else "")
                ok = e["translation_mm"] <= g["translation_mm"] and e["rotation_deg"] <= g["rotation_deg"]
                rows.append([s["sensor"], label, num(e["translation_mm"], 3), num(e["rotation_deg"], 4),
                             "ok" if ok else "OVER"])
        out.append(Table("Accuracy against the truth: T_rgb_ir",
                          ["sensor", "estimate", "error mm", "error deg", "goals"], rows,
                          f"goals: ≤ {g['translation_mm']} mm, ≤ {g['rotation_deg']}°"))
    depth = [(s["sensor"], s["depth"]) for s in sensors if s.get("depth")]
    if depth:
        rows = []
        for name, d in depth:
            err = d["error_percent"]
            held = d.get("held_out_kdu") or {}
            degree = "none" if d["distortion_degree"] < 1 else str(d["distortion_degree"])
            choice = degree + (" (" + ", ".join(f"{'none' if int(k) < 1 else k}: {v:.2f}" for k,
                                                v in held.items()) + ")"
                               if held else "")
            rows.append([name, f"{d['dc'][0]:.5f} ± {num(d['dc_sigma'][0], 5)}",
                         f"{d['dc'][1]:.7f} ± {num(d['dc_sigma'][1], 7)}", num(d["fb_px_m"], 3),
                         num(d["doff_kdu"], 1), num(d["residual_kdu"], 2), choice, str(d["views"]),
                         "—" if err is None else f"{err[0]:+.3f} %, {err[1]:+.3f} %"])
        out.append(Table("Depth model (1/z = dc0 + dc1·d) and disparity distortion, from the projector-lit views",
                          ["sensor", "dc0", "dc1", "f·b px·m", "doff", "residual kdu",
                           "distortion degree (held-out kdu)", "views", "vs truth"], rows,
                          "calib.depth_calibration; ± 1σ: the views' bootstrap and the boards' distance scale (the "
                          "focal σ of the camera the board poses come through: "
                          + ", ".join(f"{n} {num(d['scale_sigma_percent'], 3)} %" for n, d in depth)
                          + ") together; the degree is the one the views support, each degree judged on "
                          "the views it was not fitted to; the distortion's coefficients are in each sensor's YAML"))
    return out


def _views_lines(report: dict) -> list[str]:
    lines = []
    for s in report["sensors"]:
        ir, rgb, t = s["ir"], s["rgb"], s["T_rgb_ir"]
        joint = (f", joint refinement on {t['joint_pairs']} pairs (RMS {num(t['joint_rms_px'], 3)} px)"
                 if t["joint_pairs"] is not None else "")
        where = " in both cameras' kept trials" if s["mode"] == "paper" else ""
        lines.append(f"{s['sensor']}: {s['pairs']} pairs; IR {len(ir['views_used'])} views used, "
                     f"{len(ir['views_rejected'])} rejected; RGB {len(rgb['views_used'])} used, "
                     f"{len(rgb['views_rejected'])} rejected; {num(s['seconds'], 1)} s")
        lines.append(f"  T_rgb_ir from the {t['pairs']} pairs{where}: Eq. 1 spread {num(t['eq1_spread_mm'], 2)} mm / "
                     f""
                     f""
                     f"{num(t['eq1_spread_deg'], 3)}°, {len(t['eq1_rejected'])} outlier pair(s) dropped; "
                     f"refined (intrinsics fixed) RMS {num(t['refined_rms_px'], 3)} px{joint}")
        for n, why in s["skipped_views"].items():
            lines.append(f"  skipped {n}: {why}")
        if t["eq1_rejected"]:
            lines.append(f"  Eq. 1 outlier pairs: {_show(t['eq1_rejected'], 10)}")
        if s["mode"] == "paper":
            for cam in ("ir", "rgb"):
                trials = s[cam]["trials"]
                best = min(range(len(trials)), key=lambda i: trials[i]["rms_px"])
                lines.append(f"  {cam.upper()} trials, RMS px: "
                             + " ".join(f"{tr['rms_px']:.3f}{'*' if i == best else ''}" for i, tr in enumerate(trials))
                             + "  (* kept)")
    return lines


def _heading(report: dict) -> list[str]:
    b = report["board"]
    sens = ", ".join(f"{s['sensor']} ({s['pairs']} pairs)" for s in report["sensors"])
    mode = (f"paper mode ({PAPER_TRIALS} trials of {PAPER_VIEWS} views, least RMS kept)" if report["mode"] == "paper"
            else "robust mode (all views, outliers rejected, joint refinement)")
    lines = [f"Internal calibration (paper §3.1), {mode}, seed {report['seed']}",
             f"capture {report['capture']} ({report['capture_source']}, rig '{report['rig']}'), board "
             f"{b['inner_corners'][0]}x{b['inner_corners'][1]} inner corners, {b['square_size_mm']:g} mm squares "
             f"(from {b['from']})",
             f"sensors: {sens}"]
    by_reason: dict[str, list[str]] = {}
    for n, why in report["skipped_sensors"].items():
        by_reason.setdefault(why, []).append(n)
    for why, names in by_reason.items():
        lines.append(f"skipped ({why}): {', '.join(names)}")
    lines.append("estimates: after the joint refinement of both cameras and T_rgb_ir" if report["mode"] == "robust"
                 else "estimates: each camera's least-RMS trial; T_rgb_ir by Eq. 1, refined with the intrinsics "
                      "fixed")
    lines.append("Error: the RMS reprojection error (px) of the camera's own Zhang solve"
                 + ("; ±1σ from that solve's covariance" if report["mode"] == "robust" else ""))
    lines.append("truth: the capture's rig.yaml (a render) — shown beside each estimate" if report["truth"] else
                 "truth: none (the frames carry no truth block)")
    return lines


def format_internal_report(run: InternalRun, report: dict | None = None) -> str:
    """Tables 1 and 2 in the paper's layout (truth and error rows under each sensor for a
    render), the accuracy against the truth, the views used and skipped, the paper mode's
    trials — for a terminal."""
    report = report or internal_report_dict(run)
    tables = _tables(report)
    lines = _heading(report) + ["", "TABLE 1: Internal intrinsic calibration of embedded sensors"]
    for t in tables[:4]:
        lines += [""] + t.text()
    lines += ["", "TABLE 2: Internal extrinsic calibration of embedded sensors", ""] + tables[4].text()
    for t in tables[5:]:
        lines += [""] + t.text()
    lines += ["", "Views"] + _views_lines(report)
    return "\n".join(lines)


def internal_report_markdown(run: InternalRun, report: dict | None = None) -> str:
    """``internal_report.md``: the same tables and figures as :func:`format_internal_report`."""
    report = report or internal_report_dict(run)
    tables = _tables(report)
    lines = ["# Internal calibration report", ""] + [f"- {ln}" for ln in _heading(report)]
    lines += ["", "## Table 1: Internal intrinsic calibration of embedded sensors", ""]
    for t in tables[:4]:
        lines += t.markdown() + [""]
    lines += ["## Table 2: Internal extrinsic calibration of embedded sensors", ""] + tables[4].markdown() + [""]
    if tables[5:]:
        lines += ["## Accuracy against the truth", ""]
        for t in tables[5:]:
            lines += t.markdown() + [""]
    lines += ["## Views", ""] + [f"- {ln.strip()}" if not ln.startswith("  ") else f"  - {ln.strip()}"
                                 for ln in _views_lines(report)]
    lines += ["", f"Files: {', '.join(Path(p).name for p in report['files'])}. {report['poses']}.", ""]
    return "\n".join(lines)
