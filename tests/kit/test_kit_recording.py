"""Whole recordings: read_recording / write_recording, frame counts, frame rates, labels and the skip mode."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from bimanual_bench import vocab
from bimanual_bench.errors import KitFormatError
from bimanual_bench.kit import (
    default_metadata,
    derived_dir,
    derived_frame_path,
    dump_frame_json,
    ground_truth_path,
    metadata_path,
    objects_frame,
    read_metadata,
    read_recording,
    summarize_skipped,
    write_labels,
    write_metadata,
    write_recording,
)
from bimanual_bench.recording import Recording, SkippedFrame

KEY = "subject_1/task_9_w_sawing/take_0"
NAMES = ("LeftHand_0", "RightHand_1", "saw_2", "woodenwedge_3", "saw_4")
CLASSES = (vocab.LEFT_HAND, vocab.RIGHT_HAND, vocab.OBJECT_ID["saw"], vocab.OBJECT_ID["woodenwedge"], 12)


def make_recording(
    counts=(2, 3, 0, 3, 1), *, key=KEY, fps=15.0, seed=0, labels=None, keyframes=None, metadata=None
) -> Recording:
    """A small recording built by hand: instance k of a frame is NAMES[k] (so names appear in order)."""
    rng = np.random.default_rng(seed)
    counts = np.asarray(counts)
    offsets = np.concatenate(([0], np.cumsum(counts)))
    rows = [k for n in counts for k in range(n)]
    m = len(rows)
    boxes = np.round(rng.normal(0, 300, size=(m, 6)), 3)
    if m > 2:
        boxes[2] = np.nan  # a missing box
    relations = []
    for n in counts:
        bits = rng.integers(0, 1 << len(vocab.RELATIONS), size=(n, n)).astype(np.uint16)
        np.fill_diagonal(bits, 0)
        relations.append(bits.reshape(-1))
    return Recording(
        key=key,
        fps=fps,
        frame_offsets=offsets,
        class_ids=np.array([CLASSES[k] for k in rows], dtype=np.int8),
        instance_ids=np.array(rows, dtype=np.int32),
        instance_names=NAMES[: max(counts)],
        boxes=boxes,
        past_boxes=boxes + 1.5,
        certainties=np.round(rng.random(m), 4),
        detector_class=np.array([vocab.DETECTOR_CLASS_INDEX[CLASSES[k]] for k in rows], dtype=np.int16),
        colours=rng.integers(0, 256, size=(m, 3)).astype(np.uint8),
        relations=np.concatenate(relations),
        labels=labels,
        label_keyframes=keyframes,
        metadata={} if metadata is None else metadata,
    )


def tree_bytes(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


# --- round trips -----------------------------------------------------------------------------------------------------


def test_write_then_read(tmp_path):
    labels = np.array([[0, 0, 9, 9, 9], [-1, -1, 5, 5, 5]], dtype=np.int16)
    rec = make_recording(labels=labels, metadata=default_metadata(5, 15))
    write_recording(tmp_path, rec)
    back = read_recording(tmp_path, KEY)
    assert back.label_keyframes == ((0, 0, 2, 9, 4), (0, None, 2, 5, 4))
    assert np.array_equal(back.labels, labels)
    assert back.fps == 15.0 and back.num_frames == 5
    assert back.counts.tolist() == [2, 3, 0, 3, 1]
    assert back.instance_names == ("LeftHand_0", "RightHand_1", "saw_2")
    assert back.metadata == default_metadata(5, 15)
    assert np.array_equal(back.boxes, rec.boxes, equal_nan=True)
    assert np.isnan(back.boxes[2]).all()
    assert np.array_equal(back.relations, rec.relations)
    assert back.skipped == ()
    rec_with_keyframes = make_recording(labels=labels, keyframes=back.label_keyframes, metadata=rec.metadata)
    assert back.equals(rec_with_keyframes)


def test_read_write_read_is_lossless_and_files_are_byte_identical(tmp_path):
    keyframes = ((0, 0, 1, 9, 3, 9, 4), (0, None, 4))  # two consecutive segments of 9 (saw)
    labels = np.array([[0, 9, 9, 9, 9], [-1] * 5], dtype=np.int16)
    write_recording(
        tmp_path / "a", make_recording(labels=labels, keyframes=keyframes, metadata=default_metadata(5, 15))
    )
    first = read_recording(tmp_path / "a", KEY)
    assert first.label_keyframes == keyframes
    write_recording(tmp_path / "b", first)
    second = read_recording(tmp_path / "b", KEY)
    assert second.equals(first)
    assert tree_bytes(tmp_path / "a") == tree_bytes(tmp_path / "b")
    files = tree_bytes(tmp_path / "b")
    assert f"bimacs_derived_data/{KEY}/3d_objects/frame_4.json" in files
    assert f"bimacs_rgbd_data/{KEY}/depth/metadata.csv" in files
    assert json.loads(files[f"bimacs_rgbd_data_ground_truth/{KEY}.json"]) == {
        "right_hand": [0, 0, 1, 9, 3, 9, 4],
        "left_hand": [0, None, 4],
    }


def test_written_frames_use_the_datasets_layout(tmp_path):
    rec = make_recording()
    write_recording(tmp_path, rec)
    text = derived_frame_path(tmp_path, KEY, "3d_objects", 1).read_text()
    data = json.loads(text)
    assert text == json.dumps(data, indent=4, sort_keys=True)
    assert [d["class_name"] for d in data] == ["LeftHand", "RightHand", "saw"]
    assert [d["class_index"] for d in data] == [0, 0, 14]
    assert [d["instance_name"] for d in data] == ["LeftHand_0", "RightHand_1", "saw_2"]
    assert '"x0": NaN' in text
    assert derived_frame_path(tmp_path, KEY, "3d_objects", 2).read_text() == "[]"
    assert derived_frame_path(tmp_path, KEY, "spatial_relations", 2).read_text() == "[]"


def test_objects_frame_view():
    rec = make_recording()
    frame = objects_frame(rec, 3)
    assert frame.instance_names == ("LeftHand_0", "RightHand_1", "saw_2")
    assert frame.class_ids.tolist() == [14, 15, 12]
    assert len(objects_frame(rec, 2)) == 0


def test_instance_names_in_order_of_first_appearance(tmp_path):
    def inst(name, class_name):
        box = {k: 1.0 for k in ("x0", "x1", "y0", "y1", "z0", "z1")}
        return {
            "bounding_box": box,
            "certainty": 1.0,
            "class_index": 0,
            "class_name": class_name,
            "colour": [0, 0, 0],
            "instance_name": name,
            "past_bounding_box": box,
        }

    frames = [
        [inst("cup_4", "cup")],
        [inst("RightHand_1", "RightHand"), inst("cup_4", "cup")],
        [inst("bowl_2", "bowl")],
    ]
    for t, data in enumerate(frames):
        for modality, content in (("3d_objects", data), ("spatial_relations", [])):
            path = derived_frame_path(tmp_path, KEY, modality, t)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(dump_frame_json(content))
    rec = read_recording(tmp_path, KEY, fps=30)
    assert rec.instance_names == ("cup_4", "RightHand_1", "bowl_2")
    assert rec.instance_ids.tolist() == [0, 1, 0, 2]
    assert rec.class_ids.tolist() == [7, 15, 7, 0]
    assert rec.labels is None and rec.label_keyframes is None and rec.metadata == {}


# --- frame count and frame rate --------------------------------------------------------------------------------------


def test_frame_rate_from_metadata_wins(tmp_path):
    write_recording(tmp_path, make_recording(metadata=default_metadata(5, 15)))
    assert read_recording(tmp_path, KEY, fps=30).fps == 15.0


def test_frame_rate_from_argument(tmp_path):
    write_recording(tmp_path, make_recording())
    assert not metadata_path(tmp_path, KEY).exists()
    rec = read_recording(tmp_path, KEY, fps=30)
    assert rec.fps == 30.0 and rec.num_frames == 5


def test_frame_rate_unknown(tmp_path):
    write_recording(tmp_path, make_recording())
    with pytest.raises(KitFormatError, match="pass fps=") as info:
        read_recording(tmp_path, KEY)
    assert info.value.file == str(metadata_path(tmp_path, KEY))


def test_metadata_without_fps(tmp_path):
    write_recording(tmp_path, make_recording())
    write_metadata(metadata_path(tmp_path, KEY), {"frameCount": 5})
    with pytest.raises(KitFormatError, match="has no 'fps' row"):
        read_recording(tmp_path, KEY)
    assert read_recording(tmp_path, KEY, fps=15).metadata == {"frameCount": 5}


def test_gap_without_metadata_names_the_missing_file(tmp_path):
    write_recording(tmp_path, make_recording())
    missing = derived_frame_path(tmp_path, KEY, "3d_objects", 2)
    missing.unlink()
    for skip in (False, True):
        with pytest.raises(KitFormatError, match="must be frames 0..n-1") as info:
            read_recording(tmp_path, KEY, fps=15, skip_bad_frames=skip)
        assert info.value.file == str(missing) and info.value.frame == 2


def test_frame_count_from_metadata(tmp_path):
    write_recording(tmp_path, make_recording(metadata=default_metadata(5, 15)))
    missing = derived_frame_path(tmp_path, KEY, "3d_objects", 4)
    missing.unlink()  # the last frame: only metadata.csv can tell it is missing
    with pytest.raises(KitFormatError, match="missing 3d_objects frame file") as info:
        read_recording(tmp_path, KEY)
    assert info.value.file == str(missing) and info.value.frame == 4
    rec = read_recording(tmp_path, KEY, skip_bad_frames=True)
    assert rec.num_frames == 5 and rec.counts.tolist() == [2, 3, 0, 3, 0]
    assert rec.skipped == (SkippedFrame(4, str(missing), "missing file: missing 3d_objects frame file"),)


def test_modalities_must_cover_the_same_frames(tmp_path):
    write_recording(tmp_path, make_recording())
    missing = derived_frame_path(tmp_path, KEY, "spatial_relations", 3)
    missing.unlink()
    with pytest.raises(KitFormatError, match="missing spatial_relations frame file") as info:
        read_recording(tmp_path, KEY, fps=15)
    assert info.value.file == str(missing) and info.value.frame == 3
    extra = derived_frame_path(tmp_path, KEY, "spatial_relations", 5)
    extra.write_text("[]")
    with pytest.raises(KitFormatError, match="beyond the recording's 5 frames") as info:
        read_recording(tmp_path, KEY, fps=15, skip_bad_frames=True)
    assert info.value.file == str(extra)


def test_frame_beyond_metadata_frame_count(tmp_path):
    write_recording(tmp_path, make_recording(metadata=default_metadata(5, 15)))
    write_metadata(metadata_path(tmp_path, KEY), default_metadata(4, 15))
    with pytest.raises(KitFormatError, match=r"beyond the recording's 4 frames \(from frameCount 4"):
        read_recording(tmp_path, KEY)


def test_missing_modality_folder(tmp_path):
    write_recording(tmp_path, make_recording())
    for p in derived_dir(tmp_path, KEY, "spatial_relations").iterdir():
        p.unlink()
    derived_dir(tmp_path, KEY, "spatial_relations").rmdir()
    with pytest.raises(KitFormatError, match="missing spatial_relations folder"):
        read_recording(tmp_path, KEY, fps=15)


# --- ground truth ----------------------------------------------------------------------------------------------------


def test_labels_must_match_the_frame_count(tmp_path):
    write_recording(tmp_path, make_recording())
    gt = write_labels(ground_truth_path(tmp_path, KEY), [0, 0, 4], [0, 1, 2, 2, 5])
    with pytest.raises(KitFormatError, match="last key frame is 5") as info:
        read_recording(tmp_path, KEY, fps=15)
    assert info.value.file == str(gt) and info.value.field == "left_hand"


def test_bad_ground_truth_is_never_skipped(tmp_path):
    write_recording(tmp_path, make_recording())
    gt = ground_truth_path(tmp_path, KEY)
    gt.parent.mkdir(parents=True)
    gt.write_text('{"right_hand": [0, 0, 4], "left_hand": [0, 0, 2, 4]}')
    with pytest.raises(KitFormatError, match="even length"):
        read_recording(tmp_path, KEY, fps=15, skip_bad_frames=True)


def test_labels_without_keyframes_are_encoded(tmp_path):
    labels = np.array([[3, 3, 3, 4, 4], [0, 1, 2, 13, 13]], dtype=np.int16)
    write_recording(tmp_path, make_recording(labels=labels))
    assert json.loads(ground_truth_path(tmp_path, KEY).read_text()) == {
        "right_hand": [0, 3, 3, 4, 4],
        "left_hand": [0, 0, 1, 1, 2, 2, 3, 13, 4],
    }
    assert np.array_equal(read_recording(tmp_path, KEY, fps=15).labels, labels)


# --- writer checks ---------------------------------------------------------------------------------------------------


def test_writer_refuses_inconsistent_metadata(tmp_path):
    with pytest.raises(ValueError, match="frameCount 6"):
        write_recording(tmp_path, make_recording(metadata=default_metadata(6, 15)))
    with pytest.raises(ValueError, match="fps 30"):
        write_recording(tmp_path, make_recording(metadata=default_metadata(5, 30)))


def test_writer_refuses_stale_frames(tmp_path):
    write_recording(tmp_path, make_recording(counts=(1, 1, 1, 1, 1, 1)))
    with pytest.raises(ValueError, match="frame_5.json, beyond the recording's 5 frames"):
        write_recording(tmp_path, make_recording())


def test_writer_refuses_keyframes_not_matching_frames(tmp_path):
    with pytest.raises(KitFormatError, match="last key frame is 9"):
        write_recording(tmp_path, make_recording(keyframes=((0, 0, 9), (0, 0, 4))))


def test_metadata_written_to_both_streams(tmp_path):
    write_recording(tmp_path, make_recording(metadata=default_metadata(5, 15)))
    assert read_metadata(metadata_path(tmp_path, KEY, "rgb")) == default_metadata(5, 15)
    assert read_metadata(metadata_path(tmp_path, KEY, "depth")) == default_metadata(5, 15)


# --- skip mode -------------------------------------------------------------------------------------------------------


def break_frames(root):
    obj = lambda t: derived_frame_path(root, KEY, "3d_objects", t)  # noqa: E731
    rel = lambda t: derived_frame_path(root, KEY, "spatial_relations", t)  # noqa: E731
    obj(0).write_text(obj(0).read_text()[:-3])  # truncated
    rel(3).write_text("[{]")  # malformed relations
    data = json.loads(obj(1).read_text())
    data[2]["class_name"] = "Saw"
    obj(1).write_text(dump_frame_json(data))
    entries = [{"object_index": 7, "relation_name": "contact", "subject_index": 0}]
    rel(4).write_text(dump_frame_json(entries))
    return obj, rel


def test_skip_mode_counts_and_reasons(tmp_path):
    write_recording(tmp_path, make_recording(metadata=default_metadata(5, 15)))
    obj, rel = break_frames(tmp_path)
    with pytest.raises(KitFormatError, match="malformed JSON") as info:
        read_recording(tmp_path, KEY)
    assert info.value.file == str(obj(0)) and info.value.frame == 0

    rec = read_recording(tmp_path, KEY, skip_bad_frames=True)
    assert rec.num_frames == 5
    assert rec.counts.tolist() == [0, 0, 0, 0, 0]
    assert len(rec.relations) == 0 and len(rec.boxes) == 0
    assert [s.frame for s in rec.skipped] == [0, 1, 3, 4]
    assert [s.file for s in rec.skipped] == [str(obj(0)), str(obj(1)), str(rel(3)), str(rel(4))]
    reasons = [s.reason for s in rec.skipped]
    assert reasons[0].startswith("malformed JSON: ")
    assert reasons[1].startswith("unknown class_name: instance 2: unknown class_name 'Saw'")
    assert reasons[2].startswith("malformed JSON: ")
    assert reasons[3].startswith("relation index out of range: ")
    assert summarize_skipped(rec.skipped) == (
        "skipped 4 frames: 2 malformed JSON, 1 relation index out of range, 1 unknown class_name"
    )


def test_skip_mode_keeps_good_frames(tmp_path):
    original = make_recording(metadata=default_metadata(5, 15))
    write_recording(tmp_path, original)
    obj = derived_frame_path(tmp_path, KEY, "3d_objects", 1)
    obj.write_text("[")
    rec = read_recording(tmp_path, KEY, skip_bad_frames=True)
    assert rec.counts.tolist() == [2, 0, 0, 3, 1]
    for t in (0, 3, 4):
        assert np.array_equal(rec.frame_relations(t), original.frame_relations(t))
        assert np.array_equal(rec.boxes[rec.frame_slice(t)], original.boxes[original.frame_slice(t)], equal_nan=True)
    assert summarize_skipped(rec.skipped) == "skipped 1 frame: 1 malformed JSON"


def test_summarize_skipped_examples():
    skipped = [
        SkippedFrame(0, "a", "malformed JSON: x"),
        SkippedFrame(4, "b", "unknown class_name: y"),
        SkippedFrame(9, "c", "malformed JSON: z"),
    ]
    assert summarize_skipped(skipped) == "skipped 3 frames: 2 malformed JSON, 1 unknown class_name"
    assert summarize_skipped([]) == "skipped 0 frames"


def test_bad_key(tmp_path):
    with pytest.raises(KitFormatError, match="malformed recording key"):
        read_recording(tmp_path, "subject_1/take_0")


def test_nan_certainty_and_boxes_round_trip(tmp_path):
    rec = make_recording(counts=(1, 1))
    certainties = rec.certainties.copy()
    certainties[0] = math.nan
    rec = Recording(**{**rec.__dict__, "certainties": certainties})
    write_recording(tmp_path / "a", rec)
    back = read_recording(tmp_path / "a", KEY, fps=15)
    assert math.isnan(back.certainties[0])
    write_recording(tmp_path / "b", back)
    assert tree_bytes(tmp_path / "a") == tree_bytes(tmp_path / "b")
