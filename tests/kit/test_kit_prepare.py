"""``bimanual-bench prepare``: the anomaly report on the hand-made fixtures (each planted anomaly, exactly), loading
from the prepared cache, partial trees, inferred frame rates, a changed tree, and the fixed-labels dataset id."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil

import numpy as np
import pytest
from builders import FIXTURES as FIXTURE_DIR
from builders import Spy, make_recording

from bimanual_bench import cache, kit
from bimanual_bench.cli import main
from bimanual_bench.data import FIXED_LABELS_DATASET, DatasetError, load_dataset, prepare, prepare_dataset
from bimanual_bench.errors import KitFormatError
from bimanual_bench.kit.labels import KNOWN_LABEL_FIXES, decode_labels
from bimanual_bench.kit.prepare import PrepareReport, infer_fps, tree_fingerprint

FIXTURES = FIXTURE_DIR / "kit_tree"

CLEAN = "subject_2/task_5_k_cereals/take_0"
FPS15 = "subject_1/task_9_w_sawing/take_0"
NULL = "subject_2/task_1_k_cooking/take_1"
NO_LEFT = "subject_3/task_1_k_cooking/take_0"
DUP = "subject_3/task_1_k_cooking/take_1"
NAN = "subject_4/task_5_k_cereals/take_0"
UNKNOWN = "subject_4/task_5_k_cereals/take_1"
MISMATCH = "subject_5/task_5_k_cereals/take_0"
GT_ONLY = "subject_5/task_5_k_cereals/take_1"
NO_META = "subject_6/task_5_k_cereals/take_0"

EXPECTED_ANOMALIES = {
    "missing_hand": {NO_LEFT: [[1, "left_hand"]]},
    "duplicate_hands": {DUP: [[2, "right_hand", 2]]},
    "nan_boxes": {NAN: [0]},
    "unknown_class": {UNKNOWN: [[1, "teapot"]]},
    "null_labels": {NULL: {"right_hand": 2}},
    "count_mismatch": {
        MISMATCH: {"3d_objects": 3, "spatial_relations": 3, "labels right_hand": 4, "labels left_hand": 4}
    },
    "missing": {
        MISMATCH: ["metadata.csv"],
        GT_ONLY: ["3d_objects", "spatial_relations", "metadata.csv"],
        NO_META: ["metadata.csv"],
    },
    "fps_15": {FPS15: "metadata.csv"},
    "fps_inferred": {NO_META: 30.0},
    "excluded": {
        MISMATCH: ["frame counts disagree: 3d_objects 3, spatial_relations 3, labels right_hand 4, labels left_hand 4"],
        GT_ONLY: ["no 3d_objects", "no spatial_relations"],
    },
}


@pytest.fixture
def tree(tmp_path, monkeypatch):
    """A copy of the fixtures (their mtimes are the copy's) and a cache folder of the test's own."""
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "cache"))
    root = tmp_path / "kit"
    shutil.copytree(FIXTURES, root)
    return root


def test_prepare_reports_each_planted_anomaly_exactly(tree):
    report, dataset = prepare(tree, progress=False)
    assert report.anomalies() == EXPECTED_ANOMALIES
    assert sorted(report.included) == sorted([CLEAN, FPS15, NULL, NO_LEFT, DUP, NAN, UNKNOWN, NO_META])
    assert dataset.id == "bimacs-v1" and sorted(dataset.keys) == sorted(report.included)
    assert dataset[FPS15].fps == 15.0 and dataset[NO_META].fps == 30.0 and dataset[CLEAN].fps == 30.0
    # the unknown class name's frame is read as empty; the null frames stay unlabelled (skipped, as in the paper)
    assert dataset[UNKNOWN].counts.tolist() == [3, 0, 3]
    assert dataset[NULL].labels.tolist() == [[0, -1, -1], [0, 0, 0]]
    assert np.isnan(dataset[NAN].boxes[2, 0]) and not np.isnan(dataset[NAN].past_boxes).any()
    text = report.text()
    for needle in (
        "recordings found: 10; usable (3d_objects + spatial_relations + ground truth): 8",
        "recordings absent: 530 of 540",
        "without 3d_objects (1): subject_5/task_5_k_cereals/take_1",
        f"{NO_LEFT}: 1 frame(s): 1 (left_hand)",
        f"{DUP}: 1 frame(s): 2 (right_hand ×2)",
        f"{NAN}: 1 frame(s): 0",
        f"{UNKNOWN}: 1 frame(s): 1 (teapot)",
        f"{NULL}: right_hand 2 frame(s)",
        f"{FPS15}: from metadata.csv",
        f"{NO_META}: 30 fps",
        "frame-count mismatches (left out)",
        f"{GT_ONLY}: no 3d_objects; no spatial_relations",
    ):
        assert needle in text, needle


def test_load_from_the_prepared_cache(tree, monkeypatch):
    _, prepared = prepare(tree, progress=False)
    spy = Spy(kit.read_dataset)
    monkeypatch.setattr(kit, "read_dataset", spy)
    with (
        pytest.warns(UserWarning, match="2 recording.*left out of bimacs-v1"),
        pytest.warns(UserWarning, match="1 recording.*have no metadata.csv.*inferred"),
    ):
        dataset = load_dataset("bimacs-v1", root=tree, progress=False)
    assert spy.calls == 0, "load_dataset parsed the tree again instead of reading the prepared cache"
    assert dataset.content_hash == prepared.content_hash and dataset.source == prepared.source
    assert all(a.equals(b) for a, b in zip(dataset, prepared))
    # prepare again: up to date, nothing parsed, the stored report comes back
    report, again = prepare(tree, progress=False)
    assert spy.calls == 0 and again.content_hash == prepared.content_hash
    assert report.anomalies() == EXPECTED_ANOMALIES


@pytest.mark.parametrize("change", ["rewritten file", "added recording", "removed file"])
def test_a_changed_tree_is_read_again(tree, change):
    _, first = prepare(tree, progress=False)
    before = tree_fingerprint(tree)
    if change == "rewritten file":
        gt = kit.ground_truth_path(tree, CLEAN)
        gt.write_text('{"right_hand": [0, 3, 2], "left_hand": [0, 0, 2]}')
        os.utime(gt, ns=(1, 1))  # even with an old mtime: the size changed
    elif change == "added recording":
        src = tree / kit.DERIVED_DIR / CLEAN
        shutil.copytree(src, tree / kit.DERIVED_DIR / "subject_6/task_5_k_cereals/take_1")
        shutil.copy(
            kit.ground_truth_path(tree, CLEAN), kit.ground_truth_path(tree, "subject_6/task_5_k_cereals/take_1")
        )
    else:
        kit.derived_frame_path(tree, NO_META, "spatial_relations", 2).unlink()
    assert tree_fingerprint(tree) != before
    with pytest.warns(UserWarning, match="changed since it was prepared"):
        report, second = prepare(tree, progress=False)
    assert second.content_hash != first.content_hash
    if change == "rewritten file":
        assert second[CLEAN].labels[0].tolist() == [3, 3, 3]
    elif change == "added recording":
        assert "subject_6/task_5_k_cereals/take_1" in second
    else:
        assert NO_META not in second and "3d_objects 3, spatial_relations 2" in report.text()


def test_partial_tree_of_some_modalities_and_recordings(tree):
    shutil.rmtree(tree / kit.RGBD_DIR)  # the RGB-D store (and every metadata.csv) not downloaded
    shutil.rmtree(tree / kit.DERIVED_DIR / "subject_4")
    report, dataset = prepare(tree, progress=False)
    assert report.stores == {kit.DERIVED_DIR: True, kit.GROUND_TRUTH_DIR: True, kit.RGBD_DIR: False}
    assert NAN not in dataset and UNKNOWN not in dataset and CLEAN in dataset
    assert report.excluded[NAN] == ["no 3d_objects", "no spatial_relations"]
    # FPS15 lost its metadata.csv: inferred from its frame count against its task's (no reference: assumed 15)
    assert report.anomalies()["fps_15"] == {FPS15: "assumed"}
    assert dataset[FPS15].fps == 15.0 and dataset[NO_LEFT].fps == 30.0
    text = report.text()
    assert "stores absent: bimacs_rgbd_data" in text and "without metadata.csv (10)" in text
    assert any("have no metadata.csv" in w for w in report.warnings())


def test_only_ground_truth_or_nothing_is_a_clear_error(tree, tmp_path):
    shutil.rmtree(tree / kit.DERIVED_DIR)
    with pytest.raises(KitFormatError, match="none of the 10 recordings under this root is usable.*no 3d_objects"):
        prepare(tree, progress=False)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(KitFormatError, match="no recordings under this dataset root"):
        prepare(empty, progress=False)
    with pytest.raises(DatasetError, match="is not a folder"):
        prepare(tmp_path / "nowhere", progress=False)


def test_infer_fps_on_the_simulated_frame_counts():
    """Subject 1's two rates are told apart from frame counts alone on the mini simulated dataset's recordings."""
    from bimanual_bench.kit.prepare import RecordingReport, _Scan
    from bimanual_bench.registry import get_sim_spec
    from bimanual_bench.sim import recording_fps
    from bimanual_bench.sim.generate import generate_script

    ds = get_sim_spec("bimacs-sim-mini-v1").sim
    scans = []
    for key in ds.keys:
        frames = generate_script(key, seed=ds.seed).num_frames
        scans.append(_Scan(RecordingReport(key=key, frames=frames)))
    infer_fps(scans)
    assert all(s.report.fps_source == "inferred" for s in scans)
    assert [s.report.fps for s in scans] == [float(recording_fps(s.report.key)) for s in scans]


KEY_FIX = "subject_1/task_9_w_sawing/take_2"


def test_fixed_labels_are_a_separate_dataset_id(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "cache"))
    fix = list(KNOWN_LABEL_FIXES[(KEY_FIX, "right_hand")])
    raw = list(fix)
    raw[7] = None  # the segment [42, 97) of action 9 (saw) published as null
    n = fix[-1] + 1
    frames = [["RightHand_0", "LeftHand_1", "saw_2"]] * n
    rels = [{(0, 2): ["contact"], (2, 0): ["contact"]}] * n
    labels = np.stack([decode_labels(raw, n), decode_labels([0, 0, n - 1], n)])
    rec = make_recording(frames, rels, key=KEY_FIX, fps=15.0, labels=labels)
    rec = dataclasses.replace(rec, label_keyframes=(tuple(raw), (0, 0, n - 1)), metadata=kit.default_metadata(n, 15))
    root = tmp_path / "kit"
    kit.write_recording(root, rec)

    paper = load_dataset("bimacs-v1", root=root, progress=False)
    fixed = load_dataset(FIXED_LABELS_DATASET, root=root, progress=False)
    assert paper.id == "bimacs-v1" and fixed.id == "bimacs-v1-fixed-labels"
    assert (paper[KEY_FIX].labels[0, 42:97] == -1).all() and (paper[KEY_FIX].labels[0] == -1).sum() == 55
    assert (fixed[KEY_FIX].labels[0, 42:97] == 9).all() and (fixed[KEY_FIX].labels >= 0).all()
    assert list(fixed[KEY_FIX].label_keyframes[0]) == fix
    assert fixed.content_hash != paper.content_hash and fixed.source != paper.source
    _, report = prepare_dataset(FIXED_LABELS_DATASET, root, progress=False)
    assert report.anomalies()["fixed_labels"] == {KEY_FIX: ["right_hand"]}
    assert "null_labels" not in report.anomalies()
    _, report = prepare_dataset("bimacs-v1", root, progress=False)
    assert report.anomalies()["null_labels"] == {KEY_FIX: {"right_hand": 55}}
    # the strict reader applies the same fix when asked
    strict = kit.read_dataset(root, progress=False, fixed_labels=True)
    assert strict[0].labels.tolist() == fixed[KEY_FIX].labels.tolist()


def test_prepare_command_line(tree, capsys):
    assert main(["prepare", "--root", str(tree), "--quiet", "--json", str(tree.parent / "report.json")]) == 0
    out = capsys.readouterr().out
    assert "bimacs-v1: 8 recordings" in out and f"{NO_LEFT}: 1 frame(s): 1 (left_hand)" in out
    assert "reproduce --dataset bimacs-v1 --root" in out and "--preset paper" in out
    data = json.loads((tree.parent / "report.json").read_text())
    assert PrepareReport.from_dict(data).anomalies() == EXPECTED_ANOMALIES
    assert main(["prepare", "--root", str(tree), "--quiet", "--fixed-labels"]) == 0
    assert "bimacs-v1-fixed-labels: 8 recordings" in capsys.readouterr().out


@pytest.mark.skipif(not hasattr(os, "mkfifo") or not os.path.exists("/dev/zero"), reason="needs POSIX special files")
def test_prepare_reports_frames_that_are_not_regular_files(tree, capsys):
    frames = {
        "fifo": kit.derived_frame_path(tree, CLEAN, "3d_objects", 1),
        "loop": kit.derived_frame_path(tree, CLEAN, "spatial_relations", 2),
        "dev_zero": kit.derived_frame_path(tree, FPS15, "3d_objects", 0),
    }
    for kind, path in frames.items():
        path.unlink()
        if kind == "fifo":
            os.mkfifo(path)
        else:
            os.symlink("/dev/zero" if kind == "dev_zero" else path, path)
    assert main(["prepare", "--root", str(tree), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "other bad frame files (frame read as empty): 2 recording(s)" in out
    assert f"{CLEAN}: 2 frame(s): 1 (not a regular file: 3d_objects frame file frame_1.json is a FIFO" in out
    assert "2 (not a regular file: spatial_relations frame file frame_2.json is a symbolic link loop" in out
    assert f"{FPS15}: 1 frame(s): 0 (not a regular file: 3d_objects frame file frame_0.json is a character" in out


def test_prepare_reports_infinite_boxes_like_nan(tree, capsys):
    """±inf is as unusable a box coordinate as NaN (the fixtures' NaN is in NAN; here frames of CLEAN get ±inf)."""
    for n, field, value in ((1, "bounding_box", float("inf")), (2, "past_bounding_box", -float("inf"))):
        path = kit.derived_frame_path(tree, CLEAN, "3d_objects", n)
        objects = json.loads(path.read_text())
        objects[1][field]["x1"] = value
        kit.write_frame_json(path, objects)
        assert ("Infinity" if value > 0 else "-Infinity") in path.read_text()
    report, _ = prepare(tree, progress=False)
    anomalies = report.anomalies()
    assert anomalies["nan_boxes"] == {NAN: [0], CLEAN: [1]}
    assert anomalies["nan_past_boxes"] == {CLEAN: [2]}
    text = report.text()
    assert "frames with non-finite boxes (NaN or ±inf): 2 recording(s)" in text
    assert f"    {CLEAN}: 1 frame(s): 1\n    {NAN}: 1 frame(s): 0\n" in text
    assert f"frames with non-finite past boxes (NaN or ±inf): 1 recording(s)\n    {CLEAN}: 1 frame(s): 2" in text
