"""The perception model: the pipeline's smoothing and past boxes, and each noise term doing what it documents."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from bimanual_bench import vocab
from bimanual_bench.sim import DEFAULT_NOISE, NOISE_FREE, NOISE_PRESETS, NoiseParams, generate_recording, simulate
from bimanual_bench.sim.noise import _bursts, _runs, past_boxes, smooth_boxes


@cache
def rec(key, dataset="bimacs-sim-v1"):
    return generate_recording(dataset, key)


def test_smoothing_is_the_pipelines_causal_gaussian():
    T = 16
    raw = np.zeros((T, 1, 6))
    raw[9] = 100.0
    present = np.ones((T, 1), bool)
    out = smooth_boxes(raw, present, 30)
    lags = np.arange(1, 8)  # 7 frames of 33 ms within 250 ms
    w = np.exp(-0.5 * ((lags / 30) / (0.25 / 3)) ** 2)
    assert out[8, 0, 0] == 0.0
    assert out[9, 0, 0] == pytest.approx(100.0 / (1 + w.sum()))  # the spike at weight 1 among 7 stored zeros
    # recursive: frame 10 averages frame 9's *smoothed* value
    assert out[10, 0, 0] == pytest.approx(w[0] * out[9, 0, 0] / (1 + w.sum()))
    assert np.allclose(smooth_boxes(np.full((T, 2, 6), 7.0), np.ones((T, 2), bool), 15), 7.0)
    # a missing observation has no weight
    present[8, 0] = False
    raw[8] = 1e6
    assert smooth_boxes(raw, present, 30)[9, 0, 0] == pytest.approx(100.0 / (1 + w.sum() - w[0]))


def test_past_box_is_333_ms_back():
    for fps, lag in ((30, 10), (15, 5)):
        T = 30
        boxes = np.arange(T, dtype=float)[:, None, None] * np.ones((1, 1, 6))
        present = np.ones((T, 1), bool)
        past = past_boxes(boxes, present, fps)
        assert past[20, 0, 0] == 20 - lag
        assert past[3, 0, 0] == 0  # the oldest observation there is
        assert past[0, 0, 0] == 0  # none older: the current box
        present[20 - lag : 20 - lag + 2, 0] = False
        assert past_boxes(boxes, present, fps)[20, 0, 0] == 20 - lag + 2


def test_bursts_and_runs():
    rng = np.random.default_rng(0)
    m = _bursts(rng, np.ones(100_000, bool), 0.1, 8.0)
    assert 0.08 < m.mean() < 0.12
    starts = np.flatnonzero(np.diff(m.astype(int)) == 1)
    assert 5 < m.sum() / len(starts) < 12  # bursts, not single frames
    assert not _bursts(rng, np.ones(100, bool), 0.0, 5.0).any()
    assert _runs(np.array([1, 1, 0, 0, 1, 0, 0, 0, 0, 1], bool), gap=3) == [(0, 4), (9, 9)]


def test_presets():
    assert set(NOISE_PRESETS) == {"default", "noise_free", "v2"}
    assert NOISE_FREE.spurious_per_s == 0 and NOISE_FREE.label_jitter_s == 0 and max(NOISE_FREE.jitter_mm) == 0
    assert all(v == 0 for v in NOISE_FREE.miss_rate.values())
    assert DEFAULT_NOISE.miss_rate["knife"] > DEFAULT_NOISE.miss_rate["bowl"]
    assert DEFAULT_NOISE.scaled(2.0).spurious_per_s == 2 * DEFAULT_NOISE.spurious_per_s
    # every term of the parameter set is documented
    import inspect

    src = inspect.getsource(NoiseParams)
    for name in NoiseParams.__dataclass_fields__:
        assert f"{name}:" in src


def test_noise_free_recordings_show_every_object_every_frame():
    r = rec("subject_2/task_6_w_hard_drive/take_3", "bimacs-sim-clean-v1")
    n_entities = len(r.instance_names)
    assert (r.counts == n_entities).all()  # no misses, no false positives, no re-identification
    assert all(not name.startswith(("LeftHand", "RightHand")) or i < 2 for i, name in enumerate(r.instance_names))
    labels = r.label_keyframes
    assert labels == rec("subject_2/task_6_w_hard_drive/take_3").label_keyframes


def test_default_noise_has_misses_false_positives_and_confusions():
    r = rec("subject_4/task_1_k_cooking/take_5")
    clean = rec("subject_4/task_1_k_cooking/take_5", "bimacs-sim-clean-v1")
    assert len(r.instance_names) > len(clean.instance_names)  # spurious instances and re-identifications
    assert r.counts.std() > 0
    names = np.array([n.rsplit("_", 1)[0] for n in r.instance_names])[r.instance_ids]
    classes = np.array(vocab.OBJECTS)[r.class_ids]
    assert (names != classes).any()  # a class confusion: class_name differs from the instance's first class


def test_thin_objects_sometimes_swallow_the_torso():
    r = simulate("subject_2/task_9_w_sawing/take_5", seed=1, noise=DEFAULT_NOISE.scaled(3.0))
    saw = r.class_ids == vocab.OBJECT_ID["saw"]
    z_centre = (r.boxes[saw, 4] + r.boxes[saw, 5]) / 2
    assert (z_centre < -1650).any()  # a saw box at the subject's abdomen, behind the table
    clean = simulate("subject_2/task_9_w_sawing/take_5", seed=1, noise="noise_free")
    saw = clean.class_ids == vocab.OBJECT_ID["saw"]
    assert not ((clean.boxes[saw, 4] + clean.boxes[saw, 5]) / 2 < -1650).any()


def test_the_green_bottle_is_mostly_absent_in_some_recordings():
    shares = []
    for take in range(10):
        r = rec(f"subject_5/task_3_k_pouring/take_{take}")
        shares.append(
            np.isin(
                np.arange(r.num_frames),
                np.repeat(np.arange(r.num_frames), r.counts)[r.class_ids == vocab.OBJECT_ID["bottle"]],
            ).mean()
        )
    shares = np.array(shares)
    assert (shares < 0.3).any() and (shares > 0.8).any()


def test_labels_are_jittered_against_the_motion():
    from bimanual_bench.sim.generate import generate_script

    script = generate_script("subject_6/task_8_w_hammering/take_2", seed=5)
    moved = [(s.start, m.start) for h in script.hands for s, m in zip(h.segments, h.motion)]
    assert any(a != b for a, b in moved)
    assert all(abs(a - b) <= 12 for a, b in moved)
    clean = generate_script("subject_6/task_8_w_hammering/take_2", seed=5, noise="noise_free")
    assert all(s == m for h in clean.hands for s, m in zip(h.segments, h.motion))


def test_smoothing_and_past_boxes_equal_the_pipelines_definitions():
    from bimanual_bench.perception.smoothing import past_box, smooth_box

    rng = np.random.default_rng(4)
    for fps in (30, 15):
        T, K = 60, 3
        raw = rng.normal(0, 50, size=(T, K, 6))
        present = rng.random((T, K)) < 0.7
        raw = np.where(present[..., None], raw, 0.0)
        ours = smooth_boxes(raw, present, fps)
        ours_past = past_boxes(ours, present, fps)
        for k in range(K):
            times, stored = [], []
            for t in range(T):
                if not present[t, k]:
                    continue
                now = t * 1000.0 / fps
                box = smooth_box(raw[t, k], np.array(times), np.array(stored).reshape(-1, 6), now)
                assert np.allclose(ours[t, k], box), (fps, t, k)
                past = past_box(np.array(times), np.array(stored).reshape(-1, 6), now, box)
                assert np.allclose(ours_past[t, k], past), (fps, t, k)
                times.append(now)
                stored.append(box)
