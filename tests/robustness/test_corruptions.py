"""The robustness track's corruptions (issue 27): the registry's values, what each raises, and the corrupted sets.

Each corruption must raise only the terms it names, leave the scripts, labels and keys of the base dataset as they
are, be deterministic, and move the statistic of the generated boxes that its failure names.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bimanual_bench import data, load_dataset, vocab
from bimanual_bench.registry import (
    CORRUPTIONS,
    SEVERITIES,
    TEST_CORRUPTIONS,
    VALIDATION_CORRUPTIONS,
    DatasetError,
)
from bimanual_bench.sim.corruptions import RATE_CAP, corrupt
from bimanual_bench.sim.generate import simulate
from bimanual_bench.sim.noise import V2_NOISE, NoiseParams, held_frames, tilt_boxes
from bimanual_bench.sim.world import THIN_OBJECTS

MINI = "bimacs-sim-mini-v2"
SEED = 20200
HANDS = (vocab.OBJECT_ID["RightHand"], vocab.OBJECT_ID["LeftHand"])


def test_the_registry_has_eight_test_and_two_validation_corruptions_of_five_rising_severities():
    assert len(TEST_CORRUPTIONS) == 8 and len(VALIDATION_CORRUPTIONS) == 2 and SEVERITIES == (1, 2, 3, 4, 5)
    fields = {f.name for f in dataclasses.fields(NoiseParams)}
    for spec in CORRUPTIONS.values():
        assert set(spec.terms) <= fields, spec.name
        assert len(spec.levels) == 5 and list(spec.levels) == sorted(spec.levels)


@pytest.mark.parametrize("name", list(CORRUPTIONS))
def test_a_corruption_raises_its_terms_only(name):
    spec = CORRUPTIONS[name]
    for severity in SEVERITIES:
        p = corrupt(V2_NOISE, name, severity)
        for f in dataclasses.fields(NoiseParams):
            before, after = getattr(V2_NOISE, f.name), getattr(p, f.name)
            if f.name in spec.terms:
                assert after != before, (name, severity, f.name)
            else:
                assert after == before, (name, severity, f.name)


def test_corruption_levels_by_hand():
    p = corrupt(V2_NOISE, "missed-detections", 3)  # scale x 3, rates capped
    assert p.miss_rate == {k: min(RATE_CAP, 3 * v) for k, v in V2_NOISE.miss_rate.items()}
    p = corrupt(V2_NOISE, "thin-swallowed", 5)  # x 6: 0.42 -> 2.52, capped at 0.95
    assert p.thin_swallow_held_rate == RATE_CAP
    assert p.thin_swallow_rate == pytest.approx(6 * V2_NOISE.thin_swallow_rate)
    p = corrupt(V2_NOISE, "contact-merge", 1)  # f + 0.2 (1 - f)
    assert p.contact_merge == pytest.approx(tuple(f + 0.2 * (1 - f) for f in V2_NOISE.contact_merge))
    assert corrupt(V2_NOISE, "contact-merge", 5).contact_merge == (1.0,) * 6
    assert corrupt(V2_NOISE, "camera-tilt", 2).camera_tilt_deg == 4.0
    assert corrupt(V2_NOISE, "frame-rate", 5).perception_every == 8
    assert corrupt(V2_NOISE, "depth-jitter", 1).jitter_mm == pytest.approx(tuple(1.5 * v for v in V2_NOISE.jitter_mm))


@pytest.mark.parametrize(("name", "severity"), [("missed-detections", 0), ("missed-detections", 6), ("nope", 1)])
def test_bad_corruption_or_severity_is_refused_by_name(name, severity):
    with pytest.raises(DatasetError, match="severity must be one of|unknown corruption 'nope'"):
        corrupt(V2_NOISE, name, severity)


def test_corrupted_versions_exist_of_the_v2_ids_only():
    with pytest.raises(DatasetError, match="bimacs-sim-mini-v1 has no corrupted versions"):
        load_dataset("bimacs-sim-mini-v1", corruption="lost-hands", severity=1)
    with pytest.raises(DatasetError, match="go together"):
        load_dataset(MINI, corruption="lost-hands")


def test_tilt_and_held_frames_by_hand():
    box = np.array([[1.0, 2.0, 0.0, 1.0, 2.0, 4.0]])
    # 90 degrees about x: y' = -z, z' = y
    np.testing.assert_allclose(tilt_boxes(box, 90.0), [[1.0, 2.0, -4.0, -2.0, 0.0, 1.0]], atol=1e-12)
    np.testing.assert_array_equal(tilt_boxes(box, 0.0), box)
    assert held_frames(7, 3).tolist() == [0, 0, 0, 3, 3, 3, 6] and held_frames(7, 1) is None


@pytest.mark.parametrize("bad", [{"camera_tilt_deg": -1.0}, {"perception_every": 0}, {"perception_every": 1.5}])
def test_pipeline_terms_are_checked(bad):
    with pytest.raises(ValueError, match="NoiseParams"):
        NoiseParams(**bad)


@pytest.fixture(scope="module")
def mini_base():
    return load_dataset(MINI, progress=False)


def test_a_corrupted_set_is_deterministic_and_keeps_labels_and_scripts(mini_base):
    first = load_dataset(MINI, corruption="missed-detections", severity=3, progress=False)
    data._CORRUPTED.clear()
    again = data.load_corrupted(MINI, "missed-detections", 3, progress=False, processes=1)
    assert first is not again and first.content_hash == again.content_hash  # generated twice, same hash
    assert first.content_hash != mini_base.content_hash
    assert first.corruption == ("missed-detections", 3) and first.keys == mini_base.keys
    differing = 0
    for a, b in zip(mini_base, first):
        np.testing.assert_array_equal(a.labels, b.labels)
        assert a.label_keyframes == b.label_keyframes  # the scripts
        differing += not (len(a.boxes) == len(b.boxes) and np.array_equal(a.boxes, b.boxes))
    assert differing == len(mini_base)
    other = load_dataset(MINI, corruption="missed-detections", severity=4, progress=False)
    assert other.content_hash not in (first.content_hash, mini_base.content_hash)


# -- each corruption moves its statistic ------------------------------------------------------------------------
KEYS = (
    "subject_1/task_9_w_sawing/take_0",
    "subject_2/task_9_w_sawing/take_1",
    "subject_3/task_1_k_cooking/take_0",
    "subject_4/task_3_k_pouring/take_7",
    "subject_5/task_8_w_hammering/take_0",
    "subject_6/task_9_w_sawing/take_7",
)


def _objects(r):
    return ~np.isin(r.class_ids, HANDS)


def _face_steps(recs):
    """Mean |frame-to-frame change| of an object instance's faces (depth jitter)."""
    out = []
    for r in recs:
        t = np.repeat(np.arange(r.num_frames), np.diff(r.frame_offsets))
        for i in np.unique(r.instance_ids[_objects(r)]):
            rows = np.flatnonzero(r.instance_ids == i)
            steps = np.diff(r.boxes[rows], axis=0)[np.diff(t[rows]) == 1]
            out.append(np.abs(steps).mean()) if len(steps) else None
    return float(np.mean(out))


def _extent_spread(recs):
    """Mean std over its life of an object instance's extent (occlusion drift grows and shrinks boxes)."""
    out = []
    for r in recs:
        for i in np.unique(r.instance_ids[_objects(r)]):
            b = r.boxes[r.instance_ids == i]
            if len(b) > 30:
                out.append(np.std(b[:, 1::2] - b[:, 0::2], axis=0).mean())
    return float(np.mean(out))


def _per_frame(recs, mask_of):
    return sum(mask_of(r).sum() for r in recs) / sum(r.num_frames for r in recs)


def _modal_mismatch(recs):
    """Share of object rows whose class is not their instance's most frequent one (class confusion)."""
    wrong = total = 0
    for r in recs:
        for i in np.unique(r.instance_ids[_objects(r)]):
            c = r.class_ids[r.instance_ids == i]
            wrong += len(c) - np.bincount(c).max()
            total += len(c)
    return wrong / total


def _thin_tall(recs):
    """Share of thin-object rows taller than 100 mm: a swallowed box is the abdomen (150 to 350 mm tall)."""
    ids = [vocab.OBJECT_ID[c] for c in THIN_OBJECTS]
    heights = [(r.boxes[:, 3] - r.boxes[:, 2])[np.isin(r.class_ids, ids)] for r in recs]
    return float(np.mean(np.concatenate(heights) > 100.0))


def _object_volume(recs):
    return float(
        np.mean(np.concatenate([np.prod(r.boxes[:, 1::2] - r.boxes[:, 0::2], axis=1)[_objects(r)] for r in recs]))
    )


def _y_shift(recs, base):
    return float(np.mean([abs(np.mean(r.boxes[:, 2:4]) - np.mean(b.boxes[:, 2:4])) for r, b in zip(recs, base)]))


def _repeated_frames(recs):
    """Share of frames whose boxes are exactly the previous frame's (a slower pipeline holds its output)."""
    same = total = 0
    for r in recs:
        for t in range(1, r.num_frames):
            a, b = (
                r.boxes[r.frame_offsets[t - 1] : r.frame_offsets[t]],
                r.boxes[r.frame_offsets[t] : r.frame_offsets[t + 1]],
            )
            same += a.shape == b.shape and np.array_equal(a, b)
            total += 1
    return same / total


STATISTICS = {
    "depth-jitter": (lambda recs, base: _face_steps(recs), +1),
    "occlusion-drift": (lambda recs, base: _extent_spread(recs), +1),
    "missed-detections": (lambda recs, base: _per_frame(recs, _objects), -1),
    "lost-hands": (lambda recs, base: _per_frame(recs, lambda r: ~_objects(r)), -1),
    "false-positives": (lambda recs, base: sum(len(r.instance_names) for r in recs), +1),
    "class-confusion": (lambda recs, base: _modal_mismatch(recs), +1),
    "thin-swallowed": (lambda recs, base: _thin_tall(recs), +1),
    "contact-merge": (lambda recs, base: _object_volume(recs), +1),
    "camera-tilt": (lambda recs, base: _y_shift(recs, base), +1),
    "frame-rate": (lambda recs, base: _repeated_frames(recs), +1),
}


@pytest.fixture(scope="module")
def base_recordings():
    return [simulate(k, seed=SEED, noise=V2_NOISE) for k in KEYS]


@pytest.mark.parametrize("name", list(CORRUPTIONS))
def test_each_corruption_moves_the_statistic_it_names(name, base_recordings):
    statistic, sign = STATISTICS[name]
    values = [statistic(base_recordings, base_recordings)]
    for severity in (1, 3, 5):
        recs = [simulate(k, seed=SEED, noise=corrupt(V2_NOISE, name, severity)) for k in KEYS]
        values.append(statistic(recs, base_recordings))
    assert all(sign * (b - a) > 0 for a, b in zip(values, values[1:])), (name, values)
