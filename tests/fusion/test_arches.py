"""Wheel arches and tyres on a synthetic side panel of known geometry: a 4 m side, its flat
panel points 5 mm apart, two arches of radius 0.35 m centred at u = 1.0 and 3.0 m, 0.30 m up,
each with a tyre of radius 0.30 m recessed 35 mm; the circle fit on exact and on stray points."""
import numpy as np
import pytest

from fusion.arches import Arch, fit_circle, tyre_circle, wheel_arches
from fusion.errors import MeasurementError

CENTRES_U = (1.0, 3.0)
CENTRE_H, ARCH_R, TYRE_R, TYRE_W = 0.30, 0.35, 0.30, 0.035
HEIGHT_M = 1.4                          # arches are looked for below half of it


def _side(with_tyres=True, dropout=False):
    """(u, w, h) of the panel (w = 0) from h = 0.15 to 0.65 m, less the arches; the tyres' faces
    (w = 35 mm) inside them, above the floor; with ``dropout`` a 32 cm round hole in the panel
    between the arches (no depth there, closed below by panel)."""
    g = np.arange(0.0, 4.0, 0.005)
    hh = np.arange(0.0, 0.65, 0.005)
    U, H = np.meshgrid(g, hh)
    U, H = U.ravel(), H.ravel()
    d = np.min([np.hypot(U - c, H - CENTRE_H) for c in CENTRES_U], axis=0)
    panel = (H >= 0.15) & (d >= ARCH_R) & ~(dropout & (np.hypot(U - 2.0, H - 0.45) < 0.16))
    tyre = (d < TYRE_R) & with_tyres
    u, h = np.concatenate([U[panel], U[tyre]]), np.concatenate([H[panel], H[tyre]])
    w = np.concatenate([np.zeros(panel.sum()), np.full(tyre.sum(), TYRE_W)])
    return u, w, h


def test_a_circle_through_exact_points_and_through_a_few_strays():
    t = np.radians(np.linspace(-10, 190, 60))
    x, y = 1.2 + 0.33 * np.cos(t), 0.35 + 0.33 * np.sin(t)
    assert fit_circle(x, y) == pytest.approx((1.2, 0.35, 0.33), abs=1e-9)
    xs, ys = np.append(x, [1.2, 1.25, 1.3]), np.append(y, [0.75, 0.74, 0.73])   # 3 strays 7–10 cm out
    assert fit_circle(xs, ys) == pytest.approx((1.2, 0.35, 0.33), abs=2e-3)     # soft L1: 0.8 mm; Kåsa: 14 mm


@pytest.mark.parametrize("dropout", [False, True])
def test_both_arches_are_found_at_their_centres_sorted_along_the_side(dropout):
    """A hole in the panel that is not open to below (a dropout) is no arch."""
    arches = wheel_arches(*_side(dropout=dropout), HEIGHT_M)
    assert len(arches) == 2
    for a, u in zip(arches, CENTRES_U):
        # the edge points are the panel's just outside the circle (within a 1 cm cell of it)
        assert (a.u_m, a.h_m) == pytest.approx((u, CENTRE_H), abs=0.005)
        assert ARCH_R <= a.radius_m < ARCH_R + 0.012 and a.rms_mm < 5.0


def test_nothing_below_the_panel_or_too_few_points_is_no_arch():
    u, w, h = _side()
    assert wheel_arches(u, w, h, height_m=0.2) == []           # half of 0.2 m: below the panel
    assert wheel_arches(u[:40], w[:40], h[:40], HEIGHT_M) == []


def test_a_tyre_is_fitted_from_its_own_points_and_refused_without_them():
    arch = Arch(1.0, CENTRE_H, ARCH_R, 0.0, np.zeros((0, 2)))
    u, w, h = _side()
    cu, ch, r, n = tyre_circle(u, w, h, arch)
    assert (cu, ch) == pytest.approx((1.0, CENTRE_H), abs=0.005) and r == pytest.approx(TYRE_R, abs=0.006)
    assert n >= 60                      # of 72 sectors of 5°, those above the floor's 3 cm
    with pytest.raises(MeasurementError, match=r"tyre in the arch at u = 1.000 m: 0 outline sectors with "
                                               r"points, expected ≥ 12"):
        tyre_circle(*_side(with_tyres=False), arch)
