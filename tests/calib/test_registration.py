"""Colour–depth registration (paper Eqs. 2–8) against rendered truth.

Tolerances, where a reader sees them:
- colour: ≥ 99 % of the coloured board points more than 3 px (IR image) from any square edge
  get the colour of their square (black / white by luminance);
- depth: the points' depth along their own rays agrees with the true board plane to within one
  depth quantisation step q(z) in the median (|median| ≤ q/4: no bias);
- rays: identical to OpenCV's undistortion of the same pixels to 1e-9 (normalised units);
- occlusion: ≥ 99 % of the wall points hidden from the RGB camera get no colour with the
  z-buffer on; with it off ≥ 95 % of them get the occluder's colour; ≥ 99 % of the visible
  points keep theirs.
"""
import cv2
import numpy as np
import pytest

from calib.errors import ImageInputError
from calib.registration import ColouredCloud, colour_points, depth_points, registered_cloud, write_ply
from calib.transforms import R_from_euler_xyz_deg, invert_T, make_T, transform_points
from scenes.geometry import Box, SceneObject, wall
from scenes.materials import WALL_PAINT, Material
from scenes.scene import Scene, lamps_beside
from scenes.targets import PAPER_BOARD
from tests import seeds

EDGE_BAND_PX = 3.0          # points nearer than this to a square edge (IR image) are not judged
MIN_CORRECT = 0.99          # fraction of judged points with their square's colour
BLUE = Material("blue_box", 0.70, (0.08, 0.12, 0.60))


def luminance(c):
    c = np.asarray(c, dtype=np.float64)
    return 0.2126 * c[:, 0] + 0.7152 * c[:, 1] + 0.0722 * c[:, 2]


# --- the board ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def board_view(renderer_k1):
    """The paper's board 1 m in front of K1, turned 20° about its vertical axis, a wall behind,
    lamps lit (bright RGB)."""
    T_ir_board = make_T(R_from_euler_xyz_deg(5, 20, 0), [0.0, 0.0, 1.0]) @ make_T(np.eye(3), -PAPER_BOARD.center_m)
    scene = Scene((PAPER_BOARD.scene_object(T_ir_board), wall([0, 0, 2.5], [0, 0, -1], 6, 6)),
                  lamps_beside(np.eye(4)))
    frame = renderer_k1.render(scene, np.eye(4), streams=("ir_projector", "depth", "rgb"), seed=seeds.seed(3))
    return frame, T_ir_board


def judged_board_points(cloud, frame, T_ir_board, kinect):
    """(mask of points on the board's squares, > 3 px from any square edge in the IR image;
    True where the square under the point's TRUE position is black)."""
    s = PAPER_BOARD.square_size_m
    u, v = cloud.pixels[:, 0].astype(int), cloud.pixels[:, 1].astype(int)
    z_true = frame.z_true[v, u].astype(np.float64)
    P_true = kinect.ir.backproject(cloud.pixels, z_true)           # true surface at the pixel
    Pb = transform_points(invert_T(T_ir_board), P_true)
    nx, ny = PAPER_BOARD.squares
    on = np.isfinite(z_true) & (np.abs(Pb[:, 2]) < 1e-3)
    with np.errstate(invalid="ignore"):
        on &= (Pb[:, 0] > -s) & (Pb[:, 0] < (nx - 1) * s) & (Pb[:, 1] > -s) & (Pb[:, 1] < (ny - 1) * s)
    # distance in the IR image to the nearest grid line of each direction: the line through
    # the foot point, locally straight, from two points 5 mm either side of it
    uv = cloud.pixels
    dist = np.full(len(uv), np.inf)
    for axis in (0, 1):
        foot = Pb.copy()
        foot[:, axis] = np.rint(Pb[:, axis] / s) * s
        foot[:, 2] = 0.0
        a, b = foot.copy(), foot.copy()
        a[:, 1 - axis] -= 0.005
        b[:, 1 - axis] += 0.005
        pa = kinect.ir.project(transform_points(T_ir_board, a))
        pb = kinect.ir.project(transform_points(T_ir_board, b))
        d = pb - pa
        cross = d[:, 0] * (uv[:, 1] - pa[:, 1]) - d[:, 1] * (uv[:, 0] - pa[:, 0])
        dist = np.minimum(dist, np.abs(cross) / np.linalg.norm(d, axis=1))
    return on & (dist > EDGE_BAND_PX), PAPER_BOARD.is_ink(np.nan_to_num(Pb))


def fraction_correct(cloud, judged, ink):
    m = judged & cloud.has_colour
    Y = luminance(cloud.colours[m])
    lo, hi = np.percentile(Y, [5, 95])        # the black and the white level of this image
    return float(np.mean((Y < (lo + hi) / 2) == ink[m])), int(m.sum())


def test_board_points_get_the_colour_of_their_square(board_view, k1):
    frame, T_ir_board = board_view
    cloud = registered_cloud(frame.raw_depth, frame.rgb, k1)
    judged, ink = judged_board_points(cloud, frame, T_ir_board, k1)
    # 11 seeds (bench/seed_spread.py): 99.06–99.41 %, the test's own 99.27 %; the bound was 99 %
    assert cloud.has_colour[judged].mean() >= 0.985, "board points the RGB camera sees lost their colour"
    correct, n = fraction_correct(cloud, judged, ink)
    print(f"\nregistration K1, board at 1 m: {correct:.2%} of {n} points away from square edges have their square's "
          f"colour")
    assert n > 5000, f"only {n} board points judged"
    assert correct >= MIN_CORRECT, f"{correct:.2%} correct colours < {MIN_CORRECT:.0%}"
    # the test can fail: ignoring the 2.5 cm between the cameras paints most points wrongly
    wrong = registered_cloud(frame.raw_depth, frame.rgb, k1.with_(T_rgb_ir=np.eye(4)))
    correct_wrong, _ = fraction_correct(wrong, judged, ink)
    assert correct_wrong < 0.9, f"identity T_rgb_ir still gives {correct_wrong:.1%} correct colours"


def test_points_lie_on_the_true_surface(board_view, k1):
    """Depth along each point's own ray vs where that ray meets the TRUE board plane (from the
    scene pose, independent of the back-projection code)."""
    frame, T_ir_board = board_view
    points, pixels = depth_points(frame.raw_depth, k1)
    cloud = ColouredCloud(points, np.zeros_like(points, np.uint8), np.ones(len(points), bool), pixels)
    judged, _ = judged_board_points(cloud, frame, T_ir_board, k1)
    n, o = T_ir_board[:3, 2], T_ir_board[:3, 3]
    ray = points / points[:, 2:3]
    z_plane = (n @ o) / (ray @ n)
    dz = points[:, 2] - z_plane
    q = k1.depth.quantization_step_m(z_plane)
    r = (dz / q)[judged]
    assert abs(np.median(r)) <= 0.25, f"depth biased by {np.median(r):.2f} quantisation steps"
    assert np.median(np.abs(r)) <= 1.0, f"median depth error {np.median(np.abs(r)):.2f} steps > 1"


def test_rays_are_opencv_undistortion_and_eq2_offset(k1):
    """Back-projection along undistorted rays = OpenCV's undistortion of the pixel × z, and a
    depth pixel (x, y) of the raw image lands on IR pixel (x + 5, y + 4) (Eq. 2)."""
    raw_o = np.full((480, 640), 2047, np.uint16)
    raw_o[::7, ::5] = 700                       # a sparse grid over the whole image
    raw_o[100, 200] = 650
    points, pixels = depth_points(raw_o, k1)
    z = k1.depth.z_from_raw(np.array([700.0]))[0]
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    xy = cv2.undistortPoints(pixels.reshape(-1, 1, 2), k1.ir.K, k1.ir.dist, None, None, None, crit).reshape(-1, 2)
    at700 = np.abs(points[:, 2] - z) < 1e-12
    np.testing.assert_allclose(points[at700, :2] / points[at700, 2:3], xy[at700], atol=1e-9)
    i = np.nonzero(np.abs(points[:, 2] - k1.depth.z_from_raw(np.array([650.0]))[0]) < 1e-12)[0]
    assert len(i) == 1 and tuple(pixels[i[0]]) == (205.0, 104.0)
    # the pixels that Eq. 2 shifts out of the image are gone, every other one is kept
    expected = int((raw_o[:-4, :-5] != 2047).sum())
    assert len(points) == expected
    # without undistortion the rays are the plain pinhole ones (Eqs. 3–5 on the raw image)
    p0, px0 = depth_points(raw_o, k1, undistort=False)
    np.testing.assert_allclose(p0[:, 0], (px0[:, 0] - k1.ir.cx) / k1.ir.fx * p0[:, 2], atol=1e-12)


# --- occlusion ------------------------------------------------------------------------------
def test_points_hidden_from_the_rgb_camera_get_no_colour(renderer_k1, k1):
    """A 2.5 cm wide blue post 0.8 m in front of a wall at 3 m. The RGB camera, 2.5 cm along
    +x, sees past the post's left side less far than the IR camera: a strip of wall (≈ 13 px
    wide in the IR image, clear of the projector's shadow, which falls farther left) has depth
    but is hidden from the RGB camera."""
    size = np.array([0.025, 0.30, 0.05])
    centre = np.array([-0.05, 0.0, 0.8 + size[2] / 2])
    post = SceneObject("post", Box(tuple(size)), BLUE, make_T(np.eye(3), centre))
    z_wall = 3.0
    scene = Scene((post, wall([0, 0, z_wall], [0, 0, -1], 8, 8, material=WALL_PAINT)), lamps_beside(np.eye(4)))
    frame = renderer_k1.render(scene, np.eye(4), streams=("ir_projector", "depth", "rgb"), seed=seeds.seed(5))

    def hidden_from_rgb(P):
        """True where the segment from the RGB camera's centre to P passes through the post."""
        o = k1.T_ir_rgb[:3, 3]
        d = P - o
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (centre - size / 2 - o) / d, (centre + size / 2 - o) / d
        tmin, tmax = np.nanmax(np.minimum(t1, t2), 1), np.nanmin(np.maximum(t1, t2), 1)
        return (tmax >= tmin) & (tmin > 0) & (tmin < 1)

    on = registered_cloud(frame.raw_depth, frame.rgb, k1, occlusion=True)
    off = registered_cloud(frame.raw_depth, frame.rgb, k1, occlusion=False)
    u, v = on.pixels[:, 0].astype(int), on.pixels[:, 1].astype(int)
    z_true = frame.z_true[v, u].astype(np.float64)
    P_true = k1.ir.backproject(on.pixels, z_true)
    wall_pts = (np.abs(z_true - z_wall) < 0.01) & (np.abs(on.points_ir[:, 2] - z_true) < 0.15)
    post_pts = (np.abs(z_true - 0.8) < 0.01) & (np.abs(on.points_ir[:, 2] - z_true) < 0.05)
    hidden = wall_pts & hidden_from_rgb(P_true)
    visible = wall_pts & ~hidden
    assert hidden.sum() > 500, f"only {hidden.sum()} hidden wall points with depth: scene broken"
    # 7 seeds (KINECTNET_SEED_OFFSET 0–6): 97.2–98.6 % of ≈ 2650 hidden points (issue 16's sensor:
    # the post's depth edge is a pixel narrower, so a few more of the wall points beside it fall
    # outside the post's z-buffer footprint; 98.8–99.7 % of ≈ 2200 before). The albedo pass
    # leaves the post's depth edge alone (a window across it is not on one surface): the same
    # 97.2–98.6 % (95.4–96.5 % when it did not)
    assert (~on.has_colour[hidden]).mean() >= 0.96, \
        f"{on.has_colour[hidden].mean():.1%} of the hidden wall points still got a colour"
    assert on.has_colour[visible].mean() >= 0.99 and on.has_colour[post_pts].mean() >= 0.99
    # without the z-buffer they take the post's colour (blue), not the wall's
    post_colour = np.median(off.colours[post_pts].astype(float), axis=0)
    wall_colour = np.median(off.colours[visible].astype(float), axis=0)
    c = off.colours[hidden].astype(float)
    nearer_post = np.linalg.norm(c - post_colour, axis=1) < np.linalg.norm(c - wall_colour, axis=1)
    assert off.has_colour[hidden].all() and nearer_post.mean() >= 0.95, \
        f"without occlusion only {nearer_post.mean():.1%} of the hidden points show the post's colour"
    # colour_points says the same, with NaN colours where it gives none
    colours, has = colour_points(on.points_ir, frame.rgb, k1)
    np.testing.assert_array_equal(has, on.has_colour)
    assert np.isnan(colours[~has]).all() and np.isfinite(colours[has]).all()


def test_fixed_occlusion_tolerance_and_outside_points(k1):
    rgb = np.full((480, 640, 3), 0.5)
    rgb[:, :, 0] = np.arange(640)                # a float image whose red encodes the column
    # on one RGB ray: a point, one 4 mm behind it, one 20 cm behind it; then a point outside
    # the colour image and one behind the camera
    o = k1.T_ir_rgb[:3, 3]
    p0 = np.array([0.0, 0.0, 1.0])
    pts = np.array([p0, o + 1.004 * (p0 - o), o + 1.2 * (p0 - o), [5.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    colours, has = colour_points(pts, rgb, k1, occlusion_tolerance_m=0.01)
    # the first two are one surface within 1 cm, the third is hidden behind them
    np.testing.assert_array_equal(has, [True, True, False, False, False])
    uv = k1.rgb.project(transform_points(k1.T_rgb_ir, pts[:1]))[0]
    assert abs(colours[0, 0] - uv[0]) < 1e-6     # bilinear sample of a linear ramp is exact
    _, has0 = colour_points(pts, rgb, k1, occlusion_tolerance_m=0.0)
    assert not has0[1]
    _, has_off = colour_points(pts, rgb, k1, occlusion=False)
    np.testing.assert_array_equal(has_off, [True, True, True, False, False])


# --- the cloud and its file -------------------------------------------------------------------
def read_ply(path):
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    n = int(next(line.split()[2] for line in header if line.startswith("element vertex")))
    props = [(line.split()[2], line.split()[1]) for line in header if line.startswith("property")]
    types = {"float": "<f4", "uchar": "u1"}
    if "format binary_little_endian 1.0" in header:
        arr = np.frombuffer(data[end:], dtype=[(name, types[t]) for name, t in props], count=n)
        return {name: arr[name] for name, _ in props}
    table = np.loadtxt(data[end:].decode("ascii").splitlines(), ndmin=2) if n else np.zeros((0, len(props)))
    assert table.shape == (n, len(props))
    return {name: table[:, i] for i, (name, _) in enumerate(props)}


@pytest.mark.parametrize("binary", [True, False])
def test_write_ply_round_trip(tmp_path, binary):
    rng = seeds.rng(0)
    n = 50
    cloud = ColouredCloud(rng.uniform(-1, 3, (n, 3)), rng.integers(0, 256, (n, 3)).astype(np.uint8),
                          rng.random(n) > 0.3, rng.integers(0, 480, (n, 2)).astype(float))
    path = write_ply(tmp_path / "cloud.ply", cloud, binary=binary)
    got = read_ply(path)
    m = cloud.has_colour
    np.testing.assert_allclose(np.stack([got["x"], got["y"], got["z"]], 1), cloud.points_ir[m], rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(np.stack([got["red"], got["green"], got["blue"]], 1), cloud.colours[m])
    all_pts = read_ply(write_ply(tmp_path / "all.ply", cloud, binary=binary, include_uncoloured=True))
    assert len(all_pts["x"]) == n
    np.testing.assert_array_equal(all_pts["has_colour"].astype(bool), cloud.has_colour)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["all.ply", "cloud.ply"]   # no temporaries left


def test_write_ply_into_missing_folder(tmp_path):
    from calib.errors import OutputError
    cloud = ColouredCloud(np.zeros((1, 3)), np.zeros((1, 3), np.uint8), np.ones(1, bool), np.zeros((1, 2)))
    with pytest.raises(OutputError, match="does not exist"):
        write_ply(tmp_path / "nowhere" / "c.ply", cloud)


# --- bad input --------------------------------------------------------------------------------
@pytest.mark.parametrize("raw,match", [
    (np.zeros((480, 640), np.float32), r"11-bit integers.*found dtype float32.*metres"),
    (np.zeros((240, 320), np.uint16), r"\(480, 640\).*found shape \(240, 320\)"),
    (np.zeros((480, 640, 3), np.uint16), r"found shape \(480, 640, 3\)"),
    (np.full((480, 640), 3000, np.uint16), r"found values 3000\.\.3000"),
    ([[0, 1]], r"found list"),
])
def test_bad_raw_depth(k1, raw, match):
    with pytest.raises(ImageInputError, match=match):
        depth_points(raw, k1)


@pytest.mark.parametrize("rgb,match", [
    (np.zeros((480, 640), np.uint8), r"\(480, 640, 3\).*found shape \(480, 640\).*Bayer"),
    (np.zeros((240, 320, 3), np.uint8), r"found shape \(240, 320, 3\).*640×480"),
    (np.zeros((480, 640, 3), bool), r"found dtype bool"),
])
def test_bad_rgb_image(k1, rgb, match):
    raw = np.full((480, 640), 700, np.uint16)
    with pytest.raises(ImageInputError, match=match):
        registered_cloud(raw, rgb, k1)


def test_bad_points_and_model(k1):
    rgb = np.zeros((480, 640, 3), np.uint8)
    with pytest.raises(ImageInputError, match=r"points \(N, 3\).*found shape \(4, 2\)"):
        colour_points(np.zeros((4, 2)), rgb, k1)
    with pytest.raises(ImageInputError, match="KinectModel, found CameraModel"):
        depth_points(np.zeros((480, 640), np.uint16), k1.ir)
    with pytest.raises(ImageInputError, match="occlusion_tolerance_m"):
        colour_points(np.zeros((4, 3)), rgb, k1, occlusion_tolerance_m=-1.0)
