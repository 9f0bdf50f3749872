"""fusion.mesh: TSDF mesh of the fused car scan (true rig), its PLY, the pinhole depth image.

Tolerances, where a reader sees them:
- ≥ 90 % of the mesh's vertices within 3 cm of the true scene (body, tyres, windows, floor)
  (measured: median ≈ 8 mm, 90th percentile ≈ 22 mm at 1.5 cm voxels);
- the mesh spans ≥ 97 % of the car's length;
- the z-buffer keeps the nearest point of a pixel; PLY floats to 1e-6 m relative.
"""
import numpy as np
import pytest

from calib.transforms import transform_points
from fusion.errors import FusionInputError
from fusion.mesh import pinhole_depth_image, tsdf_mesh, write_mesh_ply
from fusion.open3d_backend import open3d
from scenes.paper_rig import paper_rig
from tests.fusion_scans import nearest_object, scan

NEAR_TRUTH_M = 0.03
NEAR_TRUTH_FRACTION = 0.90
LENGTH_COVERED = 0.97


@pytest.fixture(scope="module")
def car_mesh():
    sc = scan("car")
    return sc, tsdf_mesh(sc.cloud, sc.rig)


def test_the_mesh_lies_on_the_true_surfaces(car_mesh):
    sc, mesh = car_mesh
    assert len(mesh.faces) > 10000 and mesh.vertices.shape[1] == 3 and mesh.colours.dtype == np.uint8
    assert mesh.faces.min() >= 0 and mesh.faces.max() < len(mesh.vertices)
    world = transform_points(sc.rig.T_world_ref, mesh.vertices)
    _, dist, _ = nearest_object(world, sc.scene)
    assert np.mean(dist <= NEAR_TRUTH_M) >= NEAR_TRUTH_FRACTION, np.percentile(dist, [50, 90])
    above = world[world[:, 2] > 0.1]
    assert np.ptp(above[:, 0]) >= LENGTH_COVERED * sc.spec.length


def test_mesh_ply_round_trip(car_mesh, tmp_path):
    _, mesh = car_mesh
    path = write_mesh_ply(tmp_path / "car.ply", mesh)
    back = open3d().io.read_triangle_mesh(str(path))
    np.testing.assert_allclose(np.asarray(back.vertices), mesh.vertices, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(back.triangles), mesh.faces)
    np.testing.assert_array_equal(np.rint(np.asarray(back.vertex_colors) * 255).astype(np.uint8), mesh.colours)
    assert [p.name for p in tmp_path.iterdir()] == ["car.ply"]


def test_pinhole_depth_image_keeps_the_nearest_point():
    pts = np.array([[0.0, 0.0, 2.0], [0.0005, 0.0, 1.5], [0.5, 0.0, 1.0], [5.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    col = np.array([[10, 0, 0], [20, 0, 0], [30, 0, 0], [40, 0, 0], [50, 0, 0]], np.uint8)
    depth, colour = pinhole_depth_image(pts, col, 500.0, 500.0, 5.0, 4.0, 10, 8)
    assert depth.shape == (8, 10) and depth.dtype == np.float32
    assert depth[4, 5] == pytest.approx(1.5) and colour[4, 5, 0] == 20     # the nearer of two
    assert np.count_nonzero(depth) == 1      # 0.5/1.0 → u = 255 and 5/1 → out of view; z < 0 dropped


def test_tsdf_wants_the_rig_of_the_cloud_and_positive_lengths(car_mesh):
    sc, _ = car_mesh
    rig = paper_rig()
    small = type(rig)(tuple(s for s in rig.sensors if s.name != "K4"), rig.reference, rig.T_world_ref)
    with pytest.raises(FusionInputError, match=r"\['K4'\].*not in rig"):
        tsdf_mesh(sc.cloud, small)
    with pytest.raises(FusionInputError, match="voxel_m must be a length > 0"):
        tsdf_mesh(sc.cloud, rig, voxel_m=0.0)
    with pytest.raises(FusionInputError, match="expects a Mesh"):
        write_mesh_ply("m.ply", np.zeros((3, 3)))


def test_the_grid_made_as_large_as_the_views_need_gives_the_mesh_of_a_larger_one(car_mesh, monkeypatch):
    """The voxel grid holds room for the blocks the views touch (fusion.mesh.TSDF_HASH_ROOM per
    block), not a fixed 40 000: ten times the room gives the same vertices (Open3D lists them in
    its hash map's order, which varies from run to run: compared as sorted sets)."""
    import fusion.mesh as fm
    sc, mesh = car_mesh
    monkeypatch.setattr(fm, "TSDF_HASH_ROOM", 10 * fm.TSDF_HASH_ROOM)
    roomy = tsdf_mesh(sc.cloud, sc.rig)

    def rows(v):
        return v[np.lexsort(v.T[::-1])]
    assert mesh.vertices.shape == roomy.vertices.shape and len(mesh.faces) == len(roomy.faces)
    np.testing.assert_array_equal(rows(mesh.vertices), rows(roomy.vertices))
