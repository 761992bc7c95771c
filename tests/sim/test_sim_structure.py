"""Structure: the simulated datasets are laid out like the real one, and each recording is well formed."""

from __future__ import annotations

import re
from collections import Counter
from functools import cache

import numpy as np
import pytest

from bimanual_bench import vocab
from bimanual_bench.kit.labels import decode_labels, encode_labels, validate_keyframes
from bimanual_bench.recording import parse_key, recording_number
from bimanual_bench.registry import SPECS, DatasetError, get_sim_spec
from bimanual_bench.sim import UnknownRecordingError, generate_recording, recording_fps
from bimanual_bench.sim.datasets import MINI_TAKES
from bimanual_bench.splits import VALIDATION_TAKE

SAMPLE = (
    "subject_1/task_9_w_sawing/take_0",  # 15 fps, thin object
    "subject_1/task_1_k_cooking/take_3",  # subject 1 at 30 fps
    "subject_3/task_5_k_cereals/take_7",  # the left-handed subject
    "subject_6/task_7_w_free_hard_drive/take_2",
    "subject_2/task_4_k_wiping/take_9",
)


@cache
def rec(key):
    return generate_recording("bimacs-sim-v1", key)


def test_full_dataset_has_the_540_real_keys_in_recording_number_order():
    keys = SPECS["bimacs-sim-v1"].sim.keys
    assert len(keys) == 540 == len(set(keys))
    assert [recording_number(k) for k in keys] == list(range(540))
    assert {parse_key(k)[0] for k in keys} == set(range(1, 7))
    assert {parse_key(k)[1] for k in keys} == set(vocab.TASKS)
    assert {parse_key(k)[2] for k in keys} == set(range(10))


def test_mini_dataset_is_a_leave_one_subject_out_subset_with_the_validation_take():
    mini = SPECS["bimacs-sim-mini-v1"].sim
    assert set(mini.keys) <= set(SPECS["bimacs-sim-v1"].sim.keys)
    subjects = Counter(parse_key(k)[0] for k in mini.keys)
    assert set(subjects) == set(range(1, 7)) and len(set(subjects.values())) == 1
    assert VALIDATION_TAKE in MINI_TAKES
    for s in range(1, 7):  # every subject has validation and training takes of every mini task
        takes = {parse_key(k)[2] for k in mini.keys if parse_key(k)[0] == s}
        assert VALIDATION_TAKE in takes and len(takes - {VALIDATION_TAKE}) >= 2


def test_fps_rule_83_of_subject_1_at_15_fps():
    keys = SPECS["bimacs-sim-v1"].sim.keys
    fps = {k: recording_fps(k) for k in keys}
    assert Counter(fps.values()) == {30: 457, 15: 83}
    assert all(parse_key(k)[0] == 1 for k, f in fps.items() if f == 15)
    assert fps["subject_1/task_9_w_sawing/take_0"] == 15  # the one the manual confirms


def test_unknown_ids_and_keys_are_refused_clearly():
    with pytest.raises(DatasetError, match="known ids: bimacs-sim-v2, bimacs-sim-mini-v2, bimacs-sim-v1"):
        get_sim_spec("bimacs-sim-v9")
    with pytest.raises(DatasetError, match="unknown simulated dataset 'bimacs-sim-v9'"):
        generate_recording("bimacs-sim-v9", "subject_1/task_1_k_cooking/take_0")
    with pytest.raises(UnknownRecordingError, match="not a recording of bimacs-sim-mini-v1"):
        generate_recording("bimacs-sim-mini-v1", "subject_1/task_2_k_cooking_with_bowls/take_0")


@pytest.mark.parametrize("key", SAMPLE)
def test_recording_is_well_formed(key):
    r = rec(key)
    T = r.num_frames
    assert r.fps == recording_fps(key)
    assert r.metadata == {
        "fps": recording_fps(key),
        "framesPerChunk": 100,
        "frameCount": T,
        "frameWidth": 640,
        "frameHeight": 480,
        "extension": ".png",
    }
    assert r.labels.shape == (2, T) and r.labels.dtype == np.int16
    assert (r.labels >= 0).all()  # the simulator labels every frame
    for h, kf in enumerate(r.label_keyframes):
        validate_keyframes(list(kf), num_frames=T)
        assert kf[-1] == T - 1
        assert np.array_equal(decode_labels(list(kf), T), r.labels[h])
        encode_labels(r.labels[h])  # encodable: no length-1 run at the very end
    assert np.isfinite(r.boxes).all() and np.isfinite(r.past_boxes).all()
    assert (r.boxes[:, 0::2] <= r.boxes[:, 1::2]).all()
    assert np.array_equal(np.round(r.boxes, 2), r.boxes)  # 2 decimals, like the released files
    assert r.class_ids.dtype == np.int8 and r.detector_class.dtype == np.int16 and r.colours.dtype == np.uint8
    assert ((r.certainties >= 0.06) & (r.certainties <= 1.0)).all()
    assert 3 <= r.counts.mean() <= 10


@pytest.mark.parametrize("key", SAMPLE)
def test_hands_and_instance_names(key):
    r = rec(key)
    hands = np.isin(r.class_ids, [vocab.LEFT_HAND, vocab.RIGHT_HAND])
    assert (r.detector_class[hands] == 0).all() and (r.certainties[hands] == 1.0).all()
    assert (r.detector_class[~hands] == np.array(vocab.DETECTOR_CLASS_INDEX)[r.class_ids[~hands]]).all()
    # names are <class at first detection>_<global counter>, counters 0, 1, 2, ... in order of first appearance
    first = {}
    for m, i in enumerate(r.instance_ids.tolist()):
        first.setdefault(i, m)
    assert sorted(first) == list(range(len(r.instance_names)))
    assert list(first.values()) == sorted(first.values())
    for i, name in enumerate(r.instance_names):
        cls, counter = re.fullmatch(r"([A-Za-z]+)_(\d+)", name).groups()
        assert int(counter) == i
        assert cls == vocab.OBJECTS[r.class_ids[first[i]]]
    # an instance appears at most once per frame
    t = np.repeat(np.arange(r.num_frames), r.counts)
    assert len(set(zip(t.tolist(), r.instance_ids.tolist()))) == len(t)


@pytest.mark.parametrize("key", SAMPLE)
def test_the_subjects_right_hand_is_image_left(key):
    r = rec(key)
    cx = (r.boxes[:, 0] + r.boxes[:, 1]) / 2
    names = np.array(r.instance_names)[r.instance_ids]
    right = np.char.startswith(names, "RightHand") & (r.class_ids == vocab.RIGHT_HAND)
    left = np.char.startswith(names, "LeftHand") & (r.class_ids == vocab.LEFT_HAND)
    assert np.median(cx[right]) < np.median(cx[left])
    z = (r.boxes[:, 4] + r.boxes[:, 5]) / 2
    assert -1900 < np.median(z[right | left]) < -1000  # hands at the table, in front of the body


def test_the_left_handed_subject_uses_tools_with_the_left_hand():
    tools = [vocab.ACTION_ID[a] for a in ("pour", "cut", "stir", "screw", "saw", "hammer", "wipe")]
    right_handed = rec("subject_2/task_4_k_wiping/take_9").labels
    left_handed = rec("subject_3/task_5_k_cereals/take_7").labels
    assert np.isin(right_handed[0], tools).sum() > np.isin(right_handed[1], tools).sum()
    assert np.isin(left_handed[1], tools).sum() > np.isin(left_handed[0], tools).sum()


def test_frames_per_recording_follow_the_frame_rate():
    # subject 1's 15 fps takes have about half as many frames as its 30 fps takes of the same task
    slow = [rec(f"subject_1/task_1_k_cooking/take_{k}").num_frames for k in (7, 8)]
    fast = [rec(f"subject_1/task_1_k_cooking/take_{k}").num_frames for k in (0, 1)]
    assert np.mean(fast) > 1.5 * np.mean(slow)


@pytest.mark.parametrize("key", SAMPLE)
def test_nothing_goes_through_the_table(key):
    from bimanual_bench.kit import cam_norm_for
    from bimanual_bench.sim import cam_norm, simulate

    r = simulate(key, seed=20200, noise="noise_free")
    table = cam_norm_for(cam_norm(20200), key)["offset_h"] + 10  # the crop box sits 10 mm under the table top
    hands = np.isin(r.class_ids, [vocab.LEFT_HAND, vocab.RIGHT_HAND])
    assert (r.boxes[~hands, 2] >= table - 1e-6).all()
    assert (r.boxes[hands, 2] >= table - 15).all()  # fingers flat on the table at the lowest
    assert (np.abs((r.boxes[:, 0] + r.boxes[:, 1]) / 2) < 800).all()
    assert (((r.boxes[:, 4] + r.boxes[:, 5]) / 2 > -1900) & ((r.boxes[:, 4] + r.boxes[:, 5]) / 2 < -800)).all()
