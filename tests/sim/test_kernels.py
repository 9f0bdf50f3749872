"""The shading kernel against the point-light law: a matte wall 2 m in front of the camera, a
lamp at the camera, each ray's value ρ·(ambient + I·cosθ/r²) — on axis and 30° off it, in both
bands — a ray that hits nothing dark; the material tables per band, and a texture the
renderer cannot evaluate refused, naming the object."""
import numpy as np
import pytest

from scenes.geometry import CheckerTexture, Rectangle, SceneObject, wall
from scenes.materials import GLASS, MATTE_WHITE, PAPER, TONER
from scenes.scene import Lamp, Scene
from sim.errors import TextureTypeError
from sim.kernels import MaterialTables, shade_rays
from sim.mitsuba_backend import mitsuba
from sim.raycast import MitsubaScene

X = np.tan(np.radians(30.0))
DIRS = np.array([[0.0, 0.0, 1.0], [X, 0.0, 1.0], [0.0, 0.0, -1.0]])   # on axis, 30° right, backwards
DIRS /= np.linalg.norm(DIRS, axis=1, keepdims=True)
WALL = Scene((wall([0, 0, 2.0], [0, 0, -1], 6, 6, material=MATTE_WHITE),))


def _shade(band, lamp, ambient):
    mi = mitsuba()
    ms = MitsubaScene(WALL, band)
    d = mi.Vector3f(*(np.ascontiguousarray(DIRS[:, c], dtype=np.float32) for c in range(3)))
    return shade_rays(ms, ms.tables, d, np.eye(4), band, lamps=[lamp], ambient=ambient)


def _by_hand():
    """Distance along each ray, and cosθ/r² of a lamp at the camera: the wall's normal is the
    axis, so cosθ = 2/r and the light falls as 2/r³."""
    r = np.array([2.0, 2.0 / np.cos(np.radians(30.0))])
    return r, 2.0 / r ** 3


def test_a_lamp_at_the_camera_lights_a_matte_wall_by_cos_over_r_squared_in_the_ir():
    out = _shade("nir", Lamp((0.0, 0.0, 0.0), nir_intensity=2.0), 0.1)
    r, law = _by_hand()
    assert out["t"][:2] == pytest.approx(r, rel=1e-5) and out["t"][2] == np.inf
    assert out["obj"].tolist() == [0, 0, -1]
    assert out["other"][:2] == pytest.approx(0.75 * (0.1 + 2.0 * law), rel=1e-4)
    assert out["other"][2] == 0.0 and np.all(out["laser"] == 0.0)      # no projector, nothing hit
    assert out["key"][:2] == pytest.approx([0.75, 0.75])


def test_the_colour_band_lights_each_channel_by_its_own_intensity():
    out = _shade("rgb", Lamp((0.0, 0.0, 0.0), rgb_intensity=(1.0, 0.5, 0.25)), (0.2, 0.0, 0.0))
    _, law = _by_hand()
    want = 0.75 * (np.array([0.2, 0.0, 0.0]) + np.outer(law, [1.0, 0.5, 0.25]))
    assert out["rgb"][:2] == pytest.approx(want, rel=1e-4)
    assert np.all(out["rgb"][2] == 0.0)


def test_the_tables_take_a_checkers_paper_and_ink_and_drop_the_glossy_lobe_of_glass_in_the_ir():
    board = SceneObject("board", Rectangle(0.4, 0.3), PAPER, np.eye(4),
                        CheckerTexture((9, 7), 0.04, (0.0, 0.0), TONER, PAPER))
    pane = SceneObject("pane", Rectangle(0.3, 0.3), GLASS, np.eye(4))
    scene = Scene((board, pane))
    nir, rgb = MaterialTables(scene, "nir"), MaterialTables(scene, "rgb")
    assert np.array(nir.base_nir) == pytest.approx([PAPER.nir_albedo, GLASS.nir_albedo])
    assert np.array(nir.ink_nir) == pytest.approx([TONER.nir_albedo, 0.0])
    assert np.array(nir.has_tex).tolist() == [True, False] and nir.any_tex
    assert np.array(nir.ks) == pytest.approx([PAPER.specular, 0.0])           # the pane's lobe is gone
    assert np.array(rgb.ks) == pytest.approx([PAPER.specular, GLASS.specular])  # and kept for colour
    assert np.array(rgb.sq)[0] == pytest.approx(0.04) and np.array(rgb.nx)[0] == 9 and np.array(rgb.ny)[0] == 7


def test_a_texture_the_renderer_cannot_evaluate_is_refused_naming_the_object():
    class Marble:
        pass
    scene = Scene((SceneObject("statue", Rectangle(1.0, 1.0), PAPER, np.eye(4), Marble()),))
    with pytest.raises(TextureTypeError, match=r"object 'statue': the renderer evaluates CheckerTexture, "
                                               r"found Marble"):
        MaterialTables(scene, "rgb")
