"""Scene geometry by hand: which squares of a checker print are ink, a wall's frame from its
normal, the floor, a moved object, and meshes and poses that are not what they claim refused."""
import numpy as np
import pytest

from calib.errors import ModelError
from calib.transforms import make_T, transform_points
from scenes.geometry import Box, CheckerTexture, Rectangle, SceneObject, TriangleMesh, floor, wall
from scenes.materials import CONCRETE, MATTE_WHITE, PAPER, TONER

S = 0.04
TEX = CheckerTexture((4, 3), S, (0.1, 0.2), TONER, PAPER)


def test_the_square_at_the_origins_upper_left_is_ink_and_they_alternate():
    # square (i, j) covers x ∈ [(i−1)·s, i·s] past the origin: (i, j) = (0, 0) lies just below-left of it
    h = S / 2
    pts = np.array([[0.1 - h, 0.2 - h, 0], [0.1 + h, 0.2 - h, 0], [0.1 + h, 0.2 + h, 0], [0.1 + 2.5 * S, 0.2 + h, 0],
                    [0.1 - 1.5 * S, 0.2, 0], [0.1 + 3.5 * S, 0.2, 0]])   # the last two: outside the 4 × 3 print
    assert TEX.is_ink(pts).tolist() == [True, False, True, True, False, False]
    nir, rgb = TEX(pts[:2])
    assert nir.tolist() == [TONER.nir_albedo, PAPER.nir_albedo]
    assert rgb.tolist() == [list(TONER.rgb_albedo), list(PAPER.rgb_albedo)]


def test_a_wall_faces_along_its_normal_and_keeps_its_width_horizontal():
    w = wall([1.0, 2.0, 1.5], [0.0, -2.0, 0.0], 4.0, 3.0)         # the normal need not be unit
    R, t = w.T_world_obj[:3, :3], w.T_world_obj[:3, 3]
    assert R[:, 2] == pytest.approx([0, -1, 0], abs=1e-12) and t == pytest.approx([1.0, 2.0, 1.5])
    assert R[2, 0] == pytest.approx(0.0, abs=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
    corner = transform_points(w.T_world_obj, np.array([[2.0, 1.5, 0.0]]))[0]   # the rectangle's corner
    assert abs(corner[0] - 1.0) == pytest.approx(2.0) and abs(corner[2] - 1.5) == pytest.approx(1.5)
    assert corner[1] == pytest.approx(2.0) and isinstance(w.shape, Rectangle) and w.shape.width_m == 4.0
    ceiling = wall([0, 0, 3.0], [0, 0, -1], 2, 2)                 # a horizontal one: y along the world's y
    assert ceiling.T_world_obj[:3, :3] == pytest.approx(np.array([[-1, 0, 0], [0, 1, 0], [0, 0, -1]]), abs=1e-12)
    f = floor(10.0)
    assert f.shape == Rectangle(10.0, 10.0) and f.material is CONCRETE and np.array_equal(f.T_world_obj, np.eye(4))


def test_a_moved_object_keeps_its_shape_material_and_print():
    obj = SceneObject("board", Box((0.1, 0.2, 0.3)), MATTE_WHITE, np.eye(4), TEX)
    T = make_T(np.eye(3), [0.0, 0.0, 2.0])
    m = obj.moved(T)
    assert (m.name, m.shape, m.material, m.texture) == (obj.name, obj.shape, obj.material, obj.texture)
    assert np.array_equal(m.T_world_obj, T) and np.array_equal(obj.T_world_obj, np.eye(4))


def test_meshes_of_the_wrong_shape_or_indices_and_non_rigid_poses_are_refused():
    v = np.zeros((3, 3))
    with pytest.raises(ModelError, match=r"triangle mesh needs vertices \(V, 3\) and faces \(F, 3\), found "
                                         r"\(3, 2\) and \(1, 3\)"):
        TriangleMesh(np.zeros((3, 2)), [[0, 1, 2]])
    with pytest.raises(ModelError, match=r"triangle mesh faces index vertices 0\.\.2, found 0\.\.3"):
        TriangleMesh(v, [[0, 1, 3]])
    assert TriangleMesh(v, [[0, 1, 2]]).faces.dtype == np.int64
    with pytest.raises(ModelError, match=r"object 'skewed': T_world_obj"):
        SceneObject("skewed", Box((1, 1, 1)), MATTE_WHITE, np.diag([2.0, 1.0, 1.0, 1.0]))
