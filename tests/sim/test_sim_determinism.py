"""Determinism: the same seed gives bit-identical recordings; another seed gives other ones."""

from __future__ import annotations

import numpy as np

from bimanual_bench.recording import ARRAY_FIELDS
from bimanual_bench.sim import generate_dataset, generate_recording, iter_dataset, simulate

KEYS = ("subject_2/task_3_k_pouring/take_1", "subject_5/task_8_w_hammering/take_4")


def _same_bits(a, b) -> bool:
    return all(
        getattr(a, n).dtype == getattr(b, n).dtype and getattr(a, n).tobytes() == getattr(b, n).tobytes()
        for n in ARRAY_FIELDS
    )


def test_same_seed_gives_bit_identical_recordings():
    for key in KEYS:
        a = simulate(key, seed=7)
        b = simulate(key, seed=7)
        assert a.equals(b)
        assert _same_bits(a, b)
        assert a.instance_names == b.instance_names and a.metadata == b.metadata


def test_different_seed_gives_a_different_recording():
    a = simulate(KEYS[0], seed=7)
    b = simulate(KEYS[0], seed=8)
    assert not a.equals(b)
    assert a.label_keyframes != b.label_keyframes or not np.array_equal(a.boxes, b.boxes)


def test_a_recording_does_not_depend_on_what_was_generated_before_or_on_global_random_state():
    a = simulate(KEYS[1], seed=11)
    np.random.seed(123)  # noqa: NPY002 - the legacy global state must not matter
    np.random.random(1000)  # noqa: NPY002
    simulate(KEYS[0], seed=11)
    b = simulate(KEYS[1], seed=11)
    assert _same_bits(a, b)


def test_mini_recordings_are_the_full_datasets_recordings():
    key = "subject_4/task_6_w_hard_drive/take_7"
    assert _same_bits(generate_recording("bimacs-sim-mini-v1", key), generate_recording("bimacs-sim-v1", key))


def test_process_pool_gives_the_same_recordings():
    keys = ["subject_6/task_9_w_sawing/take_0", "subject_6/task_9_w_sawing/take_1"]
    serial = list(iter_dataset("bimacs-sim-v1", keys=keys))
    parallel = list(iter_dataset("bimacs-sim-v1", keys=keys, processes=2))
    assert [r.key for r in parallel] == keys
    assert all(_same_bits(a, b) for a, b in zip(serial, parallel))


def test_noise_free_preset_keeps_the_scripts():
    key = "subject_1/task_1_k_cooking/take_2"
    noisy = generate_recording("bimacs-sim-v1", key)
    clean = generate_recording("bimacs-sim-clean-v1", key)
    assert noisy.label_keyframes == clean.label_keyframes
    assert not np.array_equal(noisy.frame_offsets, clean.frame_offsets) or not np.array_equal(noisy.boxes, clean.boxes)


def test_generate_dataset_returns_key_order(monkeypatch):
    import bimanual_bench.sim.generate as gen

    calls = []
    monkeypatch.setattr(gen, "_generate_one", lambda job: calls.append(job[0]) or job[0])
    out = generate_dataset("bimacs-sim-mini-v1")
    assert out == calls and len(out) == 72 and out[0] == "subject_1/task_1_k_cooking/take_0"
