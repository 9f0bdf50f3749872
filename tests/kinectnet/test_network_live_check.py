"""kinectnet.network.render_placements' live check beside the rendering (issue 18): the next
placement is rendered while this one's colour images are searched, as if this one is kept. The
placements kept, their numbers, seeds and frames must be those of checking each placement before
rendering the next: a refused placement leaves no gap in the numbering, and the candidate after it
is rendered again with its real number. And ``lit_per_pair``: the placements past each pair's
first N carry colour alone, the same colour images as with every stream."""
import numpy as np
import pytest

import kinectnet.network as network
from kinectnet.network import NETWORK_STREAMS, PLACEMENT_TILT_DEG, render_placements
from kinectnet.pair_views import pair_board_poses
from scenes.geometry import floor
from scenes.paper_rig import paper_rig
from scenes.scene import Scene
from scenes.targets import PAPER_BOARD as B
import sim.renderer as renderer_module
from sim.renderer import KinectRenderer
from tests import seeds

PAIR = ("K0", "K1")


def _drawn_poses(rig, per_pair, seed):
    """The poses render_placements draws for PAIR (the first pair: the generator's first draws)."""
    return pair_board_poses(rig, *PAIR, per_pair * 4, np.random.default_rng(seed), board=B,
                            tilt_deg=PLACEMENT_TILT_DEG)


def _fresh(rig, T, sensor, seed, streams, lit):
    other = PAIR[1] if sensor == PAIR[0] else PAIR[0]
    renderer = KinectRenderer(rig.kinect(sensor), name=sensor)
    proj = (KinectRenderer(rig.kinect(other), name=other).projector(rig.T_world_sensor(other)),) if lit else ()
    return renderer.render(Scene((B.scene_object(T), floor())), rig.T_world_sensor(sensor), streams, seed=seed,
                           other_projectors=proj)


def test_a_refused_placement_leaves_no_gap_and_the_next_is_rendered_with_its_own_number(monkeypatch):
    rig, seed, per_pair = paper_rig(), seeds.seed(0), 3
    calls = []
    search = network.find_placement_corners

    def refuse_the_second(images, pattern_size):
        # every other candidate kept, whatever the search finds in it (a far board the search
        # misses under some seeds would be refused as well): the test is of the numbering; a
        # kept candidate carries the search's corners where it found some, else a stand-in
        found = search(images, pattern_size)
        out = [None, None] if len(calls) == 1 else [c if c is not None else np.full((48, 2), -1.0) for c in found]
        calls.append(out)
        return out

    monkeypatch.setattr(network, "find_placement_corners", refuse_the_second)
    colour_views = []
    render_view = renderer_module.render_view

    def counting(mscene, camera, T, samples, band, *args, **kwargs):
        colour_views.append(band) if band == "rgb" else None
        return render_view(mscene, camera, T, samples, band, *args, **kwargs)

    monkeypatch.setattr(renderer_module, "render_view", counting)
    placements = render_placements(rig, per_pair, seed, pairs=[PAIR], streams=("rgb",))
    poses = _drawn_poses(rig, per_pair, seed)
    assert len(calls) == per_pair + 1                       # one candidate refused
    # four poses rendered (the refused one's successor twice: first as a guess under the wrong
    # number): the second time it was answered from the renderers' kept colour views
    assert len(colour_views) == 4 * len(PAIR)
    assert [p.index for p in placements] == list(range(per_pair))
    # the second pose drawn was refused: the kept ones are the 1st, 3rd and 4th
    for p, T in zip(placements, (poses[0], poses[2], poses[3])):
        assert np.array_equal(p.T_world_board, T)
        for k, s in enumerate(PAIR):
            assert p.seeds[s] == seed * 1_000_003 + p.index * 2 + k
            assert np.array_equal(p.frames[s].rgb, _fresh(rig, T, s, p.seeds[s], ("rgb",), False).rgb), (p.index, s)
    # each kept placement carries the corners of the search that kept it (the 1st, 3rd, 4th call)
    for p, kept_by in zip(placements, (calls[0], calls[2], calls[3])):
        for k, s in enumerate(PAIR):
            assert p.rgb_corners[s] is kept_by[k] and p.rgb_corners[s].shape == (48, 2)


def test_past_lit_per_pair_a_placement_has_colour_alone_and_the_same_colour():
    rig, seed = paper_rig(), seeds.seed(1)
    placements = render_placements(rig, 2, seed, pairs=[PAIR], lit_per_pair=1)
    first, second = placements
    for s in PAIR:
        assert first.frames[s].ir is not None and first.frames[s].raw_depth is not None
        assert second.frames[s].ir is None and second.frames[s].raw_depth is None
        full = _fresh(rig, second.T_world_board, s, second.seeds[s], NETWORK_STREAMS, True)
        assert np.array_equal(second.frames[s].rgb, full.rgb), s
        assert np.array_equal(second.frames[s].bayer, full.bayer), s


def test_a_pair_with_too_few_boards_found_is_named(monkeypatch):
    monkeypatch.setattr(network, "find_placement_corners", lambda images, pattern_size: [None] * len(images))
    with pytest.raises(network.PlacementError, match=r"pair \(K0, K1\): only 0 of 2 placements .* in 8 drawn poses"):
        render_placements(paper_rig(), 2, seeds.seed(0), pairs=[PAIR], streams=("rgb",))


def test_a_guess_that_fails_to_render_raises_only_if_it_comes_true(monkeypatch):
    """The next candidate is rendered before this one's check; if that render raises and this
    placement is then refused, the capture goes on with another pose of this pair, as checking
    first would have — the error is raised only where that candidate is really rendered. Made to
    fail by raising the guess's error at once."""
    rig, seed = paper_rig(), seeds.seed(0)
    poses = _drawn_poses(rig, 2, seed)
    searched, rendered = [], []
    search = network.find_placement_corners

    def refuse_the_first(images, pattern_size):
        # every later candidate kept whatever the search finds (as refuse_the_second above)
        searched.append(1)
        found = search(images, pattern_size)
        return [None, None] if len(searched) == 1 else [c if c is not None else np.full((48, 2), -1.0) for c in found]

    class FailsOnTheGuess(network.FrameJob):
        def __call__(self):
            rendered.append(self.seed)
            # frames 1–2: the first candidate; frame 3: the guess (the second pose as placement
            # 1) rendered while the first is checked — and the first is refused
            if len(rendered) == 3:
                raise RuntimeError("a render that checking first never makes")
            return super().__call__()

    monkeypatch.setattr(network, "find_placement_corners", refuse_the_first)
    monkeypatch.setattr(network, "FrameJob", FailsOnTheGuess)
    got = render_placements(rig, 2, seed, pairs=[PAIR], streams=("rgb",))
    assert [p.index for p in got] == [0, 1]
    assert np.array_equal(got[0].T_world_board, poses[1]) and np.array_equal(got[1].T_world_board, poses[2])
    assert got[0].seeds == {PAIR[0]: seed * 1_000_003, PAIR[1]: seed * 1_000_003 + 1}
