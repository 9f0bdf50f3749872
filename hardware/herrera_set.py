"""Image sets in the layout of Herrera, Kannala and Heikkilä's Kinect calibration toolbox
("kinectcalib", TPAMI 2012): real Kinect v1 views of a checkerboard with the published joint
calibration of the colour and depth cameras.

Layout (the toolbox's sample set ``dataset_original``, or a subset of it, see
``bench/fetch_real_kinect.py``)::

    <folder>/small_set.yml     the joint calibration, OpenCV FileStorage YAML 1.0 (below), or
    <folder>/depth_results.mat the toolbox's own result file (Matlab 5: ``final_calib`` with the
                               same fields without the "1", ``rsize``, and the board's corner grid
                               ``rgb_grid_x``: the sets the toolbox's users calibrated themselves)
    <folder>/NNNN-c1.jpg       view NNNN: the Kinect's colour image (1280 × 1024 in the sample set)
    <folder>/NNNN-d.pgm        view NNNN: raw 11-bit disparity, 640 × 480, 16-bit PGM, 2047 = no data
    <folder>/NNNN-c2.jpg       view NNNN: an external camera's image (not read here)

A view needs its ``-d.pgm``; its ``-c1.jpg`` is optional (views without colour have no board pose
from colour corners). The calibration file is ``small_set.yml`` unless another name is given, and
``depth_results.mat`` where there is no ``small_set.yml``; the ``.mat`` also gives the board
(``HerreraSet.board``: its inner corners and square size, from the corner grid).

The toolbox's model, as its Matlab code and ``doc/doc_2_1.pdf`` define it:

- Colour camera ``rK1`` (3 × 3), ``rkc1`` (k1, k2, p1, p2, k3: the Bouguet order, which is
  OpenCV's), image size ``rsize1`` = (rows, cols, channels). Pixel coordinates are zero-based
  with pixel centres at integers, as OpenCV's.
- Depth camera ``dK`` on the disparity image itself: the (5, 4) px IR-to-depth shift of a
  libfreenect calibration is absorbed in it, so the depth image's pixel (u, v) looks along
  ``dK``'s ray through (u, v). ``dkc`` is the depth camera's distortion in the *inverse*
  direction (it maps pixel coordinates to undistorted normalised ones); all zeros in the sample
  set, and a non-zero ``dkc`` is refused here rather than applied the wrong way round.
- ``dR``, ``dt``: a point X_d in the depth camera frame is X_c = dR·X_d + dt in the colour camera
  frame (metres), i.e. ``T_rgb_depth``.
- Depth: the raw value ``d`` (Kinect disparity units, "kdu") is first corrected for the
  disparity distortion, d_k = d + β(u, v)·exp(α0 − α1·d), with the per-pixel map ``dc_beta``
  (480 × 640, kdu) and ``dc_alpha`` = (α0, α1) (α1 in 1/kdu); then z = 1 / (dc0 + dc1·d_k), in
  metres along the depth camera's optical axis, with ``dc`` = (dc0 in 1/m, dc1 in 1/(m·kdu)).
  Without the correction this is the PS1080 model of :class:`calib.kinect.DepthModel`,
  1/z = (doff − raw) / (8·f·b), so dc0 = doff / (8·f·b), dc1 = −1 / (8·f·b)
  (:meth:`HerreraCalibration.depth_model`).

Bad input raises our errors, each naming the file: :class:`calib.errors.ImageSetError` for a
folder of another layout or without its calibration file, :class:`calib.errors.ImageInputError`
for an image of the wrong size or type, :class:`calib.errors.CalibrationFileError` for a
malformed calibration file.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from calib.camera import CameraModel
from calib.checks import check_raw_depth
from calib.errors import CalibrationFileError, ImageInputError, ImageSetError, ModelError
from calib.kinect import RAW_INVALID, DepthModel
from calib.transforms import make_T
from hardware.errors import RecordingError
from hardware.recording import detect_pgm_byte_order

__all__ = ["CALIBRATION_NAME", "RESULTS_NAME", "SAMPLE_SET_BOARD", "DEPTH_SHAPE", "HerreraCalibration", "HerreraView",
           "HerreraSet",
           "read_herrera_set", "load_herrera_calibration", "load_herrera_results", "read_disparity_pgm"]

CALIBRATION_NAME = "small_set.yml"
RESULTS_NAME = "depth_results.mat"
#: The toolbox's sample set's board, which its small_set.yml does not record: 8 × 6 inner
#: corners, 40 mm squares.
SAMPLE_SET_BOARD: tuple[tuple[int, int], float] = ((8, 6), 0.04)
DEPTH_SHAPE = (480, 640)     # (rows, cols) of the Kinect v1 disparity image
_VIEW_FILE = re.compile(r"(\d+)-(d\.pgm|c1\.jpg)")


@dataclass(frozen=True, eq=False)
class HerreraCalibration:
    """The toolbox's joint calibration of one Kinect (see the module docstring for the model).

    Attributes
    ----------
    rgb : CameraModel
        Colour camera (``rK1``, ``rkc1``, ``rsize1``).
    depth_camera : CameraModel
        Depth camera on the disparity image (``dK``), 640 × 480, no distortion.
    T_rgb_depth : (4, 4) float64
        Maps depth-camera points to colour-camera points (``dR``, ``dt``), metres.
    dc : (2,) float64
        (dc0 in 1/m, dc1 in 1/(m·kdu)): z = 1 / (dc0 + dc1·d_k).
    dc_alpha : (2,) float64
        (α0, α1 in 1/kdu) of the disparity distortion's decay.
    dc_beta : (480, 640) float64
        Per-pixel disparity distortion β (kdu), row = v, column = u.
    source : str
        The file it was read from.
    """

    rgb: CameraModel
    depth_camera: CameraModel
    T_rgb_depth: np.ndarray
    dc: np.ndarray
    dc_alpha: np.ndarray
    dc_beta: np.ndarray
    source: str = ""

    def undistorted_disparity(self, raw: np.ndarray) -> np.ndarray:
        """Disparity corrected for the toolbox's distortion, d_k = d + β·exp(α0 − α1·d).

        Parameters
        ----------
        raw : (480, 640) integer array
            Raw disparity (kdu), 2047 = no data.

        Returns
        -------
        (480, 640) float64
            d_k in kdu; NaN where ``raw`` is 2047. Pixels with β = 0 are left as they are
            (the toolbox's rule: β = 0 means "not calibrated").
        """
        r = check_raw_depth(np.asarray(raw), DEPTH_SHAPE, "raw disparity")
        d = np.where(r < RAW_INVALID, r.astype(np.float64), np.nan)
        a0, a1 = self.dc_alpha
        beta = self.dc_beta
        with np.errstate(invalid="ignore", over="ignore"):
            return np.where(beta != 0, d + beta * np.exp(a0 - a1 * d), d)

    def z_from_raw(self, raw: np.ndarray, undistort: bool = True) -> np.ndarray:
        """Depth z (m, along the depth camera's optical axis) of a raw disparity image.

        Parameters
        ----------
        raw : (480, 640) integer array
            Raw disparity (kdu), 2047 = no data.
        undistort : bool
            Apply the disparity distortion correction first (the published model); False gives
            the plain 1 / (dc0 + dc1·d) that :meth:`depth_model` is.

        Returns
        -------
        (480, 640) float64
            z in metres; NaN for no data and where the model gives z ≤ 0.
        """
        if undistort:
            d = self.undistorted_disparity(raw)
        else:
            r = check_raw_depth(np.asarray(raw), DEPTH_SHAPE, "raw disparity")
            d = np.where(r < RAW_INVALID, r.astype(np.float64), np.nan)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = self.dc[0] + self.dc[1] * d
            return np.where(inv > 0, 1.0 / inv, np.nan)

    def depth_model(self, min_range_m: float = 0.4, max_range_m: float = 10.0) -> DepthModel:
        """The published ``dc`` as a :class:`calib.kinect.DepthModel` (without the disparity
        distortion): f = dK's fx, f·b = −1 / (8·dc1), doff = −dc0 / dc1. Its ``offset_px`` is
        (0, 0): ``dK`` is the disparity image's own camera."""
        return DepthModel.from_dc(self.dc[0], self.dc[1], self.depth_camera.fx, min_range_m=min_range_m,
                                  max_range_m=max_range_m, offset_px=(0.0, 0.0))


@dataclass(frozen=True, eq=False)
class HerreraView:
    """One view of a set: the files, read on demand.

    Attributes
    ----------
    view_id : str
        The file names' number, e.g. ``'0007'``.
    depth_path : Path
    colour_path : Path or None
    """

    view_id: str
    depth_path: Path
    colour_path: Path | None

    def raw(self) -> np.ndarray:
        """Raw disparity (480, 640) uint16, 11-bit, 2047 = no data (byte order handled)."""
        return read_disparity_pgm(self.depth_path)

    def colour(self, expected_size: tuple[int, int] | None = None) -> np.ndarray:
        """Colour image (H, W, 3) uint8 in R, G, B order.

        Parameters
        ----------
        expected_size : (width, height), optional
            The colour camera's size; a different image size raises ImageInputError.
        """
        if self.colour_path is None:
            raise ImageSetError(f"view {self.view_id}: no colour image ({self.view_id}-c1.jpg) in "
                                f"{self.depth_path.parent}")
        img = cv2.imread(str(self.colour_path), cv2.IMREAD_COLOR)
        if img is None:
            raise ImageInputError(f"{self.colour_path}: cannot decode it as a colour image (expected a JPEG)")
        if expected_size is not None and (img.shape[1], img.shape[0]) != tuple(expected_size):
            raise ImageInputError(f"{self.colour_path}: expected a {expected_size[0]} × {expected_size[1]} colour "
                                  f"image (the calibration's rsize1), found {img.shape[1]} × {img.shape[0]}")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


@dataclass(frozen=True, eq=False)
class HerreraSet:
    """A folder of views with its calibration.

    Attributes
    ----------
    path : Path
    calibration : HerreraCalibration
    views : tuple of HerreraView
        In the order of their numbers.
    board : ((int, int), float) or None
        The checkerboard's inner corners (columns, rows) and square (m), where the calibration
        file records it (``depth_results.mat``); None otherwise (the sample set's is
        :data:`SAMPLE_SET_BOARD`: :attr:`board_or_sample`).
    """

    path: Path
    calibration: HerreraCalibration
    views: tuple[HerreraView, ...]
    board: tuple[tuple[int, int], float] | None = None

    @property
    def board_or_sample(self) -> tuple[tuple[int, int], float]:
        """:attr:`board`, or the sample set's where the set does not record one."""
        return self.board if self.board is not None else SAMPLE_SET_BOARD

    def view(self, view_id: str) -> HerreraView:
        """The view called ``view_id`` (e.g. ``0007``).

        Raises
        ------
        ImageSetError
            If the set has none (lists the set's views).
        """
        for v in self.views:
            if v.view_id == view_id:
                return v
        raise ImageSetError(f"{self.path}: no view {view_id!r}; the set has {[v.view_id for v in self.views]}")


# --- reading -----------------------------------------------------------------------------------
def _pgm_header(data: bytes, path: Path) -> tuple[int, int, int, int]:
    """(width, height, maxval, offset of the samples) of a binary PGM."""
    m = re.match(rb"P5(?:\s+|#[^\n]*\n)+(\d+)(?:\s+|#[^\n]*\n)+(\d+)(?:\s+|#[^\n]*\n)+(\d+)\s", data[:512])
    if m is None:
        raise ImageInputError(f"{path}: expected a binary PGM (header 'P5 640 480 <maxval>'), "
                              f"found {data[:16]!r}")
    return int(m.group(1)), int(m.group(2)), int(m.group(3)), m.end()


def read_disparity_pgm(path, shape: tuple[int, int] = DEPTH_SHAPE) -> np.ndarray:
    """Read a raw Kinect disparity image from a 16-bit PGM.

    The PGM standard says big-endian (the toolbox's sample set is); libfreenect's ``record``
    writes little-endian under the same header. The order is decided per file with
    :func:`hardware.recording.detect_pgm_byte_order` (the reading with fewer values above 2047),
    big-endian when both readings are valid.

    Parameters
    ----------
    path : str or Path
    shape : (rows, cols)
        The expected image size, (480, 640) for a Kinect v1.

    Returns
    -------
    (rows, cols) uint16
        11-bit raw disparity (kdu), 2047 = no data.

    Raises
    ------
    ImageInputError
        Missing or unreadable file, not a 16-bit binary PGM, wrong size, or values above 2047
        in either byte order.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise ImageInputError(f"{path}: cannot read the disparity image ({e.strerror or e})") from e
    w, h, maxval, off = _pgm_header(data, path)
    if (h, w) != tuple(shape):
        raise ImageInputError(f"{path}: expected a {shape[1]} × {shape[0]} disparity image (the Kinect v1 "
                              f"depth camera), found {w} × {h}")
    if maxval <= 255:
        raise ImageInputError(f"{path}: expected 16-bit samples (largest value > 255 in the header), "
                              f"found largest value {maxval}: 8-bit samples cannot hold 11-bit disparity")
    samples = data[off:]
    want = w * h * 2
    if len(samples) != want:
        raise ImageInputError(f"{path}: expected {want} bytes of samples after the {off}-byte header, "
                              f"found {len(samples)}")
    try:
        order = detect_pgm_byte_order(samples, RAW_INVALID, default="big")
    except RecordingError as e:
        raise ImageInputError(f"{path}: {e}") from e
    if min(order.over_big, order.over_little) > 0:
        raise ImageInputError(f"{path}: expected 11-bit disparity (≤ 2047), found values above 2047 in either "
                              f"byte order ({order.reason})")
    return np.frombuffer(samples, dtype=">u2" if order.order == "big" else "<u2").reshape(h, w).astype(np.uint16)


def _fs_matrix(fs, key: str, source: str, shape=None) -> np.ndarray:
    node = fs.getNode(key)
    if node.empty():
        raise CalibrationFileError(f"{source}: missing key '{key}'; expected the toolbox's joint calibration "
                                   f"(rK1, rkc1, rsize1, dK, dkc, dR, dt, dc, dc_alpha, dc_beta)")
    try:
        m = node.mat() if node.isMap() else None   # an !!opencv-matrix is a map (rows, cols, dt, data)
    except cv2.error:
        m = None
    if m is None:
        raise CalibrationFileError(f"{source}: {key}: expected an !!opencv-matrix, found a "
                                   f"{'number' if node.isReal() or node.isInt() else 'value'} that is not one")
    m = np.asarray(m, dtype=np.float64)
    if shape is not None and m.size == int(np.prod(shape)) and m.shape != tuple(shape):
        m = m.reshape(shape)  # 1×N vs N×1: both are written in the wild
    if shape is not None and m.shape != tuple(shape):
        raise CalibrationFileError(f"{source}: {key}: expected a {' × '.join(map(str, shape))} matrix, "
                                   f"found {' × '.join(map(str, m.shape))}")
    if not np.all(np.isfinite(m)):
        raise CalibrationFileError(f"{source}: {key}: expected finite numbers, found NaN or infinity")
    return m


def load_herrera_calibration(path) -> HerreraCalibration:
    """Read the toolbox's joint calibration (``small_set.yml``, OpenCV FileStorage YAML).

    Raises
    ------
    CalibrationFileError
        Missing or unreadable file, a missing key, a matrix of the wrong size, a non-zero
        depth distortion ``dkc`` (not supported), or values no camera can have.
    """
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise CalibrationFileError(f"{source}: missing; expected the toolbox's calibration file "
                                   f"({CALIBRATION_NAME}, OpenCV FileStorage YAML)")
    try:
        head = path.read_bytes()[:64]
    except OSError as e:
        raise CalibrationFileError(f"{source}: cannot read it ({e.strerror or e})") from e
    if not head.lstrip().startswith(b"%YAML"):
        raise CalibrationFileError(f"{source}: expected an OpenCV FileStorage YAML file starting with "
                                   f"'%YAML:1.0', found {head[:20]!r}")
    try:
        fs = cv2.FileStorage(source, cv2.FILE_STORAGE_READ)
    except cv2.error as e:
        raise CalibrationFileError(f"{source}: not a valid OpenCV FileStorage file: "
                                   f"{str(e).strip().splitlines()[-1]}") from e
    try:
        if not fs.isOpened():
            raise CalibrationFileError(f"{source}: cannot open it as an OpenCV FileStorage file")
        rsize = _fs_matrix(fs, "rsize1", source, (1, 3))[0]
        rK = _fs_matrix(fs, "rK1", source, (3, 3))
        rkc = _fs_matrix(fs, "rkc1", source, (1, 5))[0]
        dK = _fs_matrix(fs, "dK", source, (3, 3))
        dkc = _fs_matrix(fs, "dkc", source, (1, 5))[0]
        dR = _fs_matrix(fs, "dR", source, (3, 3))
        dt = _fs_matrix(fs, "dt", source, (3, 1))[:, 0]
        dc = _fs_matrix(fs, "dc", source, (1, 2))[0]
        dc_alpha = _fs_matrix(fs, "dc_alpha", source, (1, 2))[0]
        dc_beta = _fs_matrix(fs, "dc_beta", source, DEPTH_SHAPE)
    finally:
        fs.release()
    return _calibration(source, rsize, rK, rkc, dK, dkc, dR, dt, dc, dc_alpha, dc_beta)


def _calibration(source, rsize, rK, rkc, dK, dkc, dR, dt, dc, dc_alpha, dc_beta) -> HerreraCalibration:
    """The checks both file formats share, then the calibration."""
    if np.any(dkc != 0):
        raise CalibrationFileError(f"{source}: dkc: expected zeros (no depth-camera distortion); found "
                                   f"{dkc.tolist()}: the toolbox applies dkc from pixels to rays, the inverse of "
                                   f"OpenCV's model, which kinectnet does not support")
    if not (dc[1] < 0 < dc[0]):
        raise CalibrationFileError(f"{source}: dc: expected dc0 > 0 and dc1 < 0 (z = 1 / (dc0 + dc1·d) grows "
                                   f"with the raw value), found {dc.tolist()}")
    # The toolbox stores orthonormal rotations rounded to 6 decimals: re-orthonormalise
    # so that the transform is rigid to float precision.
    u, _, vt = np.linalg.svd(dR)
    if not np.allclose(dR, u @ vt, atol=1e-4) or np.linalg.det(u @ vt) < 0:
        raise CalibrationFileError(f"{source}: dR: expected a rotation matrix, found {dR.round(6).tolist()}")
    rows, cols = int(rsize[0]), int(rsize[1])
    try:
        rgb = CameraModel.from_K(rK, cols, rows, rkc)
        depth_camera = CameraModel.from_K(dK, DEPTH_SHAPE[1], DEPTH_SHAPE[0])
    except ModelError as e:
        raise CalibrationFileError(f"{source}: {e}") from e
    return HerreraCalibration(rgb, depth_camera, make_T(u @ vt, dt), dc, dc_alpha, dc_beta, source)


_MAT_FIELDS = {"rK": (3, 3), "rkc": (5,), "dK": (3, 3), "dkc": (5,), "dR": (3, 3), "dt": (3,), "dc": (2,),
               "dc_alpha": (2,), "dc_beta": DEPTH_SHAPE}


def load_herrera_results(path) -> tuple[HerreraCalibration, tuple[tuple[int, int], float] | None]:
    """Read the toolbox's result file (``depth_results.mat``, Matlab 5): the joint calibration
    ``final_calib`` and the board (inner corners, square in m) from the corner grid
    ``rgb_grid_x`` (None when the grid is not a regular one).

    Raises
    ------
    CalibrationFileError
        Missing or unreadable file, no ``final_calib`` or ``rsize``, a field of the wrong size,
        or the values :func:`load_herrera_calibration` refuses.
    """
    import scipy.io
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise CalibrationFileError(f"{source}: missing; expected the toolbox's result file ({RESULTS_NAME}, Matlab "
                                   f"5)")
    try:
        m = scipy.io.loadmat(source, squeeze_me=True, struct_as_record=False)
    except (ValueError, TypeError, OSError, NotImplementedError, scipy.io.matlab.MatReadError) as e:
        raise CalibrationFileError(f"{source}: not a Matlab 5 file the toolbox writes ({e})") from e
    if "final_calib" not in m or "rsize" not in m:
        raise CalibrationFileError(f"{source}: expected the toolbox's 'final_calib' and 'rsize', found "
                                   f"{sorted(k for k in m if not k.startswith('__'))}")
    c = m["final_calib"]
    vals = {}
    for key, shape in _MAT_FIELDS.items():
        if not hasattr(c, key):
            raise CalibrationFileError(f"{source}: final_calib has no '{key}'; expected {sorted(_MAT_FIELDS)}")
        try:
            v = np.asarray(getattr(c, key), dtype=np.float64)
        except (TypeError, ValueError):
            v = np.zeros(0)
        if v.shape != shape or not np.all(np.isfinite(v)):
            raise CalibrationFileError(f"{source}: final_calib.{key}: expected {' × '.join(map(str, shape))} finite "
                                       f"numbers, found shape {v.shape}")
        vals[key] = v
    rsize = np.asarray(m["rsize"], dtype=np.float64).ravel()
    if rsize.size < 2:
        raise CalibrationFileError(f"{source}: rsize: expected (rows, cols[, channels]), found {rsize.tolist()}")
    cal = _calibration(source, rsize, vals["rK"], vals["rkc"], vals["dK"], vals["dkc"], vals["dR"], vals["dt"],
                       vals["dc"], vals["dc_alpha"], vals["dc_beta"])
    return cal, _board_from_grid(m.get("rgb_grid_x"))


def _board_from_grid(grid) -> tuple[tuple[int, int], float] | None:
    """(inner corners (cols, rows), square m) of the toolbox's corner grid of one view, (3, N) in
    the board frame (x fastest), when it is a regular grid; else None."""
    g = grid[0] if isinstance(grid, np.ndarray) and grid.dtype == object and grid.size else grid
    try:
        g = np.asarray(g, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if g.ndim != 2 or g.shape[0] < 2 or g.shape[1] < 4:
        return None
    xs, ys = np.unique(np.round(g[0], 6)), np.unique(np.round(g[1], 6))
    if len(xs) < 2 or len(ys) < 2 or len(xs) * len(ys) != g.shape[1]:
        return None
    s = float(xs[1] - xs[0])
    if not (s > 0 and np.allclose(np.diff(xs), s, atol=1e-5) and np.allclose(np.diff(ys), s, atol=1e-5)):
        return None
    return (len(xs), len(ys)), s


def read_herrera_set(path, calibration_name: str = CALIBRATION_NAME) -> HerreraSet:
    """Read the index of an image set in the toolbox's layout (images are decoded on demand).

    Parameters
    ----------
    path : str or Path
        The folder (e.g. a clone's ``dataset_original``, or the subset
        ``bench/fetch_real_kinect.py`` writes).
    calibration_name : str
        The calibration file's name in the folder; with the default, a folder without it is read
        with its ``depth_results.mat`` (:func:`load_herrera_results`) instead.

    Raises
    ------
    ImageSetError
        Not a folder, no ``NNNN-d.pgm`` views (another layout), or no calibration file.
    CalibrationFileError
        A malformed calibration file.
    """
    path = Path(path)
    if not path.is_dir():
        raise ImageSetError(f"{path}: expected a folder of Kinect views (NNNN-d.pgm, NNNN-c1.jpg, "
                            f"{CALIBRATION_NAME}), found {'a file' if path.exists() else 'nothing'}")
    depth, colour = {}, {}
    for p in path.iterdir():
        m = _VIEW_FILE.fullmatch(p.name)
        if m:
            (depth if m.group(2) == "d.pgm" else colour)[m.group(1)] = p
    if not depth:
        names = sorted(p.name for p in path.iterdir())[:6]
        raise ImageSetError(f"{path}: unknown layout: expected views as NNNN-d.pgm (raw disparity) with "
                            f"NNNN-c1.jpg (colour) and {calibration_name} (Herrera's toolbox), found "
                            f"{names if names else 'an empty folder'}"
                            + (" (a kinectnet capture folder: use read_capture_folder)"
                               if (path / "frames.yaml").exists() else ""))
    cal_path = path / calibration_name
    board = None
    if cal_path.is_file():
        cal = load_herrera_calibration(cal_path)
    elif calibration_name == CALIBRATION_NAME and (path / RESULTS_NAME).is_file():
        cal, board = load_herrera_results(path / RESULTS_NAME)
    else:
        raise ImageSetError(f"{path}: {len(depth)} views but no calibration file: expected {calibration_name} "
                            f"(the toolbox's joint calibration)"
                            f"{f' or {RESULTS_NAME} (its result file)' if calibration_name == CALIBRATION_NAME else ''}"
                            f" beside them")
    views = tuple(HerreraView(k, depth[k], colour.get(k)) for k in sorted(depth, key=lambda s: (len(s), s)))
    return HerreraSet(path, cal, views, board)
