"""2d_objects, body_pose and hand_pose: parsing into arrays, round trips, errors."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from bimanual_bench.errors import KitFormatError
from bimanual_bench.kit import (
    BODY_25_JOINTS,
    HAND_JOINTS,
    derived_frame_path,
    dump_frame_json,
    objects_2d_frame_to_json,
    parse_body_pose_frame,
    parse_hand_pose_frame,
    parse_objects_2d_frame,
    pose_frame_to_json,
    read_body_pose,
    read_body_pose_frame,
    read_hand_pose,
    read_hand_pose_frame,
    read_objects_2d,
    read_objects_2d_frame,
    write_body_pose,
    write_body_pose_frame,
    write_hand_pose,
    write_objects_2d,
    write_objects_2d_frame,
)

KEY = "subject_4/task_3_k_pouring/take_0"

# The manual's 2d_objects example detection.
CEREALS = {
    "bounding_box": {"h": 0.2283, "w": 0.0769, "x": 0.7089, "y": 0.6918},
    "candidates": [{"certainty": 0.9995, "class_index": 11, "class_name": "cereals", "colour": [0, 255, 111]}],
    "class_count": 16,
    "object_name": "",
}
TWO_CANDIDATES = {
    "bounding_box": {"h": 0.1, "w": 0.2, "x": 0.3, "y": 0.4},
    "candidates": [
        {"certainty": 0.7, "class_index": 7, "class_name": "bottle", "colour": [10, 20, 30]},
        {"certainty": 0.2, "class_index": 9, "class_name": "cup", "colour": [40, 50, 60]},
    ],
    "class_count": 16,
    "object_name": "bottle_1",
}


def keypoint(x, y, confidence, label):
    return {"confidence": confidence, "dominantColor": [12, 34, 56], "label": label, "x": x, "y": y}


def body_person(offset=0.0):
    return {name: keypoint(100.0 + j + offset, 200.0 - j, 0.5 + j / 100, name) for j, name in enumerate(BODY_25_JOINTS)}


def test_joint_names():
    assert len(BODY_25_JOINTS) == 25
    assert BODY_25_JOINTS[:5] == ("Nose", "Neck", "RShoulder", "RElbow", "RWrist")
    assert BODY_25_JOINTS[8] == "MidHip" and BODY_25_JOINTS[24] == "RHeel"
    assert len(HAND_JOINTS) == 42
    assert HAND_JOINTS[0] == "LHand_0" and HAND_JOINTS[20] == "LHand_20" and HAND_JOINTS[21] == "RHand_0"


# --- 2d_objects ------------------------------------------------------------------------------------------------------


def test_parse_2d_manual_example():
    frame = parse_objects_2d_frame([CEREALS, TWO_CANDIDATES])
    assert len(frame) == 2
    assert frame.boxes.tolist() == [[0.7089, 0.6918, 0.0769, 0.2283], [0.3, 0.4, 0.2, 0.1]]
    assert frame.class_count.tolist() == [16, 16]
    assert frame.object_names == ("", "bottle_1")
    assert frame.candidate_offsets.tolist() == [0, 1, 3]
    assert frame.candidate_class_ids.tolist() == [9, 6, 7]  # cereals, bottle, cup by name
    assert frame.candidate_detector_class.tolist() == [11, 7, 9]
    assert frame.candidate_certainties.tolist() == [0.9995, 0.7, 0.2]
    assert frame.candidate_colours.tolist() == [[0, 255, 111], [10, 20, 30], [40, 50, 60]]
    assert frame.candidates(1) == slice(1, 3)


def test_2d_round_trip(tmp_path):
    data = [CEREALS, TWO_CANDIDATES, {**CEREALS, "candidates": []}]
    path = write_objects_2d_frame(tmp_path, KEY, 3, parse_objects_2d_frame(data))
    assert path == derived_frame_path(tmp_path, KEY, "2d_objects", 3)
    assert path.read_text() == json.dumps(data, indent=4, sort_keys=True)
    frame = read_objects_2d_frame(tmp_path, KEY, 3)
    assert objects_2d_frame_to_json(frame) == data
    assert write_objects_2d_frame(tmp_path / "b", KEY, 3, frame).read_bytes() == path.read_bytes()


def test_2d_unknown_class_name():
    bad = copy.deepcopy(TWO_CANDIDATES)
    bad["candidates"][1]["class_name"] = "mug"
    with pytest.raises(KitFormatError, match="detection 0, candidate 1: unknown class_name 'mug'") as info:
        parse_objects_2d_frame([bad], file="f.json", frame=9)
    assert info.value.field == "candidates.class_name" and info.value.frame == 9
    assert "'cereals'" in str(info.value)


def test_2d_missing_and_mistyped_fields():
    bad = copy.deepcopy(CEREALS)
    del bad["bounding_box"]["w"]
    with pytest.raises(KitFormatError, match="missing 'w'") as info:
        parse_objects_2d_frame([bad], file="f.json", frame=1)
    assert info.value.field == "bounding_box.w"
    bad = copy.deepcopy(CEREALS)
    bad["class_count"] = "16"
    with pytest.raises(KitFormatError) as info:
        parse_objects_2d_frame([bad], file="f.json", frame=1)
    assert info.value.field == "class_count"


def test_2d_per_recording(tmp_path):
    frames = [parse_objects_2d_frame([CEREALS]), parse_objects_2d_frame([]), parse_objects_2d_frame([TWO_CANDIDATES])]
    write_objects_2d(tmp_path, KEY, frames)
    back = read_objects_2d(tmp_path, KEY, num_frames=3)
    assert len(back) == 3 and all(a.equals(b) for a, b in zip(frames, back))
    with pytest.raises(KitFormatError, match="beyond the recording's 2 frames"):
        read_objects_2d(tmp_path, KEY, num_frames=2)


# --- body_pose / hand_pose -------------------------------------------------------------------------------------------


def test_parse_body_pose():
    partial = {"Nose": keypoint(1.0, 2.0, 0, "Nose"), "RHeel": keypoint(3.0, 4.0, 0.25, "RHeel")}
    frame = parse_body_pose_frame([body_person(), partial])
    assert frame.points.shape == (2, 25, 3)
    assert frame.points[0, 0].tolist() == [100.0, 200.0, 0.5]
    assert frame.points[0, 24].tolist() == [124.0, 176.0, 0.74]
    assert frame.colours[0, 3].tolist() == [12, 34, 56]
    assert frame.labels[0][1] == "Neck"
    assert frame.present[0].all()
    assert frame.present[1].tolist() == [True] + [False] * 23 + [True]
    assert frame.points[1, 24].tolist() == [3.0, 4.0, 0.25]
    assert math.isnan(frame.points[1, 5, 0])
    assert frame.labels[1][5] is None


def test_body_pose_round_trip(tmp_path):
    data = [body_person(), {"Neck": keypoint(5.5, 6.5, 0.0, 7)}]
    path = write_body_pose_frame(tmp_path, KEY, 0, parse_body_pose_frame(data))
    assert path.read_text() == json.dumps(data, indent=4, sort_keys=True)
    frame = read_body_pose_frame(tmp_path, KEY, 0)
    assert pose_frame_to_json(frame) == data
    assert frame.labels[1][1] == 7
    assert write_body_pose_frame(tmp_path / "b", KEY, 0, frame).read_bytes() == path.read_bytes()


def test_hand_pose_round_trip(tmp_path):
    person = {name: keypoint(j / 50, 1 - j / 50, j / 42, name) for j, name in enumerate(HAND_JOINTS)}
    frames = [parse_hand_pose_frame([person]), parse_hand_pose_frame([])]
    assert frames[0].points.shape == (1, 42, 3)
    assert frames[0].points[0, 21].tolist() == [0.42, 1 - 0.42, 0.5]  # RHand_0
    paths = write_hand_pose(tmp_path, KEY, frames)
    assert [p.name for p in paths] == ["frame_0.json", "frame_1.json"]
    back = read_hand_pose(tmp_path, KEY)
    assert len(back) == 2 and back[0].equals(frames[0]) and back[1].equals(frames[1])
    assert read_hand_pose_frame(tmp_path, KEY, 1).points.shape == (0, 42, 3)
    assert paths[1].read_text() == "[]"


def test_pose_unknown_joint():
    with pytest.raises(KitFormatError, match="unknown joint name 'LHand_21'") as info:
        parse_hand_pose_frame([{"LHand_21": keypoint(0.1, 0.2, 0.3, "x")}], file="h.json", frame=4)
    assert info.value.field == "LHand_21" and info.value.frame == 4
    with pytest.raises(KitFormatError, match="unknown joint name 'Nose'"):
        parse_hand_pose_frame([{"Nose": keypoint(0.1, 0.2, 0.3, "x")}])


def test_pose_missing_and_mistyped_fields():
    kp = keypoint(1.0, 2.0, 0.5, "Neck")
    del kp["confidence"]
    with pytest.raises(KitFormatError, match="missing 'confidence'") as info:
        parse_body_pose_frame([{"Neck": kp}], file="b.json", frame=0)
    assert info.value.field == "Neck.confidence"
    with pytest.raises(KitFormatError) as info:
        parse_body_pose_frame([{"Neck": {**keypoint(1.0, 2.0, 0.5, "Neck"), "x": "1"}}])
    assert info.value.field == "Neck.x"
    with pytest.raises(KitFormatError) as info:
        parse_body_pose_frame([{"Neck": {**keypoint(1.0, 2.0, 0.5, "Neck"), "dominantColor": [1, 2]}}])
    assert info.value.field == "Neck.dominantColor"


def test_pose_per_recording_gap(tmp_path):
    write_body_pose(tmp_path, KEY, [parse_body_pose_frame([body_person()])] * 3)
    derived_frame_path(tmp_path, KEY, "body_pose", 1).unlink()
    with pytest.raises(KitFormatError, match="missing body_pose frame file") as info:
        read_body_pose(tmp_path, KEY)
    assert info.value.frame == 1


def test_pose_writer_checks_joints(tmp_path):
    frame = parse_body_pose_frame([body_person()])
    with pytest.raises(ValueError, match="hand_pose frames need the joints"):
        write_hand_pose(tmp_path, KEY, [frame])


def test_body_pose_file_errors_name_the_file(tmp_path):
    path = derived_frame_path(tmp_path, KEY, "body_pose", 2)
    path.parent.mkdir(parents=True)
    path.write_text(dump_frame_json([body_person()])[:-5])
    with pytest.raises(KitFormatError, match="malformed JSON") as info:
        read_body_pose_frame(tmp_path, KEY, 2)
    assert info.value.file == str(path) and info.value.frame == 2
    assert np.isfinite(parse_body_pose_frame([body_person()]).points).all()
