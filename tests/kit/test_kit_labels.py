"""Ground-truth labels: key-frame arrays ⇄ per-frame labels, validation, files and the known null fixes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bimanual_bench.errors import KitFormatError
from bimanual_bench.kit.labels import (
    KNOWN_LABEL_FIXES,
    apply_label_fixes,
    decode_labels,
    encode_labels,
    read_labels,
    validate_keyframes,
    write_labels,
)

# The four corrected arrays of the dataset's known null labels (copied from the format notes).
WIPING = [0, 0, 91, 1, 114, 3, 129, 5, 150, 4, 165, 2, 189, 1, 209, 5, 357]
SAWING = [0, 0, 14, 1, 32, 3, 42, 9, 97, 9, 133]
HARD_DRIVE = [
    0, 0, 13, 1, 28, 3, 36, 2, 39, 1, 44, 3, 56, 11, 135, 2, 138, 1, 142, 3, 154, 0, 181, 1, 207, 11, 285, 2,
    290, 1, 292, 3, 300, 4, 309, 4, 331, 2, 333, 1, 337, 4, 350, 2, 358, 0, 381,
]  # fmt: skip
BOWLS = [0, 0, 61, 1, 85, 5, 194, 1, 199, 1, 206, 3, 241, 6, 339, 4, 366, 2, 371, 1, 376, 5, 475, 2, 521, 0, 542]
KNOWN = {
    ("subject_6/task_4_k_wiping/take_1", "left_hand"): WIPING,
    ("subject_1/task_9_w_sawing/take_2", "right_hand"): SAWING,
    ("subject_1/task_7_w_free_hard_drive/take_7", "right_hand"): HARD_DRIVE,
    ("subject_3/task_2_k_cooking_with_bowls/take_1", "right_hand"): BOWLS,
}


# --- the manual's examples ---------------------------------------------------------------------------------------


def test_manual_example_single_segment():
    labels = decode_labels([0, 0, 1015], 1016)
    assert labels.dtype == np.int16
    assert labels.shape == (1016,)
    assert (labels == 0).all()


def test_manual_example_two_segments():
    labels = decode_labels([0, 0, 500, 5, 1015], 1016)
    assert labels.shape == (1016,)
    assert (labels[:500] == 0).all()
    assert (labels[500:] == 5).all()
    assert labels[499] == 0 and labels[500] == 5 and labels[1015] == 5


def test_manual_example_file(tmp_path):
    path = tmp_path / "take_0.json"
    path.write_text('{"right_hand": [0, 0, 500, 5, 1015], "left_hand": [0, 0, 1015]}')
    right, left = read_labels(path, num_frames=1016)
    assert right == [0, 0, 500, 5, 1015]
    assert left == [0, 0, 1015]


def test_write_labels_matches_the_manual_layout(tmp_path):
    path = write_labels(tmp_path / "gt" / "take_0.json", [0, 0, 1015], [0, 0, 1015])
    assert path.read_text() == '{"right_hand": [0, 0, 1015], "left_hand": [0, 0, 1015]}'
    assert read_labels(path) == ([0, 0, 1015], [0, 0, 1015])


def test_last_key_frame_gets_the_last_segment_label():
    labels = decode_labels([0, 3, 2, 4, 5], 6)
    assert labels.tolist() == [3, 3, 4, 4, 4, 4]


# --- the four known arrays ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("keyframes", "num_frames"), [(WIPING, 358), (SAWING, 134), (HARD_DRIVE, 382), (BOWLS, 543)])
def test_known_arrays_decode(keyframes, num_frames):
    labels = decode_labels(keyframes, num_frames)
    assert len(labels) == num_frames
    keys, acts = keyframes[0::2], keyframes[1::2]
    for i, a in enumerate(acts):
        assert labels[keys[i]] == a  # first frame of each segment
        assert labels[keys[i + 1] - 1] == a  # last frame of each segment
    assert labels[-1] == acts[-1]
    assert (labels >= 0).all()


def test_known_arrays_boundaries():
    wiping = decode_labels(WIPING, 358)
    assert wiping[90] == 0 and wiping[91] == 1 and wiping[113] == 1 and wiping[114] == 3
    assert wiping[208] == 1 and wiping[209] == 5 and wiping[357] == 5
    bowls = decode_labels(BOWLS, 543)
    assert bowls[520] == 2 and bowls[521] == 0 and bowls[542] == 0
    hard_drive = decode_labels(HARD_DRIVE, 382)
    assert hard_drive[55] == 3 and hard_drive[56] == 11 and hard_drive[134] == 11 and hard_drive[135] == 2


def test_consecutive_same_id_segments():
    labels = decode_labels(SAWING, 134)
    assert labels[41] == 3
    assert (labels[42:134] == 9).all()
    # Per-frame labels cannot keep the boundary at 97, which is why recordings keep the raw key frames.
    assert encode_labels(labels) == [0, 0, 14, 1, 32, 3, 42, 9, 133]
    bowls = decode_labels(BOWLS, 543)
    assert (bowls[194:206] == 1).all() and bowls[193] == 5 and bowls[206] == 3
    hard_drive = decode_labels(HARD_DRIVE, 382)
    assert (hard_drive[300:331] == 4).all()


def test_known_label_fixes_table():
    assert {k: list(v) for k, v in KNOWN_LABEL_FIXES.items()} == KNOWN


@pytest.mark.parametrize(("key", "hand"), list(KNOWN))
def test_null_decodes_to_minus_one_and_fix_restores(key, hand):
    fixed = KNOWN[(key, hand)]
    num_frames = fixed[-1] + 1
    broken = list(fixed)
    broken[3] = None  # the second segment is "no action associated"
    labels = decode_labels(broken, num_frames)
    start, stop = broken[2], broken[4]
    assert (labels[start:stop] == -1).all()
    assert labels[start - 1] == fixed[1] and labels[stop] == fixed[5]
    restored = apply_label_fixes(key, hand, broken)
    assert restored == fixed
    assert np.array_equal(decode_labels(restored, num_frames), decode_labels(fixed, num_frames))


def test_fix_fills_several_nulls_and_leaves_fixed_arrays_alone():
    broken = [None if i % 2 and i > 10 else v for i, v in enumerate(HARD_DRIVE)]
    key = "subject_1/task_7_w_free_hard_drive/take_7"
    assert apply_label_fixes(key, "right_hand", broken) == HARD_DRIVE
    assert apply_label_fixes(key, "right_hand", HARD_DRIVE) == HARD_DRIVE


def test_fix_does_not_touch_other_recordings():
    kf = [0, None, 10, 2, 20]
    assert apply_label_fixes("subject_2/task_1_k_cooking/take_0", "right_hand", kf) == kf
    # the wiping fix is for the left hand only
    assert apply_label_fixes("subject_6/task_4_k_wiping/take_1", "right_hand", kf) == kf


def test_fix_refuses_other_key_frames():
    broken = list(SAWING)
    broken[2] = 15
    with pytest.raises(KitFormatError, match="expects key frames") as info:
        apply_label_fixes("subject_1/task_9_w_sawing/take_2", "right_hand", broken, file="gt/take_2.json")
    assert info.value.field == "right_hand"
    assert info.value.file == "gt/take_2.json"


def test_fix_refuses_disagreeing_ids():
    broken = list(SAWING)
    broken[5] = 4  # the fix says 3 (lift)
    with pytest.raises(KitFormatError, match="expects action 3 at position 5"):
        apply_label_fixes("subject_1/task_9_w_sawing/take_2", "right_hand", broken)


# --- encode / decode are inverses -----------------------------------------------------------------------------------


@st.composite
def canonical_keyframes(draw):
    """Key-frame arrays with no two equal consecutive ids (the form the encoder writes)."""
    n = draw(st.integers(1, 12))
    lengths = draw(st.lists(st.integers(1, 30), min_size=n, max_size=n))
    acts = [draw(st.one_of(st.none(), st.integers(0, 13)))]
    for _ in range(n - 1):
        acts.append(draw(st.one_of(st.none(), st.integers(0, 13)).filter(lambda a, prev=acts[-1]: a != prev)))
    out, k = [], 0
    for a, length in zip(acts, lengths):
        out += [k, a]
        k += length
    out.append(k)
    return out


@settings(database=None, suppress_health_check=[HealthCheck.too_slow])  # slow draws on a loaded machine
@given(canonical_keyframes())
def test_encode_inverts_decode(keyframes):
    labels = decode_labels(keyframes, keyframes[-1] + 1)
    assert encode_labels(labels) == keyframes


@settings(database=None)
@given(st.lists(st.integers(-1, 13), min_size=1, max_size=60))
def test_decode_inverts_encode(labels):
    labels = labels + labels[-1:]  # the last frame repeats its predecessor's label, as the format requires
    kf = encode_labels(labels)
    assert kf[0] == 0 and kf[-1] == len(labels) - 1
    validate_keyframes(kf, num_frames=len(labels))
    assert decode_labels(kf, len(labels)).tolist() == labels


def test_encode_merges_and_writes_null():
    assert encode_labels([0, 0, 0, -1, -1, 2, 2]) == [0, 0, 3, None, 5, 2, 6]


@pytest.mark.parametrize("labels", [[], [3]])
def test_encode_refuses_too_short(labels):
    with pytest.raises(ValueError, match="cannot be represented"):
        encode_labels(labels)


def test_encode_refuses_a_final_run_of_length_one():
    with pytest.raises(ValueError, match="run of length 1 at the very end"):
        encode_labels([0, 0, 0, 5])


@pytest.mark.parametrize("labels", [[0, 14, 14], [-2, 0, 0]])
def test_encode_refuses_unknown_ids(labels):
    with pytest.raises(ValueError, match="not an action id"):
        encode_labels(labels)


def test_encode_refuses_float_labels():
    with pytest.raises(ValueError, match="integers"):
        encode_labels(np.array([0.0, 1.0, 1.0]))


# --- errors ----------------------------------------------------------------------------------------------------------


def _error(keyframes, num_frames=11):
    with pytest.raises(KitFormatError) as info:
        decode_labels(keyframes, num_frames, file="gt/subject_1/task_1_k_cooking/take_0.json", hand="left_hand")
    exc = info.value
    assert exc.file == "gt/subject_1/task_1_k_cooking/take_0.json"
    assert exc.field == "left_hand"
    assert "take_0.json" in str(exc) and "left_hand" in str(exc)
    return str(exc)


def test_even_length():
    assert "even length 4" in _error([0, 1, 5, 2])


def test_too_short():
    assert "too short" in _error([0])
    assert "even length 0" in _error([])


@pytest.mark.parametrize("key", [1.5, "5", True, None])
def test_non_integer_key_frame(key):
    assert "expected an integer frame number" in _error([0, 1, key, 2, 10])


def test_non_increasing_key_frames():
    assert "strictly increase" in _error([0, 1, 5, 2, 5, 3, 10])
    assert "position 2 is 7 and position 4 is 4" in _error([0, 1, 7, 2, 4, 3, 10])


def test_first_key_frame_not_zero():
    assert "first key frame is 1; expected 0" in _error([1, 1, 10])


@pytest.mark.parametrize("action", [14, -1, "hold", 1.0, True, [1]])
def test_bad_action_id(action):
    assert "expected an integer 0..13 or null" in _error([0, 1, 4, action, 10])


def test_last_key_frame_must_match_frame_count():
    message = _error([0, 0, 5, 1, 11], num_frames=11)
    assert "last key frame is 11" in message and "expected a last key frame of 10" in message
    message = _error([0, 0, 5, 1, 10], num_frames=12)
    assert "12 frames" in message


def test_not_an_array():
    assert "expected a key-frame array" in _error({"0": 1})


def test_read_missing_hand(tmp_path):
    path = tmp_path / "take_3.json"
    path.write_text(json.dumps({"right_hand": [0, 0, 9]}))
    with pytest.raises(KitFormatError, match="missing the 'left_hand' key") as info:
        read_labels(path)
    assert info.value.file == str(path) and info.value.field == "left_hand"


def test_read_malformed_json(tmp_path):
    path = tmp_path / "take_3.json"
    path.write_text('{"right_hand": [0, 0, 9], "left_hand": [0, 0, 9')
    with pytest.raises(KitFormatError, match="malformed JSON") as info:
        read_labels(path)
    assert info.value.file == str(path)


def test_read_not_an_object(tmp_path):
    path = tmp_path / "take_3.json"
    path.write_text("[0, 0, 9]")
    with pytest.raises(KitFormatError, match="expected an object"):
        read_labels(path)


def test_read_missing_file(tmp_path):
    with pytest.raises(KitFormatError, match="missing ground-truth file"):
        read_labels(tmp_path / "take_9.json")


def test_read_checks_frame_count(tmp_path):
    path = write_labels(tmp_path / "take_0.json", [0, 0, 9], [0, 1, 8])
    read_labels(path, num_frames=None)
    with pytest.raises(KitFormatError, match="last key frame is 8") as info:
        read_labels(path, num_frames=10)
    assert info.value.field == "left_hand"


def test_write_refuses_bad_arrays(tmp_path):
    with pytest.raises(KitFormatError, match="even length"):
        write_labels(tmp_path / "take_0.json", [0, 0, 9, 1], [0, 0, 9])
    assert not (tmp_path / "take_0.json").exists()
