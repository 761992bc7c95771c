"""Per-frame derived files: 3d_objects and spatial_relations (parsing, errors, exact layout)."""

from __future__ import annotations

import copy
import json
import math
import os

import numpy as np
import pytest

from bimanual_bench import vocab
from bimanual_bench.errors import KitFormatError
from bimanual_bench.kit import (
    derived_frame_path,
    dump_frame_json,
    jsonfiles,
    objects_frame_to_json,
    parse_objects_frame,
    read_objects_frame,
    read_relations_frame,
    write_objects_frame,
    write_relations_frame,
)
from bimanual_bench.kit.jsonfiles import MAX_JSON_BYTES, error_kind

KEY = "subject_2/task_5_k_cereals/take_3"

# The manual's 3d_objects example instance.
BANANA = {
    "bounding_box": {"x0": -78.31, "x1": 36.16, "y0": -789.95, "y1": -749.13, "z0": -1120.77, "z1": -976.83},
    "certainty": 0.9998,
    "class_index": 10,
    "class_name": "banana",
    "colour": [0, 255, 31],
    "instance_name": "banana_2",
    "past_bounding_box": {"x0": -78.35, "x1": 36.51, "y0": -789.95, "y1": -749.79, "z0": -1120.77, "z1": -976.98},
}


def instance(class_name, class_index, name, x0=0.0, certainty=0.5):
    box = {"x0": x0, "x1": x0 + 10.0, "y0": -5.0, "y1": 5.0, "z0": -1010.0, "z1": -990.0}
    return {
        "bounding_box": box,
        "certainty": certainty,
        "class_index": class_index,
        "class_name": class_name,
        "colour": [1, 2, 3],
        "instance_name": name,
        "past_bounding_box": dict(box),
    }


def write_raw(tmp_path, modality, n, text):
    path = derived_frame_path(tmp_path, KEY, modality, n)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


# --- parsing ---------------------------------------------------------------------------------------------------------


def test_parse_manual_example():
    frame = parse_objects_frame([BANANA])
    assert len(frame) == 1
    assert frame.class_ids.tolist() == [vocab.OBJECT_ID["banana"]] == [8]
    assert frame.detector_class.tolist() == [10]
    assert frame.instance_names == ("banana_2",)
    assert frame.boxes.tolist() == [[-78.31, 36.16, -789.95, -749.13, -1120.77, -976.83]]
    assert frame.past_boxes.tolist() == [[-78.35, 36.51, -789.95, -749.79, -1120.77, -976.98]]
    assert frame.certainties.tolist() == [0.9998]
    assert frame.colours.tolist() == [[0, 255, 31]]
    assert frame.colours.dtype == np.uint8 and frame.class_ids.dtype == np.int8


def test_class_is_mapped_by_name_not_index():
    frame = parse_objects_frame(
        [
            instance("LeftHand", 0, "LeftHand_0", certainty=1),
            instance("RightHand", 0, "RightHand_1", certainty=1),
            instance("saw", 14, "saw_3"),
            instance("harddrive", 15, "harddrive_4"),
            instance("cup", 9, "bottle_5"),  # instance_name may disagree with the current class
        ]
    )
    assert frame.class_ids.tolist() == [14, 15, 12, 13, 7]
    assert frame.detector_class.tolist() == [0, 0, 14, 15, 9]
    assert frame.certainties.tolist() == [1.0, 1.0, 0.5, 0.5, 0.5]
    assert frame.instance_names[-1] == "bottle_5"


def test_empty_frame():
    frame = parse_objects_frame([])
    assert len(frame) == 0 and frame.boxes.shape == (0, 6) and frame.colours.shape == (0, 3)


def test_nan_boxes(tmp_path):
    text = dump_frame_json([BANANA]).replace("-78.31", "NaN").replace("-749.79", "NaN")
    path = write_raw(tmp_path, "3d_objects", 0, text)
    frame = read_objects_frame(tmp_path, KEY, 0)
    assert math.isnan(frame.boxes[0, 0]) and math.isnan(frame.past_boxes[0, 3])
    assert frame.boxes[0, 1] == 36.16
    write_objects_frame(tmp_path, KEY, 0, frame)
    assert path.read_text() == text
    again = read_objects_frame(tmp_path, KEY, 0)
    assert again.equals(frame)


def test_null_box_coordinate_reads_as_nan():
    obj = copy.deepcopy(BANANA)
    obj["bounding_box"]["z1"] = None
    frame = parse_objects_frame([obj])
    assert math.isnan(frame.boxes[0, 5])
    assert '"z1": NaN' in dump_frame_json(objects_frame_to_json(frame))


# --- layout ----------------------------------------------------------------------------------------------------------


def test_write_layout_is_the_datasets(tmp_path):
    data = [BANANA, instance("LeftHand", 0, "LeftHand_0", certainty=1.0)]
    path = write_objects_frame(tmp_path, KEY, 12, parse_objects_frame(data))
    assert path == tmp_path / "bimacs_derived_data" / "subject_2" / "task_5_k_cereals" / "take_3" / "3d_objects" / (
        "frame_12.json"
    )
    assert path.read_text() == json.dumps(data, indent=4, sort_keys=True)
    assert path.read_text().startswith('[\n    {\n        "bounding_box": {\n            "x0": -78.31,')


def test_write_read_write_is_byte_identical(tmp_path):
    data = [BANANA, instance("RightHand", 0, "RightHand_1", x0=3), instance("bowl", 1, "bowl_7", certainty=0.25)]
    first = write_objects_frame(tmp_path / "a", KEY, 0, parse_objects_frame(data)).read_bytes()
    frame = read_objects_frame(tmp_path / "a", KEY, 0)
    second = write_objects_frame(tmp_path / "b", KEY, 0, frame).read_bytes()
    assert first == second
    assert read_objects_frame(tmp_path / "b", KEY, 0).equals(frame)


def test_relations_round_trip(tmp_path):
    bits = np.zeros((3, 3), dtype=np.uint16)
    bits[0, 1] = (1 << vocab.RELATION_ID["contact"]) | (1 << vocab.RELATION_ID["above"])
    bits[1, 0] = (1 << vocab.RELATION_ID["contact"]) | (1 << vocab.RELATION_ID["below"])
    bits[2, 0] = 1 << vocab.RELATION_ID["behind of"]
    path = write_relations_frame(tmp_path, KEY, 4, bits)
    assert path.name == "frame_4.json"
    entries = json.loads(path.read_text())
    assert {"object_index": 1, "relation_name": "above", "subject_index": 0} in entries
    assert {"object_index": 0, "relation_name": "behind of", "subject_index": 2} in entries
    assert len(entries) == 5
    assert path.read_text() == json.dumps(entries, indent=4, sort_keys=True)
    back = read_relations_frame(tmp_path, KEY, 4, 3)
    assert np.array_equal(back, bits)
    assert write_relations_frame(tmp_path, KEY, 5, back).read_bytes() == path.read_bytes()


# --- errors ----------------------------------------------------------------------------------------------------------


def expect_error(tmp_path, data, n=7, *, text=None):
    path = write_raw(tmp_path, "3d_objects", n, dump_frame_json(data) if text is None else text)
    with pytest.raises(KitFormatError) as info:
        read_objects_frame(tmp_path, KEY, n)
    exc = info.value
    assert exc.file == str(path)
    assert exc.frame == n
    assert str(path) in str(exc) and f"frame {n}" in str(exc)
    return exc


def test_malformed_json(tmp_path):
    exc = expect_error(tmp_path, None, text='[{"bounding_box": {"x0": 1.0,')
    assert "malformed JSON" in exc.reason
    assert error_kind(exc) == "malformed JSON"


def test_missing_frame_file(tmp_path):
    with pytest.raises(KitFormatError, match="missing 3d_objects frame file") as info:
        read_objects_frame(tmp_path, KEY, 3)
    assert info.value.file == str(derived_frame_path(tmp_path, KEY, "3d_objects", 3))
    assert info.value.frame == 3
    assert error_kind(info.value) == "missing file"


def test_unknown_class_name_lists_the_spellings(tmp_path):
    exc = expect_error(tmp_path, [BANANA, instance("Banana", 10, "banana_9")])
    assert exc.field == "class_name"
    assert "instance 1: unknown class_name 'Banana'" in exc.reason
    for name in ("banana", "cuttingboard", "woodenwedge", "harddrive", "LeftHand", "RightHand"):
        assert repr(name) in exc.reason
    assert error_kind(exc) == "unknown class_name"


@pytest.mark.parametrize(
    "field",
    ["bounding_box", "certainty", "class_index", "class_name", "colour", "instance_name", "past_bounding_box"],
)
def test_missing_field(tmp_path, field):
    obj = copy.deepcopy(BANANA)
    del obj[field]
    exc = expect_error(tmp_path, [obj])
    assert exc.field == field
    assert f"missing {field!r}" in exc.reason
    assert error_kind(exc) == "missing field"


def test_missing_box_coordinate(tmp_path):
    obj = copy.deepcopy(BANANA)
    del obj["past_bounding_box"]["y1"]
    exc = expect_error(tmp_path, [obj])
    assert exc.field == "past_bounding_box.y1"


@pytest.mark.parametrize(
    ("field", "value", "reported"),
    [
        ("certainty", "high", "certainty"),
        ("certainty", True, "certainty"),
        ("class_index", 1.5, "class_index"),
        ("class_name", 8, "class_name"),
        ("colour", [0, 255], "colour"),
        ("colour", [0, 256, 3], "colour"),
        ("instance_name", 2, "instance_name"),
        ("bounding_box", [1, 2, 3, 4, 5, 6], "bounding_box"),
    ],
)
def test_mistyped_field(tmp_path, field, value, reported):
    obj = copy.deepcopy(BANANA)
    obj[field] = value
    exc = expect_error(tmp_path, [obj])
    assert exc.field == reported
    assert error_kind(exc) == "wrong type"


def test_mistyped_box_coordinate(tmp_path):
    obj = copy.deepcopy(BANANA)
    obj["bounding_box"]["z0"] = "-1120.77"
    exc = expect_error(tmp_path, [obj])
    assert exc.field == "bounding_box.z0"
    assert "expected a number" in exc.reason


def test_not_a_list(tmp_path):
    exc = expect_error(tmp_path, BANANA)
    assert "expected a list of instances" in exc.reason


def test_relation_indices_out_of_range(tmp_path):
    entries = [{"object_index": 3, "relation_name": "contact", "subject_index": 0}]
    path = write_raw(tmp_path, "spatial_relations", 2, dump_frame_json(entries))
    with pytest.raises(KitFormatError, match="index out of range") as info:
        read_relations_frame(tmp_path, KEY, 2, 3)
    assert info.value.file == str(path) and info.value.frame == 2
    assert "expected 0..2" in str(info.value)
    assert error_kind(info.value) == "relation index out of range"


def test_unknown_relation_name(tmp_path):
    entries = [{"object_index": 1, "relation_name": "left_of", "subject_index": 0}]
    write_raw(tmp_path, "spatial_relations", 0, dump_frame_json(entries))
    with pytest.raises(KitFormatError, match="unknown relation_name 'left_of'") as info:
        read_relations_frame(tmp_path, KEY, 0, 2)
    assert error_kind(info.value) == "unknown relation_name"


def test_relations_malformed_json(tmp_path):
    write_raw(tmp_path, "spatial_relations", 0, "[{")
    with pytest.raises(KitFormatError, match="malformed JSON") as info:
        read_relations_frame(tmp_path, KEY, 0, 2)
    assert info.value.frame == 0


# --- what a frame path may be --------------------------------------------------------------------------------------


def plant_special(path, kind):
    """Replace the file at ``path`` by a FIFO, a link to /dev/zero, a symbolic-link loop or an oversized file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.unlink(missing_ok=True)
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "dev_zero":
        os.symlink("/dev/zero", path)
    elif kind == "loop":
        os.symlink(path, path)
    else:  # sparse: one byte over the bound costs no disk space
        with open(path, "wb") as f:
            f.truncate(MAX_JSON_BYTES + 1)
    return path


SPECIAL_FILES = {
    "fifo": ("not a regular file", "is a FIFO (named pipe), not a regular file"),
    "dev_zero": ("not a regular file", "is a character device, not a regular file"),
    "loop": ("not a regular file", "is a symbolic link loop, not a regular file"),
    "too_large": ("file too large", f"over the {MAX_JSON_BYTES} byte bound"),
}


@pytest.mark.skipif(not hasattr(os, "mkfifo") or not os.path.exists("/dev/zero"), reason="needs POSIX special files")
@pytest.mark.parametrize("kind", sorted(SPECIAL_FILES))
def test_only_regular_files_of_bounded_size_are_read(tmp_path, kind):
    expected_kind, message = SPECIAL_FILES[kind]
    path = plant_special(derived_frame_path(tmp_path, KEY, "3d_objects", 4), kind)
    with pytest.raises(KitFormatError) as info:
        read_objects_frame(tmp_path, KEY, 4)
    exc = info.value
    assert exc.file == str(path) and exc.frame == 4
    assert message in exc.reason and "3d_objects frame file frame_4.json" in exc.reason
    assert error_kind(exc) == expected_kind


def test_the_size_bound_is_a_module_constant(tmp_path, monkeypatch):
    path = write_raw(tmp_path, "spatial_relations", 0, "[]")
    assert read_relations_frame(tmp_path, KEY, 0, 0).shape == (0, 0)
    monkeypatch.setattr(jsonfiles, "MAX_JSON_BYTES", 1)
    with pytest.raises(KitFormatError, match="over the 1 byte bound") as info:
        read_relations_frame(tmp_path, KEY, 0, 0)
    assert info.value.file == str(path)
    assert MAX_JSON_BYTES == 64 * 1024 * 1024
