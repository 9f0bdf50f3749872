"""sim.seeds: the one derivation of a stream's seed from the run's seed."""
import numpy as np
import pytest

from sim.seeds import derive_seed


def test_the_derivation_is_pinned():
    # Every render of every run draws its noise from these seeds: a changed derivation changes
    # every capture a seed made before (and the stored numerics fingerprints), so it is pinned.
    # SeedSequence hashes integers only: the same on every machine and numpy version since 1.17.
    assert derive_seed(0) == 2968811710
    assert derive_seed(7, 0, 3, 1) == 2211917656                 # run 7, sensor 0, view 3, frame 1
    assert derive_seed(2 ** 63 - 1, 10_000) == 1482594839        # the largest seed the CLI takes


def test_streams_named_differently_draw_different_seeds():
    names = [(7, s, v, k) for s in range(3) for v in range(4) for k in range(2)]
    seeds = [derive_seed(*n) for n in names]
    assert len(set(seeds)) == len(names)                          # order and place of each name count
    assert derive_seed(7, 0, 3, 1) != derive_seed(7, 1, 3, 0)
    assert all(0 <= s < 2 ** 32 for s in seeds)
    assert derive_seed(np.int64(7), 0, 3, 1) == derive_seed(7, 0, 3, 1)


def test_a_negative_entropy_is_refused():
    with pytest.raises(ValueError):                               # numpy's own refusal
        derive_seed(-1)
