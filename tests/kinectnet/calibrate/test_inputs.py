"""kinectnet.calibrate.inputs: the board's corners argument, image files read as stored (bit depth
kept, colour as R, G, B), an image's kind told by its content, the views a mode needs."""
import cv2
import numpy as np
import pytest

import kinectnet.calibrate as kc
from calib.errors import ModelError
from kinectnet.calibrate.inputs import image_kind, read_image, views_needed
from kinectnet.errors import ImageFileError


def test_parse_corners():
    assert kc.parse_corners("8x6") == (8, 6) and kc.parse_corners(" 8×6 ") == (8, 6)
    for bad in ("8", "8x", "x6", "8x6x2", "2x6", "8,6"):
        with pytest.raises(ModelError):
            kc.parse_corners(bad)


def test_corners_fewer_than_3_along_a_side_are_named():
    with pytest.raises(ModelError, match=r"expected at least 3 inner corners along each side, found 2x6"):
        kc.parse_corners("2x6")
    with pytest.raises(ModelError, match=r"expected inner corners as COLUMNSxROWS, e\.g\. 8x6 .*found '8,6'"):
        kc.parse_corners("8,6")


def test_a_colour_image_reads_as_red_green_blue_and_its_alpha_is_dropped(tmp_path):
    rgb = np.zeros((4, 6, 3), np.uint8)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 200, 10, 50           # R, G, B
    cv2.imwrite(str(tmp_path / "c.png"), rgb[..., ::-1])          # OpenCV writes B, G, R
    bgra = np.dstack([rgb[..., ::-1], np.full((4, 6), 7, np.uint8)])
    cv2.imwrite(str(tmp_path / "a.png"), bgra)
    for name in ("c.png", "a.png"):
        img = read_image(tmp_path / name)
        assert img.shape == (4, 6, 3) and img.dtype == np.uint8, name
        assert img[0, 0].tolist() == [200, 10, 50], name


def test_a_16_bit_grey_image_keeps_its_bit_depth(tmp_path):
    ir = np.arange(24, dtype=np.uint16).reshape(4, 6) * 1000       # up to 23000: above any 8-bit value
    cv2.imwrite(str(tmp_path / "ir.png"), ir)
    img = read_image(tmp_path / "ir.png")
    assert img.dtype == np.uint16 and np.array_equal(img, ir)


def test_an_unreadable_image_is_named_with_why(tmp_path):
    (tmp_path / "notes.png").write_text("not an image")
    (tmp_path / "folder.png").mkdir()
    for name, why in (("missing.png", "no such file"), ("folder.png", "is a folder, expected an image file"),
                      ("notes.png", "not a decodable image (expected PNG or JPG, 8- or 16-bit, 12 bytes)")):
        with pytest.raises(ImageFileError) as e:
            read_image(tmp_path / name)
        assert str(e.value) == f"image {tmp_path / name}: {why}"


def test_the_kind_of_an_image_is_told_by_its_content():
    rng = np.random.default_rng(0)
    grey = rng.integers(0, 200, (40, 60), dtype=np.uint8)     # room for + 40 below
    assert image_kind(grey) == "IR or grey"
    assert image_kind(np.dstack([grey] * 3)) == "IR or grey"         # a grey image saved as RGB
    colour = np.dstack([grey, grey, grey + 40])
    assert image_kind(colour) == "colour"
    # 16-bit: channels 9 grey levels (of 8 bits) apart are colour, 7 are not
    g16 = grey.astype(np.uint16) * 256
    assert image_kind(np.dstack([g16, g16, g16 + 9 * 256])) == "colour"
    assert image_kind(np.dstack([g16, g16, g16 + 7 * 256])) == "IR or grey"


def test_views_a_mode_needs():
    assert views_needed("paper") == 30 and views_needed("robust") == 8     # calibrate_intrinsics' defaults
    with pytest.raises(ModelError, match=r"calibration mode must be one of \['robust', 'paper'\], found 'fast'"):
        views_needed("fast")
