"""Stage 2 camera model: depth PNG packing, back-projection of known pixels, the tilt rotation, projection."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from bimanual_bench.errors import KitFormatError
from bimanual_bench.perception.camera import (
    BOX_EDGES,
    CX,
    CY,
    FX,
    FY,
    Camera,
    box_corners,
    decode_depth,
    encode_depth,
    read_depth_png,
    rotation_x,
    write_depth_png,
)


def test_intrinsics_are_the_datasets():
    assert FX == pytest.approx(320 / math.tan(math.radians(27)))
    assert FY == pytest.approx(240 / math.tan(math.radians(22.5)))
    assert FX == pytest.approx(628.035, abs=1e-3)
    assert FY == pytest.approx(579.411, abs=1e-3)
    assert (CX, CY) == (320, 240)


def test_depth_packing_by_hand():
    depth = np.array([[0, 1, 255, 256], [1000, 65535, 300, 4096]], dtype=np.uint16)
    img = encode_depth(depth)
    assert img.dtype == np.uint8 and img.shape == (2, 4, 3)
    # OpenCV's BGR order: R is channel 2, G channel 1, B channel 0 is unused.
    assert img[1, 0].tolist() == [0, 3, 232]  # 1000 = 3 * 256 + 232
    assert img[1, 1].tolist() == [0, 255, 255]
    assert img[0, 3].tolist() == [0, 1, 0]
    assert np.array_equal(decode_depth(img), depth)
    assert np.array_equal(img[..., 2].astype(int) + 256 * img[..., 1].astype(int), depth)


def test_depth_png_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    depth = rng.integers(0, 65536, size=(480, 640)).astype(np.uint16)
    depth[:10] = 0
    path = tmp_path / "frame_0.png"
    assert cv2.imwrite(str(path), encode_depth(depth))
    back = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert back.shape == (480, 640, 3) and back.dtype == np.uint8
    assert np.array_equal(decode_depth(back), depth)
    write_depth_png(tmp_path / "chunk_0" / "frame_1.png", depth)
    assert np.array_equal(read_depth_png(tmp_path / "chunk_0" / "frame_1.png"), depth)


def test_encode_rejects_out_of_range():
    with pytest.raises(ValueError, match="0..65535"):
        encode_depth(np.array([[70000]]))
    with pytest.raises(ValueError, match="non-finite"):
        encode_depth(np.array([[np.nan]]))
    assert encode_depth(np.array([[999.6]]))[0, 0].tolist() == [0, 3, 232]  # rounded to 1000


@pytest.mark.parametrize(
    "image, message",
    [
        (np.zeros((480, 640), np.uint8), "1-channel"),
        (np.zeros((480, 640), np.uint16), "1-channel"),
        (np.zeros((240, 320, 3), np.uint8), "320×240"),
        (np.zeros((480, 640, 3), np.uint16), "uint16"),
        (np.zeros((480, 640, 4), np.uint8), "4 channels"),
    ],
)
def test_badly_encoded_depth_png_names_the_file(tmp_path, image, message):
    path = tmp_path / "frame_7.png"
    assert cv2.imwrite(str(path), image)
    with pytest.raises(KitFormatError, match=message) as info:
        read_depth_png(path, frame=7)
    assert info.value.file == str(path) and info.value.frame == 7
    assert "R + 256·G" in str(info.value)


def test_missing_or_corrupt_depth_png(tmp_path):
    with pytest.raises(KitFormatError, match="missing depth frame") as info:
        read_depth_png(tmp_path / "frame_3.png", frame=3)
    assert info.value.file.endswith("frame_3.png")
    bad = tmp_path / "frame_4.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(KitFormatError, match="cannot decode"):
        read_depth_png(bad)


def test_backprojection_of_known_pixels_without_tilt():
    cam = Camera()
    # The principal point at 1 m is straight ahead: (0, 0, -1000).
    assert np.allclose(cam.backproject_pixels([320], [240], [1000]), [[0, 0, -1000]])
    # The top-left corner at 2 m, by hand: X = -320 * 2000 / fx = -2000 tan 27°, Y = 240 * 2000 / fy = 2000 tan 22.5°.
    x = -2000 * math.tan(math.radians(27))
    y = 2000 * (math.sqrt(2) - 1)  # tan 22.5° = √2 − 1
    assert np.allclose(cam.backproject_pixels([0], [0], [2000]), [[x, y, -2000]])
    assert x == pytest.approx(-1019.051, abs=1e-3) and y == pytest.approx(828.427, abs=1e-3)
    # The bottom-right pixel (639, 479) at 500 mm.
    expected = [(639 - 320) * 500 / FX, -(479 - 240) * 500 / FY, -500]
    assert np.allclose(cam.backproject_pixels([639], [479], [500]), [expected])


def test_tilt_rotation_by_hand():
    # Rotation about x by -tilt: y' = y cos t + z sin t, z' = -y sin t + z cos t.
    cam = Camera(tilt_deg=19.0)
    s, c = math.sin(math.radians(19)), math.cos(math.radians(19))
    assert np.allclose(cam.backproject_pixels([320], [240], [1000]), [[0, -1000 * s, -1000 * c]])
    assert np.allclose(cam.backproject_pixels([320], [240], [1000]), [[0, -325.568, -945.519]], atol=1e-3)
    # The top-centre pixel looks 22.5° up; a 22.5° tilt makes that ray level: y' = 0, z' = -d / cos 22.5°.
    cam = Camera(tilt_deg=22.5)
    assert np.allclose(cam.backproject_pixels([320], [0], [1000]), [[0, 0, -1000 / math.cos(math.pi / 8)]])
    assert np.allclose(rotation_x(-19.0) @ [0, 0, -1000], [0, -1000 * s, -1000 * c])
    assert np.allclose(rotation_x(30) @ rotation_x(-30), np.eye(3))


def test_organised_backprojection_matches_pixelwise_and_zeros_invalid():
    cam = Camera(tilt_deg=17.0)
    rng = np.random.default_rng(1)
    depth = rng.integers(300, 4000, size=(480, 640)).astype(np.uint16)
    depth[rng.random(depth.shape) < 0.1] = 0
    cloud = cam.backproject(depth)
    v, u = np.mgrid[0:480, 0:640]
    expected = cam.backproject_pixels(u.ravel(), v.ravel(), depth.ravel()).reshape(480, 640, 3)
    assert cloud.dtype == np.float32
    assert np.allclose(cloud, expected, atol=1e-3)
    assert not cloud[depth == 0].any()
    with pytest.raises(ValueError, match="shape"):
        cam.backproject(depth[:10])


def test_projection_inverts_backprojection():
    cam = Camera(tilt_deg=21.0)
    u = np.array([0.0, 100.5, 320.0, 639.0])
    v = np.array([0.0, 200.25, 240.0, 479.0])
    pts = cam.backproject_pixels(u, v, [800.0, 1200.0, 1000.0, 3000.0])
    assert np.allclose(cam.project(pts), np.stack([u, v], axis=1))
    behind = cam.project(np.array([[0.0, 0.0, 500.0]]))
    assert np.isnan(behind).all()


def test_box_corners_and_edges():
    corners = box_corners(np.array([0, 1, 2, 3, 4, 5.0]))
    assert corners.shape == (8, 3)
    assert corners[0].tolist() == [0, 2, 4] and corners[7].tolist() == [1, 3, 5]
    assert len(BOX_EDGES) == 12
    for a, b in BOX_EDGES:  # every edge changes exactly one coordinate
        assert np.count_nonzero(corners[a] != corners[b]) == 1
