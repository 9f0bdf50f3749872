"""Seeds derived from a run's seed: one frame's, one sensor's, one device's.

Every random stream of a run (a frame's speckle and quantisation noise, a simulated device's clock
offset, an accelerometer reading) draws its seed from the run's seed and the integers that name it
through ``numpy.random.SeedSequence``: streams named differently are independent, the same names
give the same seed on every machine, and adding a stream changes no other one's.
"""
from __future__ import annotations

import numpy as np


def derive_seed(*entropy: int) -> int:
    """A 32-bit seed drawn from ``entropy``, non-negative integers: the run's seed first, then
    what names the stream (sensor index, view, frame, …).

    Returns
    -------
    int
        In [0, 2**32), the same for the same integers in the same order.
    """
    return int(np.random.SeedSequence([int(e) for e in entropy]).generate_state(1)[0])
