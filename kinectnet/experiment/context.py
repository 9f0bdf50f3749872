"""What the experiment's stages share: its settings, the vehicles, the progress reports, and the
:class:`Context` every stage is handed (the run's folder and its parts, the true rig).

:mod:`kinectnet.experiment.run` makes the context and runs the stages
(:mod:`kinectnet.experiment.stages`), which send :class:`Progress` reports through it; the report
(:mod:`kinectnet.experiment.report`) reads what the stages wrote. Each imports this module, none
imports the one that calls it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from calib.errors import ModelError
from calib.progress import Progress, ProgressCallback, within
from calib.rig import Rig
from calib.transforms import make_T
from kinectnet.experiment.records import NetworkRecord, VehicleTruth, read_record
from scenes.vehicles import VEHICLES, build_vehicle, load_vehicle_mesh, vehicle_truth

__all__ = ["Progress", "ExperimentSettings", "FULL", "QUICK", "VehicleChoice", "resolve_vehicle", "Context"]


@dataclass(frozen=True)
class ExperimentSettings:
    """How big a run is.

    Parameters
    ----------
    internal_views : int
        Board views per sensor for the internal calibration (the paper: 100).
    per_pair : int
        Board placements per overlapping pair for the network calibration.
    paper_tries : int
        Placements per pair the paper's method tries (it uses up to 5).
    seed : int
        Seeds every render and every random choice.
    floor_frames : int
        Depth frames per sensor of the empty bay, for the floor calibration.
    icp, mesh : bool
        Run the optional ICP refinement / TSDF mesh on the exact method's fusion.
    keep_internal_capture : bool
        Keep the internal calibration's capture folder (≈ 1 MB per view) after calibrating.
    depth_views : int
        Of each sensor's internal views, this many (spread evenly over the boards' 1/z) also get
        a projector-lit depth frame, from which ``calibrate internal`` fits the unit's depth model (the
        paper has none). With any, the fusion also runs with the exact method's poses and the
        units' nominal depth models (``exact_nominal_depth``: Table 3 without the depth
        calibration). 0: none.
    """

    internal_views: int = 100
    per_pair: int = 16
    paper_tries: int = 10
    floor_frames: int = 8
    seed: int = 0
    icp: bool = True
    mesh: bool = True
    keep_internal_capture: bool = False
    depth_views: int = 0

    def __post_init__(self):
        for k in ("internal_views", "per_pair", "paper_tries", "floor_frames"):
            v = getattr(self, k)
            if int(v) != v or v < 1:
                raise ModelError(f"experiment settings: {k} must be a positive integer, found {v!r}")
        if int(self.depth_views) != self.depth_views or not 0 <= self.depth_views <= self.internal_views:
            raise ModelError(f"experiment settings: depth_views must be an integer from 0 to internal_views "
                             f"({self.internal_views}), found {self.depth_views!r}")
        if self.internal_views < 12:
            raise ModelError(f"experiment settings: internal_views must be ≥ 12 (the robust internal "
                             f"calibration's minimum, with margin for views it rejects), found {self.internal_views}")


FULL = ExperimentSettings()
QUICK = ExperimentSettings(internal_views=16, per_pair=3, paper_tries=3, floor_frames=3, mesh=False)


@dataclass(frozen=True)
class VehicleChoice:
    """A vehicle to scan.

    name : str                      output names (``<name>.ply``)
    objects : tuple of SceneObject  in the world (standing on the floor)
    truth : VehicleTruth            true height, length, wheelbase in mm (NaN where unknown,
                                    e.g. a loaded mesh's wheelbase)
    source : str                    ``built-in`` or the mesh file
    """

    name: str
    objects: tuple
    truth: VehicleTruth
    source: str


def resolve_vehicle(choice: str) -> VehicleChoice:
    """``car`` / ``van`` (the paper's, Table 3) or a mesh file (OBJ/PLY/GLB/STL: x along the
    length, z up, metres), placed centred on the rig's origin with its lowest point on the floor.

    Raises
    ------
    ModelError
        Unknown name that is not a file, or an unreadable mesh (names it).
    """
    if choice in VEHICLES:
        spec = VEHICLES[choice]
        t = vehicle_truth(spec)
        return VehicleChoice(choice, tuple(build_vehicle(spec)),
                             VehicleTruth(t.height_mm, t.length_mm, t.wheelbase_mm), "built-in")
    p = Path(choice)
    if not p.exists() and p.suffix == "":
        raise ModelError(f"unknown vehicle '{choice}': expected one of {sorted(VEHICLES)} or a mesh file "
                         f"(OBJ/PLY/GLB/STL)")
    obj, dims = load_vehicle_mesh(p)
    V = np.asarray(obj.shape.vertices)
    lo, hi = V.min(0), V.max(0)
    T = make_T(np.eye(3), [-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    return VehicleChoice(p.stem, (obj.moved(T),),
                         VehicleTruth(dims.height_m * 1000, dims.length_m * 1000, math.nan), str(p))


@dataclass
class Context:
    """What every stage needs: the folder, the true rig, the settings, the vehicles, progress."""

    out: Path
    rig: Rig
    settings: ExperimentSettings
    vehicles: list[VehicleChoice]
    note: ProgressCallback
    stage_seconds: dict = field(default_factory=dict)
    total_seconds: float = float("nan")

    # the folder's parts
    @property
    def internal_capture_dir(self) -> Path:
        """The internal-calibration capture folder, ``capture/internal``."""
        return self.out / "capture" / "internal"

    @property
    def internal_dir(self) -> Path:
        """What ``calibrate internal`` wrote, ``calibration/internal``."""
        return self.out / "calibration" / "internal"

    @property
    def network_capture_dir(self) -> Path:
        """The network-calibration capture folder, ``capture/network``."""
        return self.out / "capture" / "network"

    def rig_file(self, method: str) -> Path:
        """The rig calibrated by ``method`` (``exact``, ``paper``, ``exact_nominal_depth``):
        ``calibration/rig_<method>.yaml``."""
        return self.out / "calibration" / f"rig_{method}.yaml"

    @property
    def network_json(self) -> Path:
        """The network calibration's record, ``calibration/network.json``."""
        return self.out / "calibration" / "network.json"

    @property
    def floor_capture_dir(self) -> Path:
        """The empty bay's capture folder (for the floor), ``capture/empty_bay``."""
        return self.out / "capture" / "empty_bay"

    def floor_file(self, method: str) -> Path:
        """The floor found with ``method``'s rig: ``calibration/floor_<method>.yaml``."""
        return self.out / "calibration" / f"floor_{method}.yaml"

    def scan_dir(self, vehicle: str, all_on: bool = False) -> Path:
        """The scan capture folder of ``vehicle`` (its name): ``capture/scan_<vehicle>``, or
        ``capture/scan_<vehicle>_all_on`` for the scan with every projector on at once (``all_on``)."""
        return self.out / "capture" / (f"scan_{vehicle}_all_on" if all_on else f"scan_{vehicle}")

    @property
    def figures(self) -> Path:
        """The folder of the report's pictures, ``figures``."""
        return self.out / "figures"

    def progress(self, stage: str, message: str = "", done: int = 0, total: int = 0) -> None:
        """Report the stage's own step (``total`` 0: a message)."""
        self.note(Progress(stage, done, total, message))

    def reporter(self, stage: str, start: int = 0, total: int | None = None, prefix: str = "") -> ProgressCallback:
        """The callback a library function of ``stage`` reports through: its reports under the
        stage's name, its steps those after ``start`` of ``total`` (:func:`calib.progress.within`)."""
        return within(self.note, start, total, stage=stage, prefix=prefix)

    @property
    def overlap_pairs(self) -> list[tuple[str, str]]:
        """The rig's overlap graph, as the network stages found it (``network.json``): found
        once, a few seconds of pose sampling, not again by every later stage."""
        return [tuple(p) for p in read_record(NetworkRecord, self.network_json).overlap_pairs]
