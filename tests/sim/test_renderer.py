"""The renderer's requests and frames: the same seed gives the same frames (and the truth no
noise), the frame says whether the projector was on and what each IR pixel looks at, a copy
keeps that truth unmade, and a sensor that sees nothing or a stream it does not have is refused,
naming the sensor."""
import numpy as np
import pytest

from calib.transforms import make_T
from scenes.geometry import Box, Rectangle, SceneObject, wall
from scenes.materials import MATTE_WHITE, Material
from scenes.scene import Scene, lamps_beside
from sim.errors import NothingInViewError
from tests import seeds

GLASS = Material("glass", 0.05, (0.1, 0.1, 0.1), nir_transmission=0.9)   # tests/sim/test_raycast.py's pane


def test_same_seed_same_frames(renderer_k1, k1):
    from scenes.targets import PAPER_BOARD
    from sim.renderer import KinectRenderer
    scene = Scene((PAPER_BOARD.scene_object(make_T(np.eye(3), [-0.15, -0.1, 1.0])),
                   wall([0, 0, 2.5], [0, 0, -1], 6, 6)), lamps_beside(np.eye(4)))
    a = renderer_k1.render(scene, np.eye(4), streams=("ir_projector", "depth", "rgb"), seed=seeds.seed(11))
    # another renderer: one renderer keeps its depths by IR image and would not match again
    b = KinectRenderer(k1, name="K1").render(scene, np.eye(4), streams=("ir_projector", "depth", "rgb"),
                                             seed=seeds.seed(11))
    c = renderer_k1.render(scene, np.eye(4), streams=("ir_projector", "depth", "rgb"), seed=seeds.seed(12))
    for name in ("ir", "raw_depth", "bayer", "rgb", "z_true"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert not np.array_equal(a.ir, c.ir) and not np.array_equal(a.bayer, c.bayer)
    np.testing.assert_array_equal(a.z_true, c.z_true)  # the truth does not depend on noise


def test_the_colour_image_is_drawn_beside_the_depth_and_is_the_one_drawn_alone(renderer_k1, monkeypatch):
    """The colour image of a frame with depth is drawn on another thread (calib.parallel.beside)
    from its own seed: the same bits as a frame of colour alone; a frame that fails raises its
    own error with the colour image asked for too."""
    import threading

    from scenes.targets import PAPER_BOARD
    scene = Scene((PAPER_BOARD.scene_object(make_T(np.eye(3), [-0.15, -0.1, 1.0])),
                   wall([0, 0, 2.5], [0, 0, -1], 6, 6)), lamps_beside(np.eye(4)))
    threads = []
    drawn = renderer_k1.render_rgb

    def spy(*args):
        threads.append(threading.get_ident())
        return drawn(*args)
    monkeypatch.setattr(renderer_k1, "render_rgb", spy)
    both = renderer_k1.render(scene, np.eye(4), streams=("ir_projector", "depth", "rgb"), seed=seeds.seed(21))
    alone = renderer_k1.render(scene, np.eye(4), streams=("rgb",), seed=seeds.seed(21))
    assert threads[0] != threading.get_ident() and threads[1] == threading.get_ident()
    np.testing.assert_array_equal(both.bayer, alone.bayer)
    np.testing.assert_array_equal(both.rgb, alone.rgb)
    assert both.raw_depth is not None
    behind = Scene((wall([0, 0, -3.0], [0, 0, 1], 4, 4),))
    with pytest.raises(NothingInViewError, match="K1 sees nothing"):
        renderer_k1.render(behind, np.eye(4), streams=("depth", "rgb"))


def test_sensor_that_sees_nothing(renderer_k1):
    scene = Scene((wall([0, 0, -3.0], [0, 0, 1], 4, 4),))  # behind the camera
    with pytest.raises(NothingInViewError, match="K1 sees nothing"):
        renderer_k1.render(scene, np.eye(4), streams=("depth",))


def test_unknown_stream(renderer_k1):
    from sim.errors import RenderRequestError
    with pytest.raises(RenderRequestError, match="K1: unknown stream"):
        renderer_k1.render(Scene(), np.eye(4), streams=("thermal",))
    with pytest.raises(RenderRequestError, match="one IR image"):
        renderer_k1.render(Scene(), np.eye(4), streams=("ir_lamps", "ir_projector"))


def test_frame_flags(renderer_k1):
    scene = Scene((wall([0, 0, 2.0], [0, 0, -1], 6, 6),))
    assert renderer_k1.render(scene, np.eye(4), streams=("rgb",)).ir_projector is None
    assert renderer_k1.render(scene, np.eye(4), streams=("ir_projector",)).ir_projector is True
    assert renderer_k1.render(scene, np.eye(4), streams=("ir_lamps",)).ir_projector is False


def test_frame_knows_what_each_ir_pixel_looks_at(renderer_k1, k1):
    """ir_object names the first surface of each IR pixel-centre ray, glass included; z_true is
    that of what the IR reaches, behind the pane."""
    from sim.errors import RenderRequestError
    centre = np.array([0.2, 0.1, 1.0])
    sc = Scene((wall([0, 0, 3.0], [0, 0, -1], 8, 8, name="back"),
                SceneObject("pane", Rectangle(0.3, 0.3), GLASS, make_T(np.eye(3), centre)),
                SceneObject("box", Box((0.2, 0.2, 0.2)), MATTE_WHITE, make_T(np.eye(3), [-0.4, 0, 1.5]))))
    f = renderer_k1.render(sc, np.eye(4), streams=("depth",), seed=1)
    assert f.ir_object.shape == (480, 640) and f.ir_object.dtype == np.int16
    assert f.object_names == ("back", "pane", "box")
    u, v = k1.ir.project(centre[None])[0]
    px = (int(round(v)), int(round(u)))
    assert f.object_names[f.ir_object[px]] == "pane"
    assert f.z_true[px] == pytest.approx(3.0, abs=1e-4)       # the back wall, through the glass
    pane = f.object_mask("pane")
    # a 0.3 m square at 1 m covers ≈ (0.3·f)² pixels (lens distortion and the slant: within 10 %)
    assert pane.sum() == pytest.approx((0.3 * k1.ir.fx) ** 2, rel=0.1)
    box = f.object_mask(("box", "tri"))
    assert not (box & pane).any() and box.sum() > 1000
    assert (f.ir_object == -1).sum() == 0                     # the back wall fills the view
    with pytest.raises(RenderRequestError, match="no scene object's name starts with 'car'"):
        f.object_mask("car")


def test_a_frame_copied_without_its_z_truth_keeps_its_object_truth_unmade(renderer_k1):
    """KinectFrame.replaced copies a frame without casting its lazy ir_object (dataclasses.replace
    reads every field, and so cast it: 0.15 s a frame in every capture that drops z_true); read
    later, it is the original's."""
    sc = Scene((wall([0, 0, 3.0], [0, 0, -1], 8, 8, name="back"),))
    f = renderer_k1.render(sc, np.eye(4), streams=("depth",), seed=1)
    g = f.replaced(z_true=None)
    assert g.z_true is None and f.z_true is not None and g.raw_depth is f.raw_depth
    assert g.__dict__["ir_object"] is None and g.__dict__["object_truth"] is not None   # not cast yet
    assert np.array_equal(g.ir_object, f.ir_object) and (g.ir_object == 0).all()
    with pytest.raises(TypeError, match="no field"):
        f.replaced(z_truth=None)


def test_true_z_of_a_wall_square_on_is_its_distance_at_every_pixel(renderer_k1):
    """z along the optical axis, not the distance along each ray: 2.5 m everywhere for a wall 2 m
    beyond the world origin seen from 0.5 m behind it (the corner rays are 1.3 × longer)."""
    z = renderer_k1.true_z(Scene((wall([0, 0, 2.0], [0, 0, -1], 8, 8),)), make_T(np.eye(3), [0.0, 0.0, -0.5]))
    assert z.shape == (480, 640) and np.isfinite(z).all()
    assert np.abs(z - 2.5).max() < 1e-5


def test_a_frame_without_object_truth_refuses_an_object_mask_naming_the_sensor():
    from sim.errors import RenderRequestError
    from sim.renderer import KinectFrame
    with pytest.raises(RenderRequestError, match=r"^sensor K7: this frame carries no object truth \(ir_object\)$"):
        KinectFrame("K7").object_mask("car")


def _board_scene(x=-0.15):
    from scenes.targets import PAPER_BOARD
    return Scene((PAPER_BOARD.scene_object(make_T(np.eye(3), [x, -0.1, 1.0])),
                  wall([0, 0, 2.5], [0, 0, -1], 6, 6)), lamps_beside(np.eye(4)))


def test_a_static_scene_rendered_again_is_the_frame_rendered_afresh(k1):
    """The noise-free views kept between frames of a scene that stands still give the frames a
    new renderer (nothing kept) renders, bit for bit."""
    from sim.renderer import KinectRenderer
    scene = _board_scene()
    kept = KinectRenderer(k1, name="K1")
    for streams, seed in ((("ir_projector", "depth", "rgb"), 3), (("ir_lamps", "rgb"), 4)):
        kept.render(scene, np.eye(4), streams, seed=seeds.seed(seed + 10))    # fills the cache
        again = kept.render(scene, np.eye(4), streams, seed=seeds.seed(seed))
        fresh = KinectRenderer(k1, name="K1").render(scene, np.eye(4), streams, seed=seeds.seed(seed))
        for name in ("ir", "raw_depth", "bayer", "rgb", "z_true"):
            np.testing.assert_array_equal(getattr(again, name), getattr(fresh, name), err_msg=f"{streams}: {name}")
    assert kept._views, "nothing was kept"


def test_a_moved_sensor_a_new_scene_or_another_projector_is_rendered_anew(renderer_k1):
    # Made to fail by leaving the pose, the projectors or the scene out of the cache's key.
    scene = _board_scene()
    base = renderer_k1.render(scene, np.eye(4), ("ir_projector",), seed=1)
    for streams in (("ir_projector",), ("ir_lamps",)):    # the lamps stay where they are
        renderer_k1.render(scene, np.eye(4), streams, seed=1)
        moved = renderer_k1.render(scene, make_T(np.eye(3), [0.03, 0, 0]), streams, seed=1)
        assert not np.array_equal(base.z_true, moved.z_true, equal_nan=True), streams
    other = renderer_k1.projector(make_T(np.eye(3), [0.5, 0, 0]))
    lit = renderer_k1.render(scene, np.eye(4), ("ir_projector",), seed=1, other_projectors=[other])
    np.testing.assert_array_equal(lit.z_true, base.z_true)
    assert lit.ir.astype(np.int64).sum() > base.ir.astype(np.int64).sum() + 10_000   # the second pattern's light
    new_scene = renderer_k1.render(_board_scene(x=-0.1), np.eye(4), ("ir_projector",), seed=1)
    assert not np.array_equal(base.z_true, new_scene.z_true, equal_nan=True)
    np.testing.assert_array_equal(renderer_k1.render(scene, np.eye(4), ("ir_projector",), seed=1).ir, base.ir)


def test_an_ir_image_matched_again_gives_its_depth_kept_and_another_is_matched_anew(k1, monkeypatch):
    """render_depth keeps the last depths by their IR image: the same image (another array of
    the same bytes) returns a copy of the first depth without matching; an image one count
    different, or ``memo=False``, is matched anew, and its depth is what a new renderer gives.
    Made to fail by keying the memo on the image's shape alone."""
    from sim.renderer import KinectRenderer
    r = KinectRenderer(k1, name="K1")
    ir = r.render(_board_scene(), np.eye(4), ("ir_projector",), seed=seeds.seed(5)).ir
    matched = []
    real = KinectRenderer._depth_of
    monkeypatch.setattr(KinectRenderer, "_depth_of", lambda self, img: matched.append(1) or real(self, img))
    first = r.render_depth(ir)
    again = r.render_depth(ir.copy())
    assert len(matched) == 1 and again is not first
    np.testing.assert_array_equal(again, first)
    first[:] = 0                                                  # the kept depth is a copy
    np.testing.assert_array_equal(r.render_depth(ir), again)
    other = ir.copy()
    other[240, 320] += 1
    moved = r.render_depth(other)
    assert len(matched) == 2
    np.testing.assert_array_equal(moved, KinectRenderer(k1, name="K1").render_depth(other))
    r.render_depth(ir, memo=False)
    assert len(matched) == 4                     # memo=False, and the new renderer's own


def test_renderers_of_one_sensor_model_share_its_matcher_and_another_model_gets_its_own(k1):
    """A matcher (the chip's reference image) is a function of the sensor's model and the render
    settings: a second renderer of the same model reuses it and gives the same depth; a unit with
    another depth model or other settings is matched against its own. Made to fail by keying the
    matchers on the IR camera alone."""
    import dataclasses
    from sim.renderer import KinectRenderer, RenderSettings
    a, b = KinectRenderer(k1, name="K1"), KinectRenderer(k1, name="K1 again")
    assert a.matcher is b.matcher
    ir = a.render(_board_scene(), np.eye(4), ("ir_projector",), seed=seeds.seed(6)).ir
    np.testing.assert_array_equal(a.render_depth(ir), b.render_depth(ir, memo=False))
    other_unit = k1.with_(depth=dataclasses.replace(k1.depth, reference_distance_m=k1.depth.reference_distance_m + 0.2))
    assert KinectRenderer(other_unit, name="K1b").matcher is not a.matcher
    other_settings = RenderSettings(projector_power=RenderSettings().projector_power * 1.5)
    assert KinectRenderer(k1, other_settings, name="K1c").matcher is not a.matcher


def test_both_bands_share_one_loaded_scene_unless_glass_splits_them(k1, monkeypatch):
    """The IR and colour views of a scene without clear glass are cast in one loaded Mitsuba
    scene (the same shapes), and render what two loads render; a pane that passes the IR needs a
    scene of its own per band."""
    import sim.raycast as raycast
    from scenes.targets import PAPER_BOARD
    from sim.renderer import KinectRenderer
    loads = []
    real = raycast.MitsubaScene._load
    monkeypatch.setattr(raycast.MitsubaScene, "_load", lambda self, scene, band: (loads.append(band),
                                                                               real(self, scene, band))[1])
    board = Scene((PAPER_BOARD.scene_object(make_T(np.eye(3), [-0.15, -0.1, 1.0])),
                   wall([0, 0, 2.5], [0, 0, -1], 6, 6)), lamps_beside(np.eye(4)))
    pane = SceneObject("pane", Rectangle(1.0, 1.0), GLASS, make_T(np.eye(3), [0.0, 0.0, 0.8]))
    glazed = Scene(board.objects + (pane,), board.lamps)
    streams = ("ir_lamps", "rgb")
    for scene, expected in ((board, ["nir"]), (glazed, ["nir", "rgb"])):
        loads.clear()
        shared = KinectRenderer(k1, name="K1").render(scene, np.eye(4), streams, seed=seeds.seed(3))
        assert loads == expected
        with monkeypatch.context() as m:            # every band loaded on its own
            m.setattr(raycast.MitsubaScene, "in_band", lambda self, band: raycast.MitsubaScene(self.scene, band))
            loads.clear()
            apart = KinectRenderer(k1, name="K1").render(scene, np.eye(4), streams, seed=seeds.seed(3))
            assert loads == ["nir", "rgb"]
        for name in ("ir", "bayer", "rgb"):
            np.testing.assert_array_equal(getattr(shared, name), getattr(apart, name), err_msg=name)
