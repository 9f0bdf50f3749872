"""The paper's fusion (§4.4): every sensor's raw depth and colour through its own calibration,
moved into the reference sensor's frame, merged as they are.

"These models are obtained by only merging the raw depth and color images via the
experimentally estimated calibration parameters. No filtering or smoothing is applied on data."
So each sensor's frame goes through :func:`calib.registration.registered_cloud` (Eqs. 2–8: the
(5, 4) px offset, depth model, undistorted back-projection, colour from the RGB camera with its
z-buffer), its points through the rig's ``T_ref_sensor``, and the clouds are concatenated: no
outlier removal, no voxel thinning, no averaging of overlaps. What each point came from (sensor,
IR pixel, its z in its own sensor) travels with it, so that later steps can weigh it by its
own depth noise σ(z), take one sensor's points back into that sensor's frame (ICP, meshing), or
draw the sensors in different colours.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from calib.errors import ImageInputError, ModelError
from calib.kinect import DepthModel
from calib.parallel import ordered_map
from calib.registration import ColouredCloud, depth_points, registered_cloud, write_ply
from calib.rig import Rig
from calib.transforms import check_T, invert_T, transform_points
from fusion.errors import EmptyCloudError, FusionInputError

__all__ = ["FusedCloud", "fuse_frames", "depth_cloud", "write_fused_ply", "frame_arrays"]

MAX_SENSORS = 255
"""Most sensors one cloud holds: the per-point sensor index is a uint8 (PLY ``uchar``)."""


@dataclass(frozen=True, eq=False)
class FusedCloud:
    """Points of several sensors merged in the reference sensor's IR frame.

    Attributes
    ----------
    points : ndarray (N, 3) float64
        Points (m) in the reference sensor's IR camera frame (OpenCV: x right, y down,
        z forward).
    colours : ndarray (N, 3) uint8
        R, G, B; meaningful only where ``has_colour`` (0 elsewhere: read the mask).
    has_colour : ndarray (N,) bool
        The point's own RGB camera saw it (inside its image, not hidden).
    sensor_index : ndarray (N,) uint8
        Which sensor each point came from: an index into ``sensor_names``.
    sensor_names : tuple of str
        The fused sensors, in the rig's order.
    z_sensor_m : ndarray (N,) float64
        Each point's z (m, along its own IR camera's optical axis): the depth its noise
        σ(z) = :meth:`calib.kinect.DepthModel.sigma_z_m` goes with.
    pixels : ndarray (N, 2) float64
        The IR pixel (u, v) of its own sensor (after Eq. 2) each point came from.
    T_ref_sensor : dict of str → ndarray (4, 4)
        The poses the points were moved with (sensor IR frame → reference IR frame, m).
    reference : str
        The reference sensor's name (whose frame ``points`` are in).
    """

    points: np.ndarray
    colours: np.ndarray
    has_colour: np.ndarray
    sensor_index: np.ndarray
    sensor_names: tuple[str, ...]
    z_sensor_m: np.ndarray
    pixels: np.ndarray
    T_ref_sensor: dict = field(default_factory=dict)
    reference: str = ""

    def __len__(self) -> int:
        return len(self.points)

    def sensor_mask(self, name: str) -> np.ndarray:
        """(N,) bool: the points of sensor ``name``.

        Raises
        ------
        FusionInputError
            If ``name`` is not one of ``sensor_names``.
        """
        if name not in self.sensor_names:
            raise FusionInputError(f"the fused cloud has no sensor {name!r}; its sensors are "
                                   f"{list(self.sensor_names)}")
        return self.sensor_index == self.sensor_names.index(name)

    def counts(self) -> dict[str, int]:
        """Points per sensor."""
        n = np.bincount(self.sensor_index, minlength=len(self.sensor_names))
        return {s: int(c) for s, c in zip(self.sensor_names, n)}

    def sensor_points(self, name: str) -> np.ndarray:
        """(M, 3) float64: sensor ``name``'s points back in its own IR frame (m)."""
        return transform_points(invert_T(self.T_ref_sensor[name]), self.points[self.sensor_mask(name)])

    def sigma_z_m(self) -> np.ndarray:
        """(N,) float64: each point's random depth error (1σ, m) at its own depth."""
        return DepthModel.sigma_z_m(self.z_sensor_m)

    def select(self, mask) -> "FusedCloud":
        """The points where ``mask`` ((N,) bool, or an index array) is set; same sensors."""
        return FusedCloud(self.points[mask], self.colours[mask], self.has_colour[mask], self.sensor_index[mask],
                          self.sensor_names, self.z_sensor_m[mask], self.pixels[mask], dict(self.T_ref_sensor),
                          self.reference)

    def with_poses(self, T_ref_sensor: Mapping[str, np.ndarray]) -> "FusedCloud":
        """The same measurements moved with other poses (e.g. after ICP): each sensor's points
        go back to its own frame with the old pose and out with the new one. Sensors not in
        ``T_ref_sensor`` keep theirs.

        Raises
        ------
        FusionInputError
            For a sensor the cloud does not have or a pose that is not a rigid 4×4.
        """
        poses = dict(self.T_ref_sensor)
        pts = self.points.copy()
        for name, T in T_ref_sensor.items():
            m = self.sensor_mask(name)
            T_new = _checked_pose(T, name)
            pts[m] = transform_points(T_new @ invert_T(self.T_ref_sensor[name]), self.points[m])
            poses[name] = T_new
        return FusedCloud(pts, self.colours, self.has_colour, self.sensor_index, self.sensor_names,
                          self.z_sensor_m, self.pixels, poses, self.reference)

    def coloured_cloud(self) -> ColouredCloud:
        """The cloud as a :class:`calib.registration.ColouredCloud` (its ``points_ir`` are in the
        reference IR frame)."""
        return ColouredCloud(self.points, self.colours, self.has_colour, self.pixels)


def _checked_pose(T, name: str) -> np.ndarray:
    if T is None:
        raise FusionInputError(f"sensor {name!r} has no pose: expected T_ref_sensor, a rigid 4×4 "
                               f"(sensor IR frame → reference IR frame, m), found None")
    try:
        return check_T(T, f"sensor {name!r}: T_ref_sensor")
    except ModelError as e:
        raise FusionInputError(f"sensor {name!r} has no usable pose: {e}") from e


def frame_arrays(frame, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(raw depth, RGB image) of one frame given as a pair or as an object with ``raw_depth``
    and ``rgb`` attributes (a rendered or captured frame).

    Raises
    ------
    FusionInputError
        If neither, or either array is missing (None).
    """
    if hasattr(frame, "raw_depth") and hasattr(frame, "rgb"):
        raw, rgb = frame.raw_depth, frame.rgb
    elif isinstance(frame, (tuple, list)) and len(frame) == 2:
        raw, rgb = frame
    else:
        raise FusionInputError(f"sensor {name!r}: expected a frame (raw_depth (480, 640) uint16, rgb "
                               f"(480, 640, 3) uint8) or an object with .raw_depth and .rgb, found "
                               f"{type(frame).__name__}")
    missing = [k for k, v in (("raw_depth", raw), ("rgb", rgb)) if v is None]
    if missing:
        raise FusionInputError(f"sensor {name!r}: the frame has no {' and no '.join(missing)}; fusion "
                               f"needs both the raw depth and the colour image")
    return raw, rgb


def _sensors_and_poses(frames, rig: Rig, what: str, value: str) -> tuple[tuple[str, ...], dict]:
    """The sensors of a mapping of frames, in the rig's order (whatever the mapping's), and their
    checked poses; FusionInputError for no frames, sensors the rig lacks (all named), too many."""
    if not isinstance(rig, Rig):
        raise FusionInputError(f"expected a calib.rig.Rig, found {type(rig).__name__}")
    if not isinstance(frames, Mapping) or not frames:
        raise FusionInputError(f"expected {what} as a non-empty mapping sensor name → {value} "
                               f"for some of the rig's sensors {rig.names}, found "
                               f"{'an empty mapping' if isinstance(frames, Mapping) else type(frames).__name__}")
    unknown = [s for s in frames if s not in rig.names]
    if unknown:
        raise FusionInputError(f"{what} for sensor(s) {unknown} that rig '{rig.name}' does not have; "
                               f"expected some of its sensors {rig.names}")
    names = tuple(s for s in rig.names if s in frames)
    if len(names) > MAX_SENSORS:
        raise FusionInputError(f"expected at most {MAX_SENSORS} sensors in one cloud, found {len(names)}")
    return names, {s: _checked_pose(getattr(rig.sensor(s), "T_ref_sensor", None), s) for s in names}


def fuse_frames(frames: Mapping, rig: Rig, undistort: bool = True, occlusion: bool = True) -> FusedCloud:
    """Merge the sensors' frames into one coloured cloud in the reference frame (paper §4.4).

    Parameters
    ----------
    frames : mapping of str → (raw_depth, rgb)
        Per sensor name: its raw depth (480, 640) uint16 as delivered, with the (5, 4) px offset,
        2047 = no data, and its colour image (480, 640, 3) uint8 (R, G, B) taken with it. An
        object with ``raw_depth`` and ``rgb`` attributes does too. Any subset of the rig's
        sensors.
    rig : Rig
        The (calibrated) rig: each sensor's Kinect model and its ``T_ref_sensor``.
    undistort, occlusion : bool
        Passed to :func:`calib.registration.registered_cloud` (the paper's pipeline: both on).

    Returns
    -------
    FusedCloud
        Every depth pixel with data of every frame, unfiltered, in the rig's sensor order.

    Raises
    ------
    FusionInputError
        No frames; a frame for a sensor the rig does not have (all such are named, with the
        rig's sensors); a sensor without a usable pose; a frame that is not (raw depth, RGB).
    calib.errors.ImageInputError
        An array of the wrong shape or type for its sensor (the message names the sensor).
    EmptyCloudError
        No frame has any depth.
    """
    names, poses = _sensors_and_poses(frames, rig, "frames", "(raw_depth, rgb)")

    def registered(s):
        raw, rgb = frame_arrays(frames[s], s)
        try:
            return registered_cloud(raw, rgb, rig.kinect(s), undistort=undistort, occlusion=occlusion)
        except ImageInputError as e:  # say which sensor's array it was
            raise ImageInputError(f"sensor {s!r}: {e}") from e

    # each sensor's cloud is its own (numpy's large array operations leave the lock): on every
    # core, in the sensors' order; an error is the first sensor's, as one after another
    parts = [(i, s, c) for i, (s, c) in enumerate(zip(names, ordered_map(registered, names)))]
    total = sum(len(c) for _, _, c in parts)
    if total == 0:
        raise EmptyCloudError(f"no depth in any frame: sensors {list(names)} all report 2047 (no data) "
                              f"everywhere; expected depth pixels with data")
    points = np.concatenate([transform_points(poses[s], c.points_ir) for _, s, c in parts])
    return FusedCloud(
        points=points,
        colours=np.concatenate([c.colours for _, _, c in parts]),
        has_colour=np.concatenate([c.has_colour for _, _, c in parts]),
        sensor_index=np.concatenate([np.full(len(c), i, np.uint8) for i, _, c in parts]),
        sensor_names=names,
        z_sensor_m=np.concatenate([c.points_ir[:, 2] for _, _, c in parts]),
        pixels=np.concatenate([c.pixels for _, _, c in parts]),
        T_ref_sensor=poses,
        reference=rig.reference,
    )


def depth_cloud(depth_frames: Mapping, rig: Rig, undistort: bool = True) -> FusedCloud:
    """Several raw depth frames per sensor, without colour, merged in the reference frame: a
    static scene (the empty bay whose floor :func:`fusion.floor.calibrate_floor` fits) seen
    frame after frame, each frame's points kept as they are (Eqs. 2–5, no averaging).

    Parameters
    ----------
    depth_frames : mapping of str → sequence of ndarray (480, 640) uint16
        Per sensor name: its raw depth frames as delivered (with the (5, 4) px offset, 2047 =
        no data). Any subset of the rig's sensors.
    rig : Rig
        The (calibrated) rig.
    undistort : bool
        As :func:`calib.registration.depth_points`.

    Returns
    -------
    FusedCloud
        ``has_colour`` all False (colours 0); ``pixels`` of the frame each point came from.

    Raises
    ------
    FusionInputError
        As :func:`fuse_frames` (no frames, unknown sensors, no pose), and a sensor with an
        empty list of frames.
    calib.errors.ImageInputError
        A frame of the wrong shape or type (the message names the sensor and the frame).
    EmptyCloudError
        No frame has any depth.
    """
    names, poses = _sensors_and_poses(depth_frames, rig, "depth frames", "list of raw depth images")
    empty = [s for s in names if len(depth_frames[s]) == 0]
    if empty:
        raise FusionInputError(f"sensor(s) {empty}: expected at least one raw depth frame, found none")
    jobs = [(i, s, k, raw) for i, s in enumerate(names) for k, raw in enumerate(depth_frames[s])]

    def points_of(job):
        i, s, k, raw = job
        try:
            return depth_points(raw, rig.kinect(s), undistort=undistort)
        except ImageInputError as e:
            raise ImageInputError(f"sensor {s!r}, depth frame {k}: {e}") from e

    pts, pix, zs, idx = [], [], [], []
    # the frames' points on every core (as fuse_frames' sensors), in order
    for (i, s, _, _), (P, px) in zip(jobs, ordered_map(points_of, jobs)):
        pts.append(transform_points(poses[s], P))
        pix.append(px)
        zs.append(P[:, 2])
        idx.append(np.full(len(P), i, np.uint8))
    n = sum(len(p) for p in pts)
    if n == 0:
        raise EmptyCloudError(f"no depth in any frame: sensors {list(names)} all report 2047 (no data) "
                              f"everywhere; expected depth pixels with data")
    return FusedCloud(points=np.concatenate(pts), colours=np.zeros((n, 3), np.uint8), has_colour=np.zeros(n, bool),
                      sensor_index=np.concatenate(idx), sensor_names=names, z_sensor_m=np.concatenate(zs),
                      pixels=np.concatenate(pix), T_ref_sensor=poses, reference=rig.reference)


def write_fused_ply(path, cloud: FusedCloud, binary: bool = True, include_uncoloured: bool = True):
    """Write a fused cloud as PLY, atomically: ``x y z`` float32 (m, reference IR frame),
    ``red green blue`` uchar, then (with ``include_uncoloured``) ``has_colour`` uchar, and
    ``sensor`` uchar, the index into the sensor names listed in the header's comment.

    Parameters
    ----------
    path : str or os.PathLike
        Target file; its folder must exist.
    cloud : FusedCloud
    binary : bool
        ``binary_little_endian`` (True) or ``ascii``.
    include_uncoloured : bool
        Also write the points no RGB camera saw (the paper keeps all data; their ``has_colour``
        is 0 so that their colour 0, 0, 0 is never read as black).

    Returns
    -------
    Path

    Raises
    ------
    FusionInputError
        If ``cloud`` is not a FusedCloud.
    calib.errors.OutputError
        If the file cannot be written (an old file is left as it was).
    """
    if not isinstance(cloud, FusedCloud):
        raise FusionInputError(f"write_fused_ply expects a FusedCloud, found {type(cloud).__name__}")
    comment = (f"kinectnet fused cloud, reference {cloud.reference} IR frame, metres; "
               f"sensor index: {' '.join(f'{i}={s}' for i, s in enumerate(cloud.sensor_names))}")
    return write_ply(path, cloud.coloured_cloud(), binary=binary, include_uncoloured=include_uncoloured,
                     extra_properties={"sensor": cloud.sensor_index.astype(np.uint8)}, comment=comment)
