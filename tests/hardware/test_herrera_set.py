"""hardware.herrera_set: image sets in Herrera's Kinect calibration toolbox layout.

Synthetic sets the tests write (a small_set.yml in the toolbox's FileStorage format, 16-bit
PGMs in both byte orders, a JPEG) always run; the real-data tests run only where the subset that
``bench/fetch_real_kinect.py`` writes is present (``KINECTNET_REAL_KINECT_DIR``).
"""
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from calib.errors import CalibrationFileError, ImageInputError, ImageSetError
from calib.kinect import RAW_INVALID
from hardware.herrera_set import (CALIBRATION_NAME, RESULTS_NAME, load_herrera_calibration, load_herrera_results,
                                  read_disparity_pgm, read_herrera_set)

# The published values of the sample set (small_set.yml), used as the synthetic calibration.
RK = np.array([[1060.268187, 0, 619.704982], [0, 1053.029167, 513.689000], [0, 0, 1]])
RKC = np.array([0.215050, -0.670444, -0.003840, 0.001232, 0.642239])
DK = np.array([[579.827799, 0, 321.545018], [0, 586.734527, 235.010411], [0, 0, 1]])
DR = np.array([[0.999996, 0.000665, 0.002599], [-0.000628, 0.999902, -0.013975], [-0.002609, 0.013973, 0.999899]])
DT = np.array([-0.023082, 0.004810, -0.001858])
DC = np.array([3.121614, -0.002855])
ALPHA = np.array([1.790662, 0.002926])
COLOUR_SIZE = (160, 128)   # (width, height): small, for speed; rsize1 says it


def write_calibration(path, *, beta=None, dkc=None, drop=(), rsize=(COLOUR_SIZE[1], COLOUR_SIZE[0], 3)):
    """A small_set.yml as the toolbox writes it (OpenCV FileStorage YAML, float32 matrices)."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    mats = {"rsize1": np.array([rsize], float), "rK1": RK, "rkc1": RKC[None], "dK": DK,
            "dkc": np.zeros((1, 5)) if dkc is None else np.asarray(dkc, float)[None],
            "dR": DR, "dt": DT[:, None], "dc": DC[None], "dc_alpha": ALPHA[None],
            "dc_beta": np.zeros((480, 640)) if beta is None else beta}
    for k, m in mats.items():
        if k not in drop:
            fs.write(k, np.asarray(m, np.float32))
    fs.release()
    return path


def write_pgm(path, raw, order="big", maxval=2048):
    h, w = raw.shape
    dt = ">u2" if order == "big" else "<u2"
    Path(path).write_bytes(f"P5 {w} {h} {maxval}\n".encode() + raw.astype(dt).tobytes())
    return path


def raw_image(seed=0):
    rng = np.random.default_rng(seed)
    raw = rng.integers(400, 1050, (480, 640)).astype(np.uint16)
    raw[:, -8:] = RAW_INVALID       # the Kinect's 8 dead columns
    return raw


def make_set(folder, n=2, **cal):
    folder.mkdir(exist_ok=True)
    write_calibration(folder / CALIBRATION_NAME, **cal)
    raws = {}
    for i in range(n):
        vid = f"{i:04d}"
        raws[vid] = raw_image(i)
        write_pgm(folder / f"{vid}-d.pgm", raws[vid], "big" if i % 2 == 0 else "little")
        img = np.zeros((COLOUR_SIZE[1], COLOUR_SIZE[0], 3), np.uint8)
        img[..., 0] = 200  # red, to pin the channel order
        cv2.imwrite(str(folder / f"{vid}-c1.jpg"), img[..., ::-1])
    return raws


def test_reads_set_views_and_calibration(tmp_path):
    raws = make_set(tmp_path / "set", n=3)
    s = read_herrera_set(tmp_path / "set")
    assert [v.view_id for v in s.views] == ["0000", "0001", "0002"]
    for v in s.views:
        r = v.raw()
        assert r.dtype == np.uint16 and r.shape == (480, 640)
        np.testing.assert_array_equal(r, raws[v.view_id])   # both byte orders (views 0, 2 big; 1 little)
        c = v.colour(s.calibration.rgb.size)
        assert c.shape == (COLOUR_SIZE[1], COLOUR_SIZE[0], 3) and c[..., 0].mean() > 150 > c[..., 2].mean()
    cal = s.calibration
    # float32 in the file: the published 6 decimals survive to ~1e-7 relative
    np.testing.assert_allclose(cal.rgb.K, RK, rtol=1e-6)
    np.testing.assert_allclose(cal.rgb.dist, RKC, rtol=1e-6)
    assert cal.rgb.size == COLOUR_SIZE and cal.depth_camera.size == (640, 480)
    np.testing.assert_allclose(cal.depth_camera.K, DK, rtol=1e-6)
    np.testing.assert_allclose(cal.T_rgb_depth[:3, :3], DR, atol=2e-6)   # re-orthonormalised
    np.testing.assert_allclose(cal.T_rgb_depth[:3, 3], DT, rtol=1e-6)
    np.testing.assert_allclose(cal.dc, DC, rtol=1e-6)
    np.testing.assert_allclose(cal.dc_alpha, ALPHA, rtol=1e-6)
    assert cal.dc_beta.shape == (480, 640)


def test_depth_from_raw_with_and_without_disparity_distortion(tmp_path):
    beta = np.zeros((480, 640))
    beta[100, 200] = -4.0
    cal = load_herrera_calibration(write_calibration(tmp_path / "c.yml", beta=beta))
    raw = np.full((480, 640), 700, np.uint16)
    raw[0, 0] = RAW_INVALID
    z = cal.z_from_raw(raw)
    dc0, dc1 = np.float32(DC).astype(float)
    a0, a1 = np.float32(ALPHA).astype(float)
    assert np.isnan(z[0, 0])
    assert z[1, 1] == pytest.approx(1 / (dc0 + dc1 * 700), rel=1e-12)          # β = 0: no correction
    d_k = 700 - 4.0 * np.exp(a0 - a1 * 700)                                     # toolbox's formula
    assert z[100, 200] == pytest.approx(1 / (dc0 + dc1 * d_k), rel=1e-12)
    z0 = cal.z_from_raw(raw, undistort=False)
    assert z0[100, 200] == pytest.approx(1 / (dc0 + dc1 * 700), rel=1e-12)
    # the same model as a DepthModel (PS1080 form): equal to float precision over the raw range
    dm = cal.depth_model()
    r = np.arange(300, 1080, dtype=np.uint16)
    np.testing.assert_allclose(dm.z_from_raw(r), 1 / (dc0 + dc1 * r.astype(float)), rtol=1e-12)
    assert dm.offset_px == (0.0, 0.0)


def test_byte_order_detected_per_file(tmp_path):
    raw = raw_image(3)
    for order in ("big", "little"):
        p = write_pgm(tmp_path / f"{order}-d.pgm", raw, order)
        np.testing.assert_array_equal(read_disparity_pgm(p), raw)


def test_depth_image_of_wrong_size_names_file_and_size(tmp_path):
    p = write_pgm(tmp_path / "0000-d.pgm", np.zeros((240, 320), np.uint16))
    with pytest.raises(ImageInputError, match=r"0000-d\.pgm.*640 × 480.*found 320 × 240"):
        read_disparity_pgm(p)


def test_bad_pgms_refused(tmp_path):
    p = tmp_path / "a-d.pgm"
    p.write_bytes(b"P2 640 480 2048\n0 0 0")
    with pytest.raises(ImageInputError, match="binary PGM"):
        read_disparity_pgm(p)
    p8 = tmp_path / "b-d.pgm"
    p8.write_bytes(b"P5 640 480 255\n" + bytes(640 * 480))
    with pytest.raises(ImageInputError, match="16-bit"):
        read_disparity_pgm(p8)
    big = np.full((480, 640), 0x0FFF, np.uint16)        # > 2047 both ways
    with pytest.raises(ImageInputError, match="above 2047"):
        read_disparity_pgm(write_pgm(tmp_path / "c-d.pgm", big, maxval=65535))
    short = tmp_path / "d-d.pgm"
    short.write_bytes(b"P5 640 480 2048\n" + bytes(1000))
    with pytest.raises(ImageInputError, match="bytes of samples"):
        read_disparity_pgm(short)


def test_set_without_calibration_file(tmp_path):
    make_set(tmp_path / "s", n=1)
    (tmp_path / "s" / CALIBRATION_NAME).unlink()
    with pytest.raises(ImageSetError, match=r"no calibration file.*small_set\.yml"):
        read_herrera_set(tmp_path / "s")


def write_results(path, *, drop=(), dc=DC, grid=(10, 7, 0.04), beta=None):
    """A depth_results.mat as the toolbox's Matlab code saves it: the struct final_calib, rsize,
    and per view the board's corner grid rgb_grid_x (3, N), x fastest."""
    import scipy.io
    fields = {"rK": RK, "rkc": RKC, "rR": np.eye(3), "rt": np.zeros(3), "dK": DK, "dkc": np.zeros(5), "dR": DR,
              "dt": DT, "dc": np.asarray(dc, float), "dc_alpha": ALPHA,
              "dc_beta": np.zeros((480, 640)) if beta is None else beta}
    nx, ny, sq = grid
    xx, yy = np.meshgrid(np.arange(nx) * sq, np.arange(ny) * sq)
    g = np.stack([xx.ravel(), yy.ravel(), np.zeros(nx * ny)])
    grids = np.empty(2, dtype=object)
    grids[0], grids[1] = g, g
    content = {"final_calib": {k: v for k, v in fields.items() if k not in drop},
               "rsize": np.array([COLOUR_SIZE[1], COLOUR_SIZE[0], 3], float), "rgb_grid_x": grids}
    scipy.io.savemat(str(path), content)
    return path


def test_reads_the_toolboxs_result_file_with_its_board(tmp_path):
    make_set(tmp_path / "s", n=2)
    (tmp_path / "s" / CALIBRATION_NAME).unlink()
    write_results(tmp_path / "s" / RESULTS_NAME)
    s = read_herrera_set(tmp_path / "s")
    assert s.board == ((10, 7), pytest.approx(0.04))
    yml = load_herrera_calibration(write_calibration(tmp_path / "ref.yml"))
    # the same calibration through either file (the YAML's float32 rounding aside)
    np.testing.assert_allclose(s.calibration.rgb.K, yml.rgb.K, rtol=1e-6)
    np.testing.assert_allclose(s.calibration.T_rgb_depth, yml.T_rgb_depth, atol=1e-6)
    np.testing.assert_allclose(s.calibration.dc, yml.dc, rtol=1e-6)
    raw = s.views[0].raw()
    np.testing.assert_allclose(s.calibration.z_from_raw(raw), yml.z_from_raw(raw), rtol=1e-5, equal_nan=True)
    # with small_set.yml beside it, that one is read (and it records no board)
    write_calibration(tmp_path / "s" / CALIBRATION_NAME)
    assert read_herrera_set(tmp_path / "s").board is None


def test_malformed_result_file_names_file_and_field(tmp_path):
    with pytest.raises(CalibrationFileError, match=r"final_calib has no 'dc_beta'"):
        load_herrera_results(write_results(tmp_path / "a.mat", drop=("dc_beta",)))
    with pytest.raises(CalibrationFileError, match=r"a\.mat: final_calib\.dc: expected 2 finite"):
        load_herrera_results(write_results(tmp_path / "a.mat", dc=[3.1, -0.0028, 1.0]))
    with pytest.raises(CalibrationFileError, match=r"dc: expected dc0 > 0 and dc1 < 0"):
        load_herrera_results(write_results(tmp_path / "b.mat", dc=[3.1, 0.0028]))
    (tmp_path / "c.mat").write_bytes(b"not matlab at all")
    with pytest.raises(CalibrationFileError, match=r"c\.mat: not a Matlab 5 file"):
        load_herrera_results(tmp_path / "c.mat")
    # an irregular grid: no board, not an error
    _, board = load_herrera_results(write_results(tmp_path / "d.mat", grid=(1, 7, 0.04)))
    assert board is None


def test_set_with_neither_calibration_file_names_both(tmp_path):
    make_set(tmp_path / "s", n=1)
    (tmp_path / "s" / CALIBRATION_NAME).unlink()
    with pytest.raises(ImageSetError, match=r"small_set\.yml.*or depth_results\.mat"):
        read_herrera_set(tmp_path / "s")


def test_folder_of_unknown_layout(tmp_path):
    d = tmp_path / "other"
    d.mkdir()
    (d / "frames.yaml").write_text("kinectnet_capture: 1\n")
    (d / "img_001.png").write_bytes(b"")
    with pytest.raises(ImageSetError, match=r"unknown layout.*NNNN-d\.pgm.*capture folder"):
        read_herrera_set(d)
    with pytest.raises(ImageSetError, match="expected a folder"):
        read_herrera_set(tmp_path / "missing")


def test_malformed_calibration_names_file_and_key(tmp_path):
    p = write_calibration(tmp_path / "c.yml", drop=("dc",))
    with pytest.raises(CalibrationFileError, match=r"c\.yml: missing key 'dc'"):
        load_herrera_calibration(p)
    p = write_calibration(tmp_path / "c2.yml", dkc=[0.1, 0, 0, 0, 0])
    with pytest.raises(CalibrationFileError, match=r"c2\.yml: dkc: expected zeros"):
        load_herrera_calibration(p)
    p = write_calibration(tmp_path / "c3.yml", beta=np.zeros((240, 320)))
    with pytest.raises(CalibrationFileError, match=r"dc_beta: expected a 480 × 640 matrix, found 240 × 320"):
        load_herrera_calibration(p)
    (tmp_path / "c4.yml").write_text("rK1: [1, 2]\n")
    with pytest.raises(CalibrationFileError, match="%YAML:1.0"):
        load_herrera_calibration(tmp_path / "c4.yml")
    with pytest.raises(CalibrationFileError, match="missing"):
        load_herrera_calibration(tmp_path / "none.yml")


def test_colour_of_wrong_size(tmp_path):
    make_set(tmp_path / "s", n=1)
    s = read_herrera_set(tmp_path / "s")
    with pytest.raises(ImageInputError, match=r"0000-c1\.jpg: expected a 1280 × 1024 colour image.*found 160 × 128"):
        s.views[0].colour((1280, 1024))


def test_raw_of_wrong_shape_for_the_model(tmp_path):
    cal = load_herrera_calibration(write_calibration(tmp_path / "c.yml"))
    with pytest.raises(ImageInputError, match=r"shape \(480, 640\)"):
        cal.z_from_raw(np.zeros((240, 320), np.uint16))
    with pytest.raises(ImageInputError, match="integer"):
        cal.z_from_raw(np.zeros((480, 640), np.float32))


# --- the real subset -------------------------------------------------------------------------
REAL_DIR = os.environ.get("KINECTNET_REAL_KINECT_DIR")
needs_real = pytest.mark.skipif(
    not REAL_DIR or not (Path(REAL_DIR) / CALIBRATION_NAME).is_file(),
    reason="real Kinect v1 subset not present: clone github.com/PyojinKim/Kinect_calibration_toolbox, run "
           "`python bench/fetch_real_kinect.py CLONE` and set KINECTNET_REAL_KINECT_DIR to its output folder")


@needs_real
def test_real_subset_reads():
    s = read_herrera_set(REAL_DIR)
    cal = s.calibration
    # published values (small_set.yml of the sample set)
    np.testing.assert_allclose(cal.dc, [3.121614, -0.002855], rtol=1e-6)
    assert cal.rgb.size == (1280, 1024) and cal.depth_camera.size == (640, 480)
    assert len(s.views) >= 10
    for v in s.views:
        r = v.raw()
        valid = r[r < RAW_INVALID]
        # a real frame: most pixels valid, values in the Kinect's working range of raw codes
        assert valid.size > 0.5 * r.size and 300 < np.median(valid) < 1090
        z = cal.z_from_raw(r)
        assert 0.4 < np.nanmedian(z) < 6.0
        assert v.colour(cal.rgb.size).shape == (1024, 1280, 3)
