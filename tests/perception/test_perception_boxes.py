"""Stage 2: the 2D box → 3D box steps on synthetic depth images, and the 2D boxes of hands."""

from __future__ import annotations

import numpy as np
import pytest

from bimanual_bench.perception.boxes import (
    box_from_points,
    boxes_2d_corners,
    hand_box_2d,
    patch_bounds,
    patch_box,
)
from bimanual_bench.perception.camera import Camera
from bimanual_bench.perception.cloud import TableCrop
from bimanual_bench.perception.clustering import kdtree_labels
from bimanual_bench.perception.synthetic import project_box_2d, render_depth

CAM = Camera(tilt_deg=19.0)
WALL = np.array([-1500, 1500, -2500, 800, -1610, -1600.0])


def depth_of(*boxes):
    return np.rint(render_depth(CAM, boxes)).astype(np.uint16)


def test_patch_bounds_floor_and_clip():
    # x 0.45..0.55 of 640 = columns 288..352, y 0.4..0.6 of 480 = rows 192..288, ends exclusive.
    assert patch_bounds([0.5, 0.5, 0.1, 0.2], 640, 480) == (192, 288, 288, 352)
    assert patch_bounds([0.98, 0.02, 0.1, 0.1], 640, 480) == (0, 33, 595, 640)
    assert patch_bounds([0.5, 0.5, 0.0, 0.1], 640, 480)[2:] == (320, 320)  # zero width: empty
    assert patch_bounds([np.nan, 0.5, 0.1, 0.1], 640, 480) == (0, 0, 0, 0)
    assert patch_bounds([1.5, 0.5, 0.1, 0.1], 640, 480)[2:] == (640, 640)  # off the image: empty
    assert np.allclose(boxes_2d_corners([[0.5, 0.5, 0.1, 0.2]]), [[0.45, 0.4, 0.55, 0.6]])


def test_hand_box_from_valid_keypoints():
    kp = np.array(
        [
            [0.30, 0.40, 0.9],
            [0.35, 0.50, 0.2],
            [0.0, 0.0, 0.8],  # at (0, 0): invalid
            [0.9, 0.9, 0.0],  # confidence 0: invalid
            [0.32, 0.45, 0.5],
            [0.0, 0.44, 0.5],  # x = 0 alone is a valid keypoint
        ]
    )
    assert np.allclose(hand_box_2d(kp), [0.175, 0.45, 0.35, 0.1])
    assert hand_box_2d(kp[[2, 3]]) is None
    assert hand_box_2d(np.full((21, 3), np.nan)) is None


def test_box_in_front_of_a_plane():
    obj = np.array([-50, 50, -850, -750, -1150, -1050.0])
    depth = depth_of(obj, WALL)
    bounds = patch_bounds(project_box_2d(CAM, obj), 640, 480)
    box = patch_box(depth, CAM.separable_rays, bounds)
    # The visible front and top faces span the whole box; voxel centroids sit up to half a leaf inside it and the
    # patch's last row and column are excluded, so the box is within 6 mm of the true one.
    assert np.allclose(box, obj, atol=6.0)
    assert np.all(box[0::2] >= obj[0::2] - 0.5) and np.all(box[1::2] <= obj[1::2] + 0.5)
    # The same from the patch's points through the generic path, and with the plain k-d tree clustering.
    r0, r1, c0, c1 = bounds
    dp = depth[r0:r1, c0:c1]
    pts = CAM.rays[r0:r1, c0:c1][dp > 0] * dp[dp > 0][:, None]
    assert np.array_equal(box_from_points(pts), box)
    assert np.array_equal(box_from_points(pts, labeller=kdtree_labels), box)


def test_background_wins_a_loose_2d_box():
    obj = np.array([-50, 50, -850, -750, -1150, -1050.0])
    depth = depth_of(obj, WALL)
    b2 = project_box_2d(CAM, obj)
    b2[2:] *= 1.3  # the wall around the object now has more points than the object
    box = patch_box(depth, CAM.separable_rays, patch_bounds(b2, 640, 480))
    assert box[4] == pytest.approx(-1600, abs=2) and box[5] == pytest.approx(-1600, abs=2)


def test_table_is_cropped_for_objects_only():
    table_top = np.array([-300, 300, -830, -800, -1500, -900.0])
    obj = np.array([-50, 50, -800, -700, -1250, -1150.0])
    crop = TableCrop(offset_rl=0, offset_h=-810, offset_d=-1300)
    depth = depth_of(obj, table_top, WALL)
    b2 = project_box_2d(CAM, obj)
    b2[2:] *= 1.6
    bounds = patch_bounds(b2, 640, 480)
    # Without the crop the object and the table it stands on are one cluster.
    merged = patch_box(depth, CAM.separable_rays, bounds)
    assert merged[0] < -100 and merged[4] < -1450
    # With it the object is alone; its bottom 10 mm (inside the crop band y <= -790) is cropped too.
    box = patch_box(depth, CAM.separable_rays, bounds, table=crop)
    assert np.allclose(box[[0, 1, 3, 4, 5]], obj[[0, 1, 3, 4, 5]], atol=3.0)
    assert -790 < box[2] < -785


def test_thin_object_loses_to_the_abdomen():
    # The failure the paper reports: a thin tool held diagonally in front of the subject's abdomen fills little of
    # its own 2D box, and the abdomen behind it is the bigger cluster.
    rod = [np.array([x - 6, x + 6, y - 6, y + 6, -1200, -1188.0]) for x, y in zip(np.linspace(-100, 100, 40),
           np.linspace(-700, -500, 40))]  # fmt: skip
    torso = np.array([-175, 175, -950, -300, -1500, -1400.0])
    depth = depth_of(*rod, torso, WALL)
    b2 = project_box_2d(CAM, np.array([-106, 106, -706, -494, -1200, -1188.0]))
    box = patch_box(depth, CAM.separable_rays, patch_bounds(b2, 640, 480))
    assert box[5] == pytest.approx(-1400, abs=2)  # the torso's front, not the rod at z = -1188


def test_no_depth_no_box():
    obj = np.array([-50, 50, -850, -750, -1150, -1050.0])
    bounds = patch_bounds(project_box_2d(CAM, obj), 640, 480)
    assert patch_box(np.zeros((480, 640), np.uint16), CAM.separable_rays, bounds) is None  # the green bottle
    assert patch_box(depth_of(obj), CAM.separable_rays, (10, 10, 5, 50)) is None  # empty patch
    few = np.zeros((480, 640), np.uint16)
    few[100, 100:104] = 1000  # 4 points: below the 5-point minimum
    assert patch_box(few, CAM.separable_rays, (90, 110, 90, 110)) is None
