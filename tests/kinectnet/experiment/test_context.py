"""kinectnet.experiment.context: the settings a run refuses, the vehicles it scans (a user's mesh
stood on the floor), the run folder's parts where docs/experiment.md says they are."""
import math
from pathlib import Path

import numpy as np
import pytest

from calib.errors import ModelError
from kinectnet.experiment import ExperimentSettings, check_vehicle_visible, resolve_vehicle
from kinectnet.experiment.context import Context


def test_depth_views_cannot_outnumber_the_views():
    with pytest.raises(ModelError, match=r"depth_views must be an integer from 0 to internal_views \(12\), found 13"):
        ExperimentSettings(internal_views=12, depth_views=13)


def test_a_users_mesh_vehicle_is_measured_and_placed_on_the_floor(tmp_path):
    """--vehicle FILE: a mesh (here the procedural van's body and tyres written as one PLY, lifted
    and shifted) is
    stood on the floor at the rig's origin, its true height and length taken from the mesh, its
    wheelbase unknown; the paper's rig sees it."""
    import trimesh
    from scenes.paper_rig import paper_rig
    from scenes.vehicles import VAN, build_vehicle
    parts = [trimesh.Trimesh(np.asarray(o.shape.vertices), np.asarray(o.shape.faces), process=False)
             for o in build_vehicle(VAN) if o.name == "van_body" or "tyre" in o.name]
    mesh = trimesh.util.concatenate(parts)
    mesh.apply_translation([0.7, -0.3, 0.25])
    path = tmp_path / "my_van.ply"
    mesh.export(path)
    choice = resolve_vehicle(str(path))
    assert choice.name == "my_van" and math.isnan(choice.truth.wheelbase_mm)
    assert choice.truth.height_mm == pytest.approx(1748.0, abs=0.01)     # mm, from the mesh's extent
    assert choice.truth.length_mm == pytest.approx(5093.0, abs=0.01)
    placed = np.asarray(choice.objects[0].shape.vertices) @ choice.objects[0].T_world_obj[:3, :3].T \
        + choice.objects[0].T_world_obj[:3, 3]
    assert placed[:, 2].min() == pytest.approx(0.0, abs=1e-9)            # on the floor
    assert np.ptp(placed[:, 0]) / 2 == pytest.approx(placed[:, 0].max(), abs=1e-9)   # centred along x
    seen = check_vehicle_visible(paper_rig(), choice)
    assert seen["K1"] > 100000                                            # px within 0.5–4 m


@pytest.mark.parametrize("field, value", [("internal_views", 0), ("per_pair", 0), ("paper_tries", -1),
                                          ("floor_frames", 2.5)])
def test_a_count_that_is_not_a_positive_integer_is_refused_naming_it(field, value):
    with pytest.raises(ModelError, match=rf"experiment settings: {field} must be a positive integer, "
                                         rf"found {value!r}"):
        ExperimentSettings(**{field: value})


def test_the_folder_parts_are_where_the_documentation_says():
    """docs/experiment.md's "The folder" (the stages write there, the report reads there)."""
    ctx = Context(Path("run"), rig=None, settings=ExperimentSettings(), vehicles=[], note=lambda p: None)
    got = {ctx.internal_capture_dir, ctx.internal_dir, ctx.network_capture_dir, ctx.rig_file("exact"),
           ctx.rig_file("paper"), ctx.network_json, ctx.floor_capture_dir, ctx.floor_file("exact"),
           ctx.scan_dir("car"), ctx.scan_dir("car", all_on=True), ctx.figures}
    assert {str(p.relative_to("run")) for p in got} == {
        "capture/internal", "calibration/internal", "capture/network", "calibration/rig_exact.yaml",
        "calibration/rig_paper.yaml", "calibration/network.json", "capture/empty_bay",
        "calibration/floor_exact.yaml", "capture/scan_car", "capture/scan_car_all_on", "figures"}
