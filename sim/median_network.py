"""The comparator network of the compiled 5 × 5 median (:mod:`sim.median_loops`), built and
checked here, and the loop's code written from it.

A median is a selection, so any correct selector gives OpenCV's ``medianBlur`` bits. OpenCV runs
its float 5 × 5 median as one 99-comparator network per pixel over 8 lanes, on one core. This one
shares work between neighbouring pixels: each column of 5 is sorted once (Knuth's 9-comparator
network) and read by the 5 windows that hold it; a window's first two and next two columns are
merged into sorted tens, the first ten merged with the fifth column and that with the second ten
(Batcher's odd-even merges, sizes padded to powers of two with +∞, the pads' comparators left out),
and every comparator that no path to the 13th output reads, or that never exchanges anything on
inputs whose columns are sorted, dropped. Those are found, and the networks proved, by the 0-1
principle: a network of compare-exchanges commutes with every monotone threshold, so it selects
the k-th value of all real inputs if it does of every input of 0s and 1s (here every one whose
columns are sorted, which the first stage guarantees). A comparator that never exchanges a 1
above a 0 never exchanges a real pair either.

``python -m sim.median_network`` prints the loop's body; ``tests/sim/test_median.py`` checks that
:mod:`sim.median_loops` holds what it prints and that the networks select the median.
"""
from __future__ import annotations

import itertools

import numpy as np

__all__ = ["SORT5", "loop_body", "median_networks", "merge", "pruned", "selects"]

#: A sorting network of 5 (Knuth, TAOCP 5.3.4: 9 comparators, the fewest): (i, j), i gets the min.
SORT5 = ((0, 1), (3, 4), (2, 4), (2, 3), (0, 3), (0, 2), (1, 4), (1, 3), (1, 2))


def _odd_even_merge(lo: int, n: int, r: int):
    """Batcher's odd-even merge of positions lo … lo + n − 1 (n a power of 2) at stride r."""
    step = 2 * r
    if step < n:
        yield from _odd_even_merge(lo, n, step)
        yield from _odd_even_merge(lo + r, n, step)
        for i in range(lo + r, lo + n - r, step):
            yield i, i + r
    else:
        yield lo, lo + r


def merge(a, b, pad: int):
    """Comparators (name, name) merging the sorted wires ``a`` and ``b`` (ascending lists of
    names), each padded to ``pad`` (a power of 2) with +∞: a comparator with a pad above a wire
    leaves the wire as it is, one with a pad below swaps the places the names stand at. Returns
    (comparators, the merged wires in ascending order)."""
    inf = None
    pos = list(a) + [inf] * (pad - len(a)) + list(b) + [inf] * (pad - len(b))
    out = []
    for i, j in _odd_even_merge(0, 2 * pad, 1):
        if pos[j] is inf:
            continue
        if pos[i] is inf:
            pos[i], pos[j] = pos[j], pos[i]
            continue
        out.append((pos[i], pos[j]))
    return out, [w for w in pos if w is not inf]


def _sorted_cases(groups) -> dict:
    """Every 0-1 input whose groups (ascending lists of wire names) are each sorted: name → (n,)."""
    cases = np.array(list(itertools.product(*[range(len(g) + 1) for g in groups])), np.int64)
    return {name: (rank >= cases[:, k]).astype(np.int8) for k, g in enumerate(groups)
            for rank, name in enumerate(g)}


def _run(comparators, cases: dict):
    """The wires after ``comparators`` on ``cases``, and whether each comparator ever exchanged."""
    v = dict(cases)
    exchanged = []
    for i, j in comparators:
        a, b = v[i], v[j]
        exchanged.append(bool(np.any(a > b)))
        v[i], v[j] = np.minimum(a, b), np.maximum(a, b)
    return v, exchanged


def pruned(comparators, groups, outputs):
    """``comparators`` less those that never exchange on the sorted-group 0-1 inputs and those no
    wire of ``outputs`` reads, as (i, j, min wanted, max wanted): a comparator whose max no later
    one reads is a min alone, and the other way round."""
    cases = _sorted_cases(groups)
    ces = list(comparators)
    while True:
        _, exchanged = _run(ces, cases)
        live, kept = set(outputs), []
        for (i, j), x in zip(reversed(ces), reversed(exchanged)):
            if x and (i in live or j in live):
                kept.append((i, j, i in live, j in live))
                live |= {i, j}
        kept.reverse()
        if [(i, j) for i, j, _, _ in kept] == ces:
            return kept
        ces = [(i, j) for i, j, _, _ in kept]


def selects(comparators, groups, wire: str, k: int) -> bool:
    """Whether ``wire`` holds the k-th smallest (1-based) of the inputs after ``comparators`` on
    every 0-1 input whose ``groups`` are sorted (by the 0-1 principle: on every real input)."""
    cases = _sorted_cases(groups)
    v, _ = _run([c[:2] for c in comparators], cases)
    ones = sum(cases.values())
    n = sum(len(g) for g in groups)
    return bool(np.array_equal(v[wire], (n - ones < k).astype(np.int8)))


def median_networks():
    """The shared stages' networks of the 5 × 5 median, pruned.

    Returns
    -------
    pair : list of (str, str, bool, bool)
        Merges sorted columns p0…p4 and q0…q4 into ten, in ``pair_out`` order.
    pair_out : list of str
    final : list of (str, str, bool, bool)
        From the sorted tens a0…a9 (first two columns), c0…c9 (third and fourth) and the sorted
        fifth column e0…e4, the median on wire ``median``.
    median : str
    """
    p, q = [f"p{i}" for i in range(5)], [f"q{i}" for i in range(5)]
    pair_ces, pair_out = merge(p, q, 8)
    a, c, e = [f"a{i}" for i in range(10)], [f"c{i}" for i in range(10)], [f"e{i}" for i in range(5)]
    first, ae = merge(a, e, 16)
    second, all25 = merge(ae, c, 32)
    median = all25[12]
    final = pruned(first + second, [a, c, e], [median])
    # every one of a pair's ten outputs is read by the final stage (checked in the tests)
    pair = pruned(pair_ces, [p, q], pair_out)
    return pair, pair_out, final, median


def _exchange(i: str, j: str, lo: bool, hi: bool) -> str:
    """One comparator as code: ``a if a < b else b`` is the min that vectorises (vminps), the
    same value as any min here (no NaN reaches the median)."""
    if lo and hi:
        return f"{i}, {j} = ({i}, {j}) if {i} < {j} else ({j}, {i})"
    if lo:
        return f"{i} = {i} if {i} < {j} else {j}"
    return f"{j} = {j} if {i} < {j} else {i}"


def loop_body(indent: str = "            ") -> tuple[list[str], list[str]]:
    """The compiled loop's two inner bodies: the column sort (reads ``v0…v4``, the column's rows
    top to bottom, leaves them sorted) and a pixel's median (reads columns ``x…x+4`` as
    ``A0…A4 … E0…E4``, sorted, and leaves the median in ``m``)."""
    sort = [indent + _exchange(f"v{i}", f"v{j}", True, True) for i, j in SORT5]
    pair, pair_out, final, median = median_networks()
    lines = []
    names = {}
    for left, right, ten in (("A", "B", "a"), ("C", "D", "c")):
        ren = {f"p{i}": f"{left}{i}" for i in range(5)} | {f"q{i}": f"{right}{i}" for i in range(5)}
        lines += [indent + _exchange(ren[i], ren[j], lo, hi) for i, j, lo, hi in pair]
        names |= {f"{ten}{k}": ren[w] for k, w in enumerate(pair_out)}
    names |= {f"e{i}": f"E{i}" for i in range(5)}
    lines += [indent + _exchange(names[i], names[j], lo, hi) for i, j, lo, hi in final]
    lines.append(f"{indent}m = {names[median]}")
    return sort, lines


if __name__ == "__main__":
    sort_lines, pixel_lines = loop_body()
    print("\n".join(["# column sort"] + sort_lines + ["# a pixel's median"] + pixel_lines))
