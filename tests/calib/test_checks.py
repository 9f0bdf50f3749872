"""The public input checks (calib.checks): each refuses a wrong shape, dtype or value range with
ImageInputError naming what was expected, what was found and where, and returns good input in
the dtype its callers use."""
import numpy as np
import pytest

from calib.checks import check_image, check_points, check_raw_depth
from calib.errors import ImageInputError, KinectnetError


# --- check_raw_depth --------------------------------------------------------------------------
@pytest.mark.parametrize("raw,match", [
    (np.zeros((480, 640), np.float32), r"11-bit integers.*found dtype float32 \(depth in metres"),
    (np.zeros((480, 640), bool), r"found dtype bool"),
    (np.zeros((240, 320), np.uint16), r"shape \(480, 640\).*found shape \(240, 320\)"),
    (np.zeros((480, 640, 3), np.uint16), r"found shape \(480, 640, 3\)"),
    (np.full((480, 640), 2048, np.uint16), r"found values 2048\.\.2048: not 11-bit"),
    (np.full((480, 640), -1, np.int32), r"found values -1\.\.-1"),
    ([[0, 1]], r"found list"),
])
def test_raw_depth_refused(raw, match):
    with pytest.raises(ImageInputError, match=match):
        check_raw_depth(raw)


def test_raw_depth_names_what_and_where():
    with pytest.raises(ImageInputError, match=r"^sensor 'K1': expected raw disparity of shape \(4, 5\)"):
        check_raw_depth(np.zeros((4, 4), np.uint16), (4, 5), what="raw disparity", where="sensor 'K1'")
    with pytest.raises(KinectnetError):             # ours, and a ValueError for callers that catch those
        check_raw_depth(np.zeros((4, 4), np.uint16), (4, 5))
    with pytest.raises(ValueError):
        check_raw_depth(np.zeros((4, 4), np.uint16), (4, 5))


def test_raw_depth_accepted_as_uint16():
    raw = np.full((480, 640), 2047, np.uint16)
    raw[0, 0] = 0
    assert check_raw_depth(raw) is raw              # no copy where it already is uint16
    wide = raw.astype(np.int32)
    out = check_raw_depth(wide)
    assert out.dtype == np.uint16 and np.array_equal(out, raw)
    empty = check_raw_depth(np.zeros((0, 0), np.int64), (0, 0))
    assert empty.dtype == np.uint16 and empty.shape == (0, 0)


# --- check_image ------------------------------------------------------------------------------
@pytest.mark.parametrize("img,kw,match", [
    (np.zeros((480, 640), np.uint8), {"channels": 3}, r"expected image \(H, W, 3\), found shape \(480, 640\)"),
    (np.zeros((480, 640, 4), np.uint8), {"channels": 3}, r"found shape \(480, 640, 4\)"),
    (np.zeros((480, 640, 3), np.uint8), {"channels": 1}, r"expected image \(H, W\), found shape"),
    (np.zeros((240, 320, 3), np.uint8), {"shape": (480, 640), "channels": 3},
     r"expected image \(480, 640, 3\), found shape \(240, 320, 3\)"),
    (np.zeros((480, 640), np.uint16), {"dtype": np.uint8}, r"\(H, W\) or \(H, W, C\) uint8, found dtype uint16"),
    (np.zeros((4, 4), np.int32), {"dtype": (np.uint8, np.uint16)}, r"uint8 or uint16, found dtype int32"),
    (np.zeros((4, 4), bool), {}, r"found dtype bool"),
    (np.zeros(4, np.uint8), {}, r"found shape \(4,\)"),
    (np.zeros((2, 2, 2, 2), np.uint8), {}, r"found shape \(2, 2, 2, 2\)"),
    ([[0, 1]], {}, r"found list"),
])
def test_image_refused(img, kw, match):
    with pytest.raises(ImageInputError, match=match):
        check_image(img, **kw)


def test_image_names_what_and_where():
    match = r"^view 3: expected an IR image \(480, 640\), found shape \(480, 640, 3\)"
    with pytest.raises(ImageInputError, match=match):
        check_image(np.zeros((480, 640, 3), np.uint16), shape=(480, 640), channels=1, what="an IR image",
                    where="view 3")


def test_image_accepted_as_is():
    rgb = np.zeros((480, 640, 3), np.uint8)
    assert check_image(rgb, shape=(480, 640), channels=3, dtype=np.uint8) is rgb
    ir = np.zeros((480, 640), np.uint16)
    assert check_image(ir, shape=(480, 640), channels=1, dtype=[np.uint8, np.uint16]) is ir
    assert check_image(np.zeros((2, 4), np.float32)).dtype == np.float32       # any integer or float


# --- check_points -----------------------------------------------------------------------------
@pytest.mark.parametrize("P,kw,match", [
    (np.zeros((4, 2)), {}, r"expected points \(N, 3\), found shape \(4, 2\), dtype float64"),
    (np.zeros(3), {}, r"found shape \(3,\)"),
    (np.zeros((4, 3), bool), {}, r"found shape \(4, 3\), dtype bool"),
    (np.array([["a", "b", "c"]]), {}, r"dtype <U1"),
    (np.zeros((40, 2)), {"shape": (48, 2)}, r"\(48, 2\), found shape \(40, 2\)"),
    (np.zeros((2, 5, 2)), {"shape": (None, None, 3)}, r"\(N, M, 3\)"),
    (np.array([[0.0, 1.0, np.nan], [0, 0, 0], [np.inf, 0, 0]]), {"finite": True},
     r"of finite values, found NaN or inf in 2 of 3 rows"),
])
def test_points_refused(P, kw, match):
    with pytest.raises(ImageInputError, match=match):
        check_points(P, **kw)


def test_points_name_what_and_where():
    with pytest.raises(ImageInputError, match=r"^pattern \(8, 6\): expected truth corners \(48, 2\)"):
        check_points(np.zeros((4, 2)), (48, 2), what="truth corners", where="pattern (8, 6)")


def test_points_accepted_as_float64():
    P = np.zeros((5, 3))
    assert check_points(P) is P                      # no copy where it already is float64
    out = check_points([[1, 2, 3], [4, 5, 6]])       # array-likes, integers
    assert out.dtype == np.float64 and out.tolist() == [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]
    assert check_points(np.zeros((0, 3), np.float32)).dtype == np.float64
    nan = np.array([[np.nan, 0.0, 0.0]])
    assert np.isnan(check_points(nan)[0, 0])         # NaN is invalid data, refused only with finite=True
    assert check_points(np.ones((48, 2)), (48, 2), finite=True).shape == (48, 2)
