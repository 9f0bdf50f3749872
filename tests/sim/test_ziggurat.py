"""The compiled normal draws (``sim.ziggurat``) against NumPy's own.

Every rendered IR and colour frame's noise comes from them, and the numerics fingerprint
(``test_numerics_fingerprint.py``) stores images made with NumPy's draws: the compiled loop must
give NumPy's bits, leave the generator where NumPy leaves it (the frame's next draw follows), and
do so on every bit generator NumPy has, in the tail beyond r = 3.654 (a rejection loop of its
own, ≈ 1 draw in 4 000) and in the wedges (≈ 1 in 100) as well as in the boxes.
"""
import threading

import numpy as np
import pytest

from sim.ziggurat import _R, standard_normal_f32

BIT_GENERATORS = (np.random.PCG64, np.random.PCG64DXSM, np.random.SFC64, np.random.MT19937, np.random.Philox)


def _pair(bit_generator, seed):
    return np.random.Generator(bit_generator(seed)), np.random.Generator(bit_generator(seed))


def _state_items(state, path=""):
    """A bit generator's state (nested dicts of ints and arrays) as (path, value) pairs."""
    for key, value in sorted(state.items()):
        if isinstance(value, dict):
            yield from _state_items(value, f"{path}{key}.")
        else:
            yield f"{path}{key}", np.asarray(value).tolist()


def _same(a: np.random.Generator, b: np.random.Generator, x, y):
    assert x.dtype == y.dtype == np.float32 and x.shape == y.shape
    np.testing.assert_array_equal(x.view(np.uint32), y.view(np.uint32))
    assert list(_state_items(a.bit_generator.state)) == list(_state_items(b.bit_generator.state))
    assert a.random() == b.random()


@pytest.mark.parametrize("bit_generator", BIT_GENERATORS, ids=lambda b: b.__name__)
@pytest.mark.parametrize("shape", [0, 1, 2, 3, 1001, (480, 640)])
def test_the_draws_and_the_state_after_are_numpys(bit_generator, shape):
    for seed in range(6):
        a, b = _pair(bit_generator, seed)
        if seed % 2:      # half a word left buffered by a 32-bit draw: the next word is that half
            a.integers(0, 2 ** 32, 3, dtype=np.uint32)
            b.integers(0, 2 ** 32, 3, dtype=np.uint32)
        _same(a, b, a.standard_normal(shape, dtype=np.float32), standard_normal_f32(b, shape))


def test_the_tail_and_the_wedges_are_numpys():
    """3 million draws: ≈ 800 beyond r, each from the tail's own loop (two words through
    ``log1pf`` per try), and ≈ 30 000 decided in a wedge (a word through ``exp``)."""
    a, b = _pair(np.random.PCG64, 11)
    x = a.standard_normal(3_000_000, dtype=np.float32)
    y = standard_normal_f32(b, 3_000_000)
    _same(a, b, x, y)
    assert np.count_nonzero(np.abs(y) > np.float32(_R)) > 500


def test_two_generators_on_two_threads_each_give_their_own_draws():
    """The loop releases the GIL and holds only its own generator's lock."""
    results = {}

    def draw(seed):
        results[seed] = standard_normal_f32(np.random.default_rng(seed), 400_000)

    threads = [threading.Thread(target=draw, args=(s,)) for s in (1, 2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for s in (1, 2):
        np.testing.assert_array_equal(results[s], np.random.default_rng(s).standard_normal(400_000, dtype=np.float32))
