"""Paths of the four stores, listing recordings and frames, metadata.csv and cam_norm.json."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest

import bimanual_bench.kit.metadata as kit_metadata
from bimanual_bench.errors import KitFormatError
from bimanual_bench.kit import (
    cam_norm_for,
    cam_norm_path,
    default_metadata,
    depth_frame_path,
    derived_frame_path,
    ground_truth_path,
    list_frames,
    list_recordings,
    metadata_path,
    read_cam_norm,
    read_metadata,
    rgb_frame_path,
    write_cam_norm,
    write_metadata,
)

KEY = "subject_1/task_9_w_sawing/take_0"

# The metadata.csv example of the format notes (the ``::`` block of bimanual_bench.kit.metadata's docstring).
METADATA_CSV = textwrap.dedent(kit_metadata.__doc__.split("::\n\n", 1)[1].split("\n\n", 1)[0]) + "\n"


# --- paths -----------------------------------------------------------------------------------------------------------


def test_paths():
    root = Path("/data")
    assert derived_frame_path(root, KEY, "3d_objects", 7) == Path(
        "/data/bimacs_derived_data/subject_1/task_9_w_sawing/take_0/3d_objects/frame_7.json"
    )
    assert derived_frame_path(root, KEY, "hand_pose", 0).name == "frame_0.json"
    assert rgb_frame_path(root, KEY, 250) == Path(
        "/data/bimacs_rgbd_data/subject_1/task_9_w_sawing/take_0/rgb/chunk_2/frame_250.png"
    )
    assert depth_frame_path(root, KEY, 99) == Path(
        "/data/bimacs_rgbd_data/subject_1/task_9_w_sawing/take_0/depth/chunk_0/frame_99.png"
    )
    assert depth_frame_path(root, KEY, 100).parent.name == "chunk_1"
    assert metadata_path(root, KEY) == Path("/data/bimacs_rgbd_data/subject_1/task_9_w_sawing/take_0/rgb/metadata.csv")
    assert metadata_path(root, KEY, "depth").parent.name == "depth"
    assert ground_truth_path(root, KEY) == Path(
        "/data/bimacs_rgbd_data_ground_truth/subject_1/task_9_w_sawing/take_0.json"
    )
    assert cam_norm_path(root) == Path("/data/bimacs_rgbd_data_cam_norm.json")


def test_bad_key_and_modality():
    with pytest.raises(KitFormatError, match="malformed recording key"):
        derived_frame_path("/data", "subject_1/task_10_x/take_0", "3d_objects", 0)
    with pytest.raises(ValueError, match="unknown modality"):
        derived_frame_path("/data", KEY, "objects_3d", 0)


def touch(path: Path, text: str = "[]") -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def test_list_frames_sorts_numerically(tmp_path):
    for n in (10, 2, 0, 1, 100, 9):
        touch(derived_frame_path(tmp_path, KEY, "3d_objects", n))
    touch(derived_frame_path(tmp_path, KEY, "3d_objects", 0).with_name("notes.txt"))
    assert list_frames(tmp_path, KEY, "3d_objects") == [0, 1, 2, 9, 10, 100]


def test_list_frames_refuses_padded_names(tmp_path):
    touch(derived_frame_path(tmp_path, KEY, "3d_objects", 0).with_name("frame_007.json"))
    with pytest.raises(KitFormatError, match="zero-padded"):
        list_frames(tmp_path, KEY, "3d_objects")


def test_list_frames_missing_folder(tmp_path):
    with pytest.raises(KitFormatError, match="missing spatial_relations folder"):
        list_frames(tmp_path, KEY, "spatial_relations")


def test_list_recordings(tmp_path):
    keys = [
        "subject_2/task_1_k_cooking/take_3",
        "subject_1/task_9_w_sawing/take_0",
        "subject_1/task_2_k_cooking_with_bowls/take_1",
        "subject_1/task_2_k_cooking_with_bowls/take_0",
    ]
    for key in keys[:3]:
        touch(derived_frame_path(tmp_path, key, "3d_objects", 0))
    touch(ground_truth_path(tmp_path, keys[3]), "{}")
    touch(tmp_path / "bimacs_derived_data" / "subject_1" / "README.txt")
    (tmp_path / "bimacs_derived_data" / "subject_1" / "not_a_task" / "take_0").mkdir(parents=True)
    assert list_recordings(tmp_path) == [
        "subject_1/task_2_k_cooking_with_bowls/take_0",
        "subject_1/task_2_k_cooking_with_bowls/take_1",
        "subject_1/task_9_w_sawing/take_0",
        "subject_2/task_1_k_cooking/take_3",
    ]
    assert list_recordings(tmp_path, modality="3d_objects") == [
        "subject_1/task_2_k_cooking_with_bowls/take_1",
        "subject_1/task_9_w_sawing/take_0",
        "subject_2/task_1_k_cooking/take_3",
    ]
    assert list_recordings(tmp_path, modality="body_pose") == []
    assert list_recordings(tmp_path / "nowhere") == []


# --- metadata.csv ----------------------------------------------------------------------------------------------------


def test_metadata_read(tmp_path):
    path = tmp_path / "metadata.csv"
    path.write_text(METADATA_CSV)
    md = read_metadata(path)
    assert md == {
        "fps": 30,
        "framesPerChunk": 100,
        "frameCount": 427,
        "frameWidth": 640,
        "frameHeight": 480,
        "extension": ".png",
    }
    assert list(md) == ["fps", "framesPerChunk", "frameCount", "frameWidth", "frameHeight", "extension"]
    assert md == default_metadata(427)


def test_metadata_round_trip(tmp_path):
    path = tmp_path / "metadata.csv"
    path.write_text(METADATA_CSV)
    out = write_metadata(tmp_path / "rgb" / "metadata.csv", read_metadata(path))
    assert out.read_text() == METADATA_CSV
    md = {"fps": 15, "frameCount": 246, "note": "a, quoted value"}
    again = write_metadata(tmp_path / "m2.csv", md)
    assert read_metadata(again) == md


def test_metadata_crlf_and_other_types(tmp_path):
    path = tmp_path / "metadata.csv"
    path.write_bytes(b"name,type,value\r\nfps,unsigned int,15\r\nscale,float,0.5\r\n")
    assert read_metadata(path) == {"fps": 15, "scale": "0.5"}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("fps,unsigned int,30\n", "expected the header"),
        ("", "expected the header"),
        ("name,type,value\nfps,unsigned int\n", "expected 3 columns"),
        ("name,type,value\nfps,unsigned int,thirty\n", "expected an unsigned integer"),
        ("name,type,value\nfps,unsigned int,-3\n", "expected an unsigned integer"),
        ("name,type,value\nfps,unsigned int,30\nfps,unsigned int,15\n", "given twice"),
    ],
)
def test_metadata_errors(tmp_path, text, message):
    path = tmp_path / "metadata.csv"
    path.write_text(text)
    with pytest.raises(KitFormatError, match=message) as info:
        read_metadata(path)
    assert info.value.file == str(path)


def test_metadata_write_refuses_other_values(tmp_path):
    with pytest.raises(ValueError, match="negative"):
        write_metadata(tmp_path / "m.csv", {"fps": -1})
    with pytest.raises(ValueError, match="expected an int or a str"):
        write_metadata(tmp_path / "m.csv", {"scale": 0.5})


# --- cam_norm.json ---------------------------------------------------------------------------------------------------

CAM_NORM = {
    "key_indices": [0, 90, 201, 540],
    "map": {
        "0": {"angle": 18, "offset_rl": 0, "offset_h": -800, "offset_d": -1250},
        "90": {"angle": 19.5, "offset_rl": 55, "offset_h": -805, "offset_d": -1290},
        "201": {"angle": 19, "offset_rl": 60, "offset_h": -810, "offset_d": -1300},
        "540": {"angle": 20, "offset_rl": 65, "offset_h": -815, "offset_d": -1310},
    },
}


def test_cam_norm_lookup():
    # recording 42 = subject 1, task 5, take 2 -> the smallest key greater than 42 is 90
    assert cam_norm_for(CAM_NORM, 42) == {"angle": 19.5, "offset_rl": 55, "offset_h": -805, "offset_d": -1290}
    assert cam_norm_for(CAM_NORM, "subject_1/task_5_k_cereals/take_2") == cam_norm_for(CAM_NORM, 42)
    assert cam_norm_for(CAM_NORM, 0)["angle"] == 19.5  # strictly greater: key 0 is not used by recording 0
    assert cam_norm_for(CAM_NORM, 90)["offset_h"] == -810  # recording 90 (subject 2, task 1, take 0) uses 201
    assert cam_norm_for(CAM_NORM, "subject_3/task_3_k_pouring/take_0") == {  # recording 200
        "angle": 19,
        "offset_rl": 60,
        "offset_h": -810,
        "offset_d": -1300,
    }


def test_cam_norm_none_greater():
    with pytest.raises(KitFormatError, match="no cam-norm key is greater than recording number 540"):
        cam_norm_for(CAM_NORM, 540)


def test_cam_norm_key_without_entry():
    table = {"key_indices": [0, 90], "map": {"0": CAM_NORM["map"]["0"]}}
    with pytest.raises(KitFormatError, match="key 90 .* has no entry"):
        cam_norm_for(table, 5)


def test_cam_norm_round_trip(tmp_path):
    path = write_cam_norm(cam_norm_path(tmp_path), CAM_NORM)
    assert read_cam_norm(path) == CAM_NORM
    assert path.read_text() == json.dumps(CAM_NORM, indent=4, sort_keys=True)


def test_cam_norm_errors(tmp_path):
    path = cam_norm_path(tmp_path)
    bad = json.loads(json.dumps(CAM_NORM))
    del bad["map"]["201"]["offset_d"]
    path.write_text(json.dumps(bad))
    with pytest.raises(KitFormatError, match="missing 'offset_d'") as info:
        read_cam_norm(path)
    assert info.value.field == "map.201.offset_d" and info.value.file == str(path)
    path.write_text('{"key_indices": [0, 90], "map": {"0": {"angle": "19"')
    with pytest.raises(KitFormatError, match="malformed JSON"):
        read_cam_norm(path)
    path.write_text('{"map": {}}')
    with pytest.raises(KitFormatError, match="missing 'key_indices'"):
        read_cam_norm(path)
