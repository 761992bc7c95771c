"""The noise-free stages kept for reuse (``simulate(..., reuse_stages=True)``): the same recordings, bit for bit.

The robustness track regenerates every recording once per cell under another perception noise; its script, scene
and motion are the same each time, so serial generation keeps them in a per-process memo. These tests pin that the
reused path gives exactly the plain path's recordings for several keys and corruptions, in any order, that the memo
cannot be written through, and that it stays within its bound.
"""

from __future__ import annotations

import pytest

from bimanual_bench import data
from bimanual_bench.recording import ARRAY_FIELDS
from bimanual_bench.sim import generate as gen
from bimanual_bench.sim.corruptions import corrupt
from bimanual_bench.sim.noise import V2_NOISE

SEED = 4321
KEYS = (
    "subject_1/task_9_w_sawing/take_0",
    "subject_3/task_1_k_cooking/take_4",
    "subject_4/task_3_k_pouring/take_7",
    "subject_6/task_8_w_hammering/take_2",
)
NOISES = [
    V2_NOISE,
    corrupt(V2_NOISE, "occlusion-drift", 5),
    corrupt(V2_NOISE, "contact-merge", 2),
    corrupt(V2_NOISE, "frame-rate", 4),
    corrupt(V2_NOISE, "thin-swallowed", 3),
    corrupt(V2_NOISE, "camera-tilt", 1),
]


def _same_bits(a, b) -> bool:
    arrays = all(
        getattr(a, n).dtype == getattr(b, n).dtype
        and getattr(a, n).shape == getattr(b, n).shape
        and getattr(a, n).tobytes() == getattr(b, n).tobytes()
        for n in ARRAY_FIELDS
    )
    rest = (a.key, a.fps, a.instance_names, a.label_keyframes, a.metadata)
    return arrays and rest == (b.key, b.fps, b.instance_names, b.label_keyframes, b.metadata)


@pytest.fixture()
def memo():
    gen.clear_staged()
    yield gen._STAGED
    gen.clear_staged()


def test_reused_stages_give_the_plain_recordings_bit_for_bit(memo):
    plain = {(k, i): gen.simulate(k, seed=SEED, noise=n) for k in KEYS for i, n in enumerate(NOISES)}
    assert not memo
    # every noise after the first reads the memo; in reverse order too, so no version leaks into the next
    for i, noise in [*enumerate(NOISES), *reversed(list(enumerate(NOISES)))]:
        for key in KEYS:
            assert _same_bits(gen.simulate(key, seed=SEED, noise=noise, reuse_stages=True), plain[key, i]), (key, i)
    assert len(memo) == len(KEYS)


def test_stages_are_shared_read_only_and_keyed_by_seed_and_label_jitter(memo):
    a = gen.staged(KEYS[0], seed=SEED, label_jitter_s=V2_NOISE.label_jitter_s)
    assert gen.staged(KEYS[0], seed=SEED, label_jitter_s=V2_NOISE.label_jitter_s) is a
    assert gen.staged(KEYS[0], seed=SEED + 1, label_jitter_s=V2_NOISE.label_jitter_s) is not a
    assert gen.staged(KEYS[0], seed=SEED, label_jitter_s=0.0) is not a
    for array in (a.traj.boxes, a.traj.held, a.labels, a.body.torso):
        with pytest.raises(ValueError, match="read-only"):
            array[...] = 0
    rec = gen.simulate(KEYS[0], seed=SEED, noise=V2_NOISE, reuse_stages=True)
    rec.labels[:] = -1  # a recording's labels are its own copy
    assert (a.labels != -1).any()


def test_the_memo_keeps_within_its_bound(memo, monkeypatch):
    one = gen.stage(KEYS[0], seed=SEED, label_jitter_s=0.07).nbytes
    monkeypatch.setattr(gen, "STAGED_MEMO_BYTES", int(2.5 * one))
    for key in KEYS:
        gen.staged(key, seed=SEED, label_jitter_s=0.07)
    assert sum(s.nbytes for s in memo.values()) <= gen.STAGED_MEMO_BYTES
    assert KEYS[-1] in {k for k, _, _ in memo} and KEYS[0] not in {k for k, _, _ in memo}  # oldest out first


def test_serial_corrupted_sets_simulate_motion_once_per_recording(memo, monkeypatch):
    calls = []
    stage = gen.stage
    monkeypatch.setattr(gen, "stage", lambda key, **kw: calls.append(key) or stage(key, **kw))
    mini = "bimacs-sim-mini-v2"
    data._CORRUPTED.clear()
    first = data.load_corrupted(mini, "lost-hands", 2, progress=False, processes=1)
    second = data.load_corrupted(mini, "false-positives", 4, progress=False, processes=1)
    data._CORRUPTED.clear()
    assert sorted(calls) == sorted(first.keys) == sorted(second.keys)  # each recording's motion once, not twice
