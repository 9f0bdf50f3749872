"""The paper's whole experiment (§3–4) on a rig, in simulation: what ``make demo`` runs.

Stages, in order, each writing its own outputs into the run's folder atomically and recording
itself in ``stages.json`` when done (so a run interrupted half-way leaves every finished stage's
outputs intact and readable, nothing half-written, and ``--resume`` goes on from there):

1. ``internal_capture`` — per sensor, lamp-lit IR + colour views of the 9×7 board (§3.1.1);
2. ``internal_calibration`` — ``kinectnet calibrate internal`` on them: Tables 1 and 2;
3. ``network_capture`` — board placements in every overlap of the rig's overlap graph (§4.3);
4. ``network_calibration`` — both methods (the paper's best-fit plane §3.2; the exact bundle
   adjustment), every sensor's pose in the reference's frame;
5. ``floor`` — the empty bay, a few depth frames per sensor, and the floor fitted to them with
   each method's rig (:mod:`fusion.floor_file`): every scan's height is measured from it;
6. ``scan_<vehicle>`` — the vehicle captured slot by slot (§4.4), and once with every projector
   on to measure the interference the slots avoid;
7. ``fusion_<vehicle>`` — each method's calibration applied to the slotted capture (Eqs. 2–8,
   merged in the reference's frame, no filtering), optional ICP and TSDF mesh, the vehicle
   measured: Table 3;
8. ``report`` — ``results.json``, ``report.md`` and its pictures.

Layout of the folder::

    stages.json                      which stages are done, with their times
    capture/internal/ network/ empty_bay/ scan_<v>/ scan_<v>_all_on/   capture folders (hardware.capture_folder)
    calibration/internal/            <S>.yaml … internal_report.{md,json}  (kinectnet calibrate internal)
    calibration/rig_exact.yaml       the exact method's rig (poses with covariance)
    calibration/rig_paper.yaml       the paper method's rig (poses along the paper's chain)
    calibration/network.json         both methods' figures
    calibration/floor_<method>.yaml  the empty bay's floor plane with each method's rig (fusion.floor_file)
    <v>.ply  <v>_paper.ply  [<v>_mesh.ply]   fused clouds (exact, paper), optional mesh
    floor.json  scan_<v>.json  fusion_<v>.json   per-stage figures
    figures/*.png  report.md  results.json
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from calib.atomic import atomic_write_json
from calib.errors import ModelError, OutputError
from calib.output_policy import MARKER, digests, prepare_out_dir, swap_into_place, verify_files, write_marker
from calib.progress import ProgressCallback
from calib.rig import Rig
from kinectnet.arg_types import file_inputs
from kinectnet.errors import VehicleNotVisibleError
from kinectnet.experiment import stages as st
from kinectnet.experiment.context import FULL, Context, ExperimentSettings, Progress, VehicleChoice, resolve_vehicle
from scenes.rigs import get_rig
from scenes.scene import Scene
from sim.raycast import MitsubaScene
from sim.renderer import KinectRenderer

__all__ = ["check_vehicle_visible", "ExperimentResult", "run_experiment", "STAGES_FILE"]

STAGES_FILE = "stages.json"


# --- the folder and its stages ------------------------------------------------------------------
def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``folder`` → (bytes, mtime ns): what a stage added or changed."""
    out = {}
    for p in folder.rglob("*"):
        if p.is_file() and not p.is_symlink():
            st = p.stat()
            out[p.relative_to(folder).as_posix()] = (st.st_size, st.st_mtime_ns)
    return out


class _Stages:
    """``stages.json``: the stages done, with their seconds and the files each wrote (bytes and
    SHA-256), and the settings the run was made with.

    A stage counts as done on ``--resume`` only if every file it recorded is there and unchanged
    (:meth:`problems`); files a later stage removed on purpose (the internal capture, once
    calibrated) are struck from the record of the stage that wrote them (:meth:`mark`)."""

    _BOOK = (STAGES_FILE, MARKER)

    def __init__(self, out: Path, meta: dict):
        self.path = out / STAGES_FILE
        self.out = out
        self.meta = meta
        self.done: dict = {}
        if self.path.is_file():
            self.done = self._read()
        else:
            self._write()

    def _read(self) -> dict:
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, ValueError, UnicodeDecodeError) as e:
            raise OutputError(f"{self.path}: cannot read the stages of the earlier run ({e}); run with "
                              f"--overwrite to start again") from e
        if not isinstance(data, dict) or not isinstance(data.get("done", {}), dict):
            found = type(data).__name__ if not isinstance(data,
                                                          dict) else f"'done' of type {type(data['done']).__name__}"
            raise OutputError(f"{self.path}: expected a JSON object with 'meta' and 'done' (a kinectnet run's "
                              f"stages), found {found}; run with --overwrite to start again")
        if data.get("meta") != self.meta:
            raise OutputError(f"{self.out}: the earlier run was made with other settings ({data.get('meta')}, now "
                              f"{self.meta}); run with the same settings, or with --overwrite to start again")
        done = data.get("done", {})
        for k, v in done.items():
            if not isinstance(v, dict) or not isinstance(v.get("seconds", 0), (int, float)):
                raise OutputError(f"{self.path}: stage '{k}': expected an object with 'seconds' and 'outputs', "
                                  f"found {v!r}; run with --overwrite to start again")
        return done

    def _write(self) -> None:
        atomic_write_json(self.path, {"kinectnet_experiment": 2, "meta": self.meta, "done": self.done})
        # what the stages wrote, and this book: never a file the user put in the folder meanwhile
        files = {STAGES_FILE: self.path.stat().st_size}
        for d in self.done.values():
            files.update({r: o["bytes"] for r, o in (d.get("outputs") or {}).items()})
        write_marker(self.out, "experiment", files=files, meta=self.meta)

    def is_done(self, stage: str) -> bool:
        """True when the book records ``stage`` as done."""
        return stage in self.done

    def problems(self, stage: str) -> list[str]:
        """Why ``stage``'s recorded outputs are not as it left them (empty: intact)."""
        outputs = self.done[stage].get("outputs")
        if not isinstance(outputs, dict):
            return [f"{STAGES_FILE} records no outputs of it (an older kinectnet's run)"]
        return verify_files(self.out, outputs)

    def forget(self, stages) -> None:
        """Strike ``stages`` (names) from the book, so that they run again, and write it.

        Raises
        ------
        OutputError
            When the book or the folder's marker cannot be written.
        """
        for s in stages:
            self.done.pop(s, None)
        self._write()

    def mark(self, stage: str, seconds: float, before: dict) -> None:
        """Record ``stage`` as done: the files it added or changed since ``before`` (a
        :func:`_snapshot`), hashed; those it removed struck from earlier stages' records."""
        after = _snapshot(self.out)
        wrote = [r for r, v in after.items() if before.get(r) != v and r not in self._BOOK]
        removed = set(before) - set(after)
        for d in self.done.values():
            if isinstance(d.get("outputs"), dict):
                gone = removed & set(d["outputs"])
                for r in gone:
                    del d["outputs"][r]
                if gone:
                    d["removed_later"] = sorted(set(d.get("removed_later", [])) | gone)
        self.done[stage] = {"seconds": round(seconds, 2), "outputs": digests(self.out, wrote)}
        self._write()


def _read_json(path: Path) -> dict:
    return json.loads(path.read_text())


# --- checks before any work ---------------------------------------------------------------------
def check_vehicle_visible(rig: Rig, vehicle: VehicleChoice, range_m=(0.5, 4.0)) -> dict:
    """Pixels of each sensor's IR camera that see the vehicle within ``range_m`` (z, m).

    Raises
    ------
    VehicleNotVisibleError
        No sensor sees any of it (names the vehicle, each sensor and the nearest z it would see).
    """
    scene = Scene(tuple(vehicle.objects), ())
    mscene = MitsubaScene(scene, "nir")     # the scene's geometry, loaded once for every sensor
    seen, nearest = {}, {}
    for s in rig.names:
        z = KinectRenderer(rig.kinect(s), name=s).true_z(scene, rig.T_world_sensor(s), mscene)
        with np.errstate(invalid="ignore"):
            seen[s] = int(np.sum((z >= range_m[0]) & (z <= range_m[1])))
        nearest[s] = float(np.nanmin(z)) if np.isfinite(z).any() else None
    if not any(seen.values()):
        what = ", ".join(f"{s}: " + ("nothing of it in view" if nearest[s] is None else f"nearest {nearest[s]:.2f} m")
                         for s in rig.names)
        raise VehicleNotVisibleError(
            f"vehicle '{vehicle.name}': no sensor of rig '{rig.name}' sees it within {range_m[0]:g}–{range_m[1]:g} m "
            f"({what}); place the vehicle in front of the rig (world origin, length along x) or use a rig that "
            f"looks at it")
    return seen


# --- the run --------------------------------------------------------------------------------------
@dataclass
class ExperimentResult:
    out: Path
    results: dict
    seconds: float
    stages_run: list = field(default_factory=list)
    stages_reused: list = field(default_factory=list)


def run_experiment(out, *, rig="paper", vehicles=("car", "van"), settings: ExperimentSettings = FULL,
                   overwrite: bool = False, resume: bool = False,
                   progress: ProgressCallback | None = None) -> ExperimentResult:
    """Run the whole experiment into ``out`` (see the module docstring).

    Parameters
    ----------
    out : str or Path
        The run's folder.
    rig : str or Path or Rig
        ``paper`` (built in), ``ring``, a rig YAML file, or a Rig.
    vehicles : sequence of str
        ``car``, ``van`` or mesh files.
    settings : ExperimentSettings
    overwrite : bool
        Replace an earlier run's folder.
    resume : bool
        Go on with an interrupted run in ``out`` (same settings), reusing its finished stages.
    progress : ProgressCallback, optional
        Receives a :class:`Progress` report per step of each stage (stage the stage's name).

    Raises
    ------
    OutputError, VehicleNotVisibleError, ExperimentError, and the errors of each stage.
    """
    t0 = time.perf_counter()
    out = Path(out)
    rig_obj = rig if isinstance(rig, Rig) else get_rig(rig)
    if not vehicles:
        raise ModelError("no vehicle to scan: give at least one of car, van or a mesh file")
    chosen = [resolve_vehicle(v) for v in dict.fromkeys(vehicles)]
    names = [v.name for v in chosen]
    if len(set(names)) != len(names):
        raise ModelError(f"two vehicles share the name {sorted({n for n in names if names.count(n) > 1})}; "
                         f"rename the mesh files")
    for v in chosen:  # before anything is written or rendered
        check_vehicle_visible(rig_obj, v)
    inputs = file_inputs(*(v.source for v in chosen if v.source != "built-in"), None if isinstance(rig, Rig) else rig)
    # the folder the stages write to: out itself (new run, --resume), or for --overwrite the staging
    # folder beside it, put in place only once the run is complete
    work = prepare_out_dir(out, overwrite=overwrite, resume=resume, marker_kind="experiment", inputs=inputs,
                           resume_file=STAGES_FILE)
    meta = {"rig": rig_obj.name, "vehicles": names, "settings": asdict(settings)}
    stages = _Stages(work, meta)
    note = progress or (lambda p: None)
    ctx = Context(work, rig_obj, settings, chosen, note)
    try:
        run, reused = _run_stages(ctx, stages, t0, note)
        if work != out:
            swap_into_place(work, out, "run folder")
    except BaseException as e:
        if work != out:     # what the command line says when it stops (kinectnet.cli.main)
            e.kinectnet_note = (f"{out} holds the earlier run, unchanged; the new run's finished stages are in "
                                f"{work}, and `kinectnet demo --resume --out {out}` goes on with them")
        raise
    results = _read_json(out / "results.json")
    return ExperimentResult(out, results, time.perf_counter() - t0, run, reused)


def _run_stages(ctx, stages: _Stages, t0: float, note) -> tuple[list, list]:
    """Run the stages not done yet (or whose files are no longer as they were) in order."""
    chosen = ctx.vehicles
    run, reused = [], []
    plan = [("internal_capture", st.internal_capture), ("internal_calibration", st.internal_calibration),
            ("network_capture", st.network_capture), ("network_calibration", st.network_calibration),
            ("floor", st.floor_calibration)]
    for v in chosen:
        plan += [(f"scan_{v.name}", lambda c, v=v: st.scan(c, v)), (f"fusion_{v.name}", lambda c, v=v: st.fusion(c, v))]
    plan.append(("report", st.report))
    order = [n for n, _ in plan]
    again = False
    for i, (name, fn) in enumerate(plan):
        if not again and stages.is_done(name) and name != "report":
            problems = stages.problems(name)
            if not problems:
                reused.append(name)
                note(Progress(name, 1, 1, "done in an earlier run; reused"))
                continue
            again = True
            later = [n for n in order[i + 1:] if n != "report" and stages.is_done(n)]
            note(Progress(name, 0, 0, f"done in an earlier run, but {'; '.join(problems[:3])}"
                                      + (f" (and {len(problems) - 3} more)" if len(problems) > 3 else "")
                                      + ": running it again" + (f", and {', '.join(later)} after it" if later else "")))
            stages.forget([name, *later])
        again = True            # every stage after one that runs reads its new outputs: runs too
        ts = time.perf_counter()
        before = _snapshot(ctx.out)
        note(Progress(name, 0, 0, "starting"))
        if name == "report":
            ctx.stage_seconds = {k: d["seconds"] for k, d in stages.done.items()}
            ctx.total_seconds = time.perf_counter() - t0 + sum(
                d["seconds"] for k, d in stages.done.items() if k in reused)
        fn(ctx)
        stages.mark(name, time.perf_counter() - ts, before)
        run.append(name)
    return run, reused
