"""What ``kinectnet fuse`` writes about its measurement: ``measurement.json`` and ``report.md``
with the pictures the demo draws (the fused cloud from six sides, the measurement from the side,
the rig from above)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from calib.rig import Rig
from calib.tables import Table, num

__all__ = ["measurement_doc", "write_fusion_report", "measurement_lines"]

QUANTITIES = ("height", "length", "wheelbase")


def _mm(v) -> float | None:
    return float(v) if v is not None and np.isfinite(v) else None


def measurement_doc(name: str, m, cloud, rig: Rig, cap, floor, spread: dict | None, has_cov: list, draws: int,
                    mesh: dict | None, inputs: dict) -> dict:
    """``measurement.json``: each dimension with its 1σ from the rig's covariance (and, for a
    rendered scan whose scene records the truth, the truth and the error), the floor, the points
    per sensor, what could not be measured and why.

    Parameters
    ----------
    m : fusion.measure.VehicleMeasurement
    cloud : FusedCloud
    cap : CaptureFolder
        The scan (its scene: ``truth_mm`` where the capture is a simulation).
    floor : kinectnet.fuse.FloorSource
    spread : dict or None
        :func:`kinectnet.fuse.measurement_spread`'s, or None (no draws, or no covariance).
    has_cov : list of str
        The sensors whose pose has a covariance in the rig file.
    """
    truth = (cap.scene or {}).get("truth_mm") if cap.source == "render" else None
    dims = {}
    for q, v in (("height", m.height_mm), ("length", m.length_mm), ("wheelbase", m.wheelbase_mm)):
        d = {"mm": _mm(v), "sigma_mm": None if spread is None else spread[q]["sigma_mm"],
             "outlier_draws": None if spread is None else spread[q]["outlier_draws"]}
        t = (truth or {}).get(q)
        if t is not None:
            d["truth_mm"] = float(t)
            d["error_mm"] = None if d["mm"] is None else d["mm"] - float(t)
            d["error_pct"] = None if d["mm"] is None else 100 * abs(d["mm"] - float(t)) / float(t)
        dims[q] = d
    pl = floor.calibration.plane
    if spread is None:
        why = ("--draws 0" if not draws else
               f"the rig file {inputs['rig']} holds no pose covariance (T_ref_sensor_covariance): calibrate it "
               f"with kinectnet calibrate network")
        unc = {"method": None, "why_none": why}
    else:
        unc = {"method": "poses drawn from the rig file's T_ref_sensor_covariance, independently per sensor; the "
                         "scan's and the empty bay's floor points moved with them, the floor plane moved as a "
                         "least-squares plane through its points moves (where it comes from a floor capture), the "
                         "vehicle measured again; sigma_mm is the spread (1σ, 1.4826 × the draws' median absolute "
                         "deviation); a draw more than 5σ from the median is counted in outlier_draws, not in σ",
               "draws": draws, "sensors_with_covariance": has_cov, "failed_draws": spread["failed"],
               "values_mm": {q: spread[q]["values_mm"] for q in QUANTITIES},
               "not_included": "the depth noise of this one scan; the floor's own fit where it comes from a file"}
    return {"vehicle": name, "inputs": inputs, "rig": rig.name, "reference": rig.reference,
            "scan_source": cap.source, "dimensions": dims,
            "wheelbase_from_tyres_mm": _mm(m.tyre_wheelbase_mm),
            "not_measured": list(m.notes), "uncertainty": unc,
            "floor": {"from": floor.described, "normal": [float(x) for x in pl.normal], "d_m": float(pl.d),
                      "points": int(pl.inliers), "rms_mm": _mm(1000 * pl.rms_m)},
            "points": {"total": len(cloud), "vehicle": int(m.vehicle_mask.sum()), "per_sensor": cloud.counts()},
            "files": {"cloud": f"{name}.ply", "mesh": None if mesh is None else mesh["ply"], "floor": "floor.yaml"},
            "mesh": mesh}


def measurement_lines(doc: dict) -> list[str]:
    """The measurement as a fixed-width table (what the command prints and the report shows)."""
    dims = doc["dimensions"]
    truth = any("truth_mm" in d for d in dims.values())
    table = Table("", ["", "measured mm", "±1σ mm"] + (["truth mm", "error mm", "error %"] if truth else []))
    for q in QUANTITIES:
        d = dims[q]
        row = [q, num(d["mm"]), num(d["sigma_mm"])]
        if truth:
            row += [num(d.get("truth_mm")), num(d.get("error_mm")), num(d.get("error_pct"), 2)]
        table.rows.append(row)
    lines = table.text()
    u = doc["uncertainty"]
    lines.append("±1σ: " + (f"from the rig's pose covariance, {u['draws']} draws"
                             + (f" ({len(u['failed_draws'])} measured nothing)" if u["failed_draws"] else "")
                             if u["method"] else f"none ({u['why_none']})"))
    for q in QUANTITIES:
        k = dims[q].get("outlier_draws")
        if k:
            lines.append(f"{q}: {k} of {u['draws']} draws more than 5σ from the others (not in its σ): "
                         f"the measurement is unstable under the calibration's uncertainty")
    for note in doc["not_measured"]:
        lines.append(f"not measured: {note}")
    return lines


def write_fusion_report(folder: Path, doc: dict, m, cloud, rig: Rig) -> list[str]:
    """Draw the pictures and write ``measurement.json`` and ``report.md`` into ``folder``.
    Returns the files written (relative)."""
    from calib.atomic import atomic_write_text
    from kinectnet import figures
    from calib.atomic import atomic_write_json as write_json
    name = doc["vehicle"]
    fig = folder / "figures"
    fig.mkdir(exist_ok=True)
    pics = {"rig": figures.rig_from_above(rig, fig / "rig_from_above.png", title=f"rig '{rig.name}' from above")}
    P = m.uwh[m.vehicle_mask]
    pics["fused"] = figures.fused_views(P, cloud.colours[m.vehicle_mask], fig / f"{name}_fused.png",
                                        title=f"{name}: fused cloud, {len(cloud)} points")
    pics["measurement"] = figures.measurement_view(
        P[:, [0, 2]], fig / f"{name}_measurement.png", height_m=m.height_mm / 1000,
        length_ends_m=tuple(m.ends_u_m), wheel_centres_xz=[(w.u_m, w.h_m) for w in m.wheels],
        wheel_radii_m=[w.radius_m for w in m.wheels], title=f"{name}: measured from the fused cloud")
    rel = {k: str(p.relative_to(folder)) for k, p in pics.items()}
    doc["figures"] = rel
    write_json(folder / "measurement.json", doc)
    ins = doc["inputs"]
    per = ", ".join(f"{s} {n}" for s, n in doc["points"]["per_sensor"].items())
    md = [f"# kinectnet fuse: {name}", "",
          f"Scan `{ins['scan']}` ({doc['scan_source']}), rig `{ins['rig']}` (rig '{doc['rig']}', reference "
          f"{doc['reference']}), floor `{ins['floor']}`. {doc['points']['total']} points ({per}), "
          f"{doc['points']['vehicle']} of them the vehicle; {doc['seconds']:.1f} s.", "",
          "## The measurement", "", "```", *measurement_lines(doc), "```", "",
          f"Floor: {doc['floor']['from']}.", ""]
    u = doc["uncertainty"]
    if u["method"]:
        md += [f"The ±1σ: {u['method']}. Not included: {u['not_included']}.", ""]
    md += ["## Pictures", "", f"![{name} fused cloud]({rel['fused']})", "",
           "The fused cloud from six sides (as the paper's Fig. 9).", "",
           f"![{name} measurement]({rel['measurement']})", "",
           "The vehicle's points from the side, above the floor: the measured top, ends and wheel arches.", "",
           f"![rig]({rel['rig']})", "", "The rig from above.", "",
           "Files: `measurement.json` (every number above), "
           f"`{doc['files']['cloud']}` (the fused cloud, reference frame)"
           + (f", `{doc['files']['mesh']}` (TSDF mesh)" if doc["files"]["mesh"] else "")
           + ", `floor.yaml` (the floor used: `kinectnet fuse --floor` takes it for another scan with this rig).", ""]
    atomic_write_text(folder / "report.md", "\n".join(md))
    return list(rel.values()) + ["measurement.json", "report.md"]
