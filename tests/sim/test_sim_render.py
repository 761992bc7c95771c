"""Rendering simulated recordings (RGB-D, stage-1 stand-ins, true boxes) and stage 2 checked against them."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from bimanual_bench import kit, vocab
from bimanual_bench.cli import main
from bimanual_bench.kit.jsonfiles import load_json
from bimanual_bench.kit.objects import parse_objects_frame
from bimanual_bench.perception.camera import read_depth_png
from bimanual_bench.perception.cloud import TableCrop
from bimanual_bench.perception.inputs import open_recording
from bimanual_bench.sim import generate_recording
from bimanual_bench.sim import render as render_mod
from bimanual_bench.sim.noise import CONFUSABLE
from bimanual_bench.sim.render import (
    CLEAN,
    Renderer,
    RenderParams,
    render_recording,
    sim_scene,
    table_box,
    true_objects_path,
)
from bimanual_bench.sim.render_check import (
    IOU_GATE,
    RELATION_GATE,
    box_gaps,
    default_keys,
    format_report,
    iou_3d,
    outside_box,
    reference_boxes,
    run_check,
)

KEY = "subject_2/task_3_k_pouring/take_0"  # a bottle and a cup
SEED = 1


def test_scene_matches_the_simulator():
    scene = sim_scene(KEY, seed=SEED)
    assert scene.traj.labels[:2] == ("RightHand", "LeftHand")
    assert {"bottle", "cup"} <= set(scene.class_names)
    rec = generate_recording("bimacs-sim-v1", KEY, seed=SEED)
    assert scene.num_frames == rec.num_frames and scene.fps == rec.fps


def test_clean_depth_is_the_true_geometry():
    scene = sim_scene(KEY, seed=SEED, params=CLEAN)
    r = Renderer(scene, CLEAN)
    t = scene.num_frames // 2
    f = r.render(t)
    cam = scene.camera
    for e in range(len(scene.class_names)):
        vs, us = np.nonzero(f.ids == e)
        if len(vs) < 50:
            continue
        pts = cam.backproject_pixels(us, vs, f.clean_depth[vs, us])
        box = scene.true_boxes(t)[e]
        assert (pts >= box[0::2] - 0.01).all() and (pts <= box[1::2] + 0.01).all(), scene.class_names[e]
    assert np.array_equal(f.depth, np.rint(f.clean_depth).astype(np.uint16) * (f.clean_depth >= 400))


def test_green_bottle_has_no_depth_and_sensor_holes():
    params = replace(RenderParams(), green_bottle_prob=1.0)
    scene = sim_scene(KEY, seed=SEED, params=params)
    assert scene.green_bottle
    f = Renderer(scene, params).render(scene.num_frames // 2)
    bottle = scene.class_names.index("bottle")
    on_bottle = f.ids == bottle
    assert on_bottle.sum() > 200 and (f.depth[on_bottle] == 0).all()
    cup = f.ids == scene.class_names.index("cup")
    assert (f.depth[cup] > 0).mean() > 0.9
    holes = (f.depth == 0) & (f.ids != bottle)
    assert 0.002 < holes.mean() < 0.1  # drop-outs and edge shadows, but mostly valid


def test_render_speed():
    scene = sim_scene(KEY, seed=SEED)
    r = Renderer(scene)
    r.render(0)
    times = []
    for t in range(5):
        start = time.perf_counter()
        r.render(100 + t)
        times.append(time.perf_counter() - start)
    assert np.median(times) < 0.2  # typically ~50 ms on a shared core; generous for loaded machines


def test_written_layout_reads_back(tmp_path):
    scene = sim_scene(KEY, seed=SEED)
    frames = range(150, 156)
    path = render_recording(tmp_path, KEY, seed=SEED, frames=frames, scene=scene)
    assert path == tmp_path / "bimacs_rgbd_data" / KEY
    inputs = open_recording(path)  # checks metadata, every depth frame, 2d_objects and hand_pose counts
    assert inputs.num_frames == 6 and inputs.camera.tilt_deg == scene.cam_entry["angle"]
    r = Renderer(scene)
    for n, t in enumerate(frames):
        assert np.array_equal(read_depth_png(inputs.depth_path(n)), r.render(t).depth)
        assert inputs.read_rgb(n).shape == (480, 640, 3)
        true = parse_objects_frame(load_json(true_objects_path(tmp_path, KEY, n)))
        labels = list(scene.traj.labels)
        idx = [labels.index(name) for name in true.instance_names]
        np.testing.assert_allclose(true.boxes, scene.true_boxes(t)[idx], atol=0.006)
        assert set(true.instance_names) >= {"RightHand", "LeftHand"}
        det = inputs.objects_2d[n]
        scene_ids = {vocab.OBJECT_ID[c] for c in scene.class_names}
        assert len(det) >= 1 and {int(det.candidate_class_ids[det.candidates(i)][0]) for i in range(len(det))} <= (
            scene_ids | {vocab.OBJECT_ID[a] for c in scene.class_names[2:] for a in CONFUSABLE.get(c, ())}
        )
        assert inputs.hand_pose[n].present.any()
    assert kit.cam_norm_path(tmp_path).is_file()


@pytest.mark.parametrize("key", ["subject_5/task_4_k_wiping/take_0", "subject_4/task_3_k_pouring/take_0"])
def test_table_lies_inside_the_crop_box(key):
    # A table drawn wider than the crop box merges with the objects standing on the strips the crop leaves.
    scene = sim_scene(key, seed=SEED)
    crop = TableCrop.from_cam_norm(scene.cam_entry)
    table = table_box(scene)
    assert (table[0::2] >= crop.lower).all() and (table[1::2] <= crop.upper).all()
    assert table[3] == scene.body.table_y and table[1] - table[0] > 600
    f = Renderer(scene).render(scene.num_frames // 2)
    vs, us = np.nonzero((f.ids == -2) & (f.depth > 0))  # the table's pixels, noisy depth
    assert len(vs) > 20_000
    pts = scene.camera.backproject_pixels(us, vs, f.depth[vs, us])
    assert crop.inside(pts).all()


def test_outside_box():
    lo, hi = np.array([-350.0, -830.0, -1650.0]), np.array([350.0, -790.0, -950.0])
    boxes = np.array(
        [
            [0, 100, -800, -778, -1300, -1200],  # standing on the table: loses its bottom 10 mm
            [300, 400, -800, -778, -1300, -1200],  # over the crop's side: the part beyond keeps its full height
            [0, 10, -820, -800, -1300, -1200],  # inside: nothing left
            [0, 10, 0, 10, 0, 10],  # elsewhere: unchanged
            [-400, 400, -800, -700, -1300, -1200],  # across the whole crop: unchanged
        ],
        dtype=float,
    )
    out = outside_box(boxes, lo, hi)
    np.testing.assert_array_equal(out[0], [0, 100, -790, -778, -1300, -1200])
    np.testing.assert_array_equal(out[1], boxes[1])
    assert np.isnan(out[2]).all()
    np.testing.assert_array_equal(out[3:], boxes[3:])


def test_reference_boxes_drop_what_the_crop_removes():
    scene = sim_scene(KEY, seed=SEED)
    crop = TableCrop.from_cam_norm(scene.cam_entry)
    true = scene.true_boxes(0)  # at rest: the objects stand on the table
    ref = reference_boxes(scene, true)
    np.testing.assert_array_equal(ref[:2], true[:2])  # hands use the uncropped cloud
    obj, got = true[2:], ref[2:]
    on_table = np.abs(obj[:, 2] - scene.body.table_y) < 1e-6
    within = (obj[:, 0] >= crop.lower[0]) & (obj[:, 1] <= crop.upper[0])
    within &= (obj[:, 4] >= crop.lower[2]) & (obj[:, 5] <= crop.upper[2])
    assert (on_table & within).any()
    for e in np.flatnonzero(on_table & within):  # the bottom 10 mm inside the crop box go
        np.testing.assert_array_equal(got[e], [*obj[e, :2], crop.upper[1], *obj[e, 3:]])
    for e in np.flatnonzero(~within):  # a part beyond the crop box's sides keeps the full height
        np.testing.assert_array_equal(got[e], obj[e])


def test_box_gaps():
    b = np.array([[0, 10, 0, 10, 0, 10], [13, 20, 0, 10, 14, 20], [5, 6, 5, 6, 5, 6.0]])
    g = box_gaps(b)
    assert g[0, 1] == pytest.approx(5.0) and g[0, 2] == 0.0 and g[1, 0] == g[0, 1] and np.isinf(g[0, 0])


def test_iou():
    a = np.array([0, 10, 0, 10, 0, 10.0])
    assert iou_3d(a, a) == pytest.approx(1.0)
    assert iou_3d(a, a + np.array([5, 5, 0, 0, 0, 0])) == pytest.approx(1 / 3)
    assert iou_3d(a, a + 20) == 0.0


def test_cli_rgbd(tmp_path, monkeypatch, capsys):
    real = render_mod.render_recording
    monkeypatch.setattr(render_mod, "render_recording", lambda root, key, **kw: real(root, key, frames=range(3), **kw))
    out = tmp_path / "sim"
    argv = ["sim", "generate", "--out", str(out), "--quiet", "--processes", "1", "--rgbd", "--recordings", KEY]
    assert main(argv) == 0
    assert "rendered 1 recordings" in capsys.readouterr().out
    assert len(kit.list_frames(out, KEY, "3d_objects")) > 3  # the derived tree as without --rgbd
    assert open_recording(out / "bimacs_rgbd_data" / KEY).num_frames == 3
    assert true_objects_path(out, KEY, 2).is_file()
    assert main(["sim", "generate", "--out", str(tmp_path / "x"), "--recordings", KEY]) == 1
    assert "needs --rgbd" in capsys.readouterr().err


@pytest.fixture(scope="module")
def report():
    return run_check(default_keys(1), frames=12, seed=SEED)


def test_check_relations_agree(report):
    assert report["frames"] == 9 * 12
    assert report["relation_agreement"] >= 0.9


def test_check_shows_the_papers_failures(report):
    rows = report["classes"]
    if "bottle (green)" in rows:
        assert rows["bottle (green)"]["found"] < 0.3  # no depth, so (almost) never a 3D box
    if "bottle (clear)" in rows:
        assert rows["bottle (clear)"]["found"] > 0.8
    for thin in ("hammer", "saw"):
        assert rows[thin]["iou"] < 0.6


def test_check_isolated_objects(report):
    # Stage 2 boxes an object that nothing touches close to its reference (noise and the 2D box are all it has).
    assert report["alone_share"] > 0.3
    assert report["iou_gated_alone"] >= 0.7
    for lab in ("bowl", "cup", "bottle (clear)", "whisk", "woodenwedge"):
        assert report["classes"][lab]["iou_alone"] >= 0.7, lab


def test_check_reports_the_all_objects_median_without_gating_it(report):
    """The gate is on objects alone (``iou_gated_alone``, tested above) and the relations; the median over all gated
    classes' objects, touching ones included (clustered with what touches them, as stage 2 is specified), is a
    reported figure, printed by the check."""
    assert 0.0 < report["iou_gated"] < 1.0 and 0.0 < report["iou_gated_contact"] < report["iou_gated_alone"]
    assert report["passed"] is (report["iou_gated_alone"] >= IOU_GATE and report["relation_agreement"] >= RELATION_GATE)
    assert report["passed"]
    text = format_report(report)
    assert f"all of those objects: {report['iou_gated']:.3f} (reported, not gated" in text
    assert f"with nothing within 25 mm ({100 * report['alone_share']:.1f} % of the frames; misses count 0): " in text
    assert f"{report['iou_gated_alone']:.3f} (gate >= 0.7)" in text and "passed: yes" in text
