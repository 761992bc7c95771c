"""The relations of simulated recordings are exactly the relation engine's (``mode="kit"``) on the simulated boxes."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from bimanual_bench import vocab
from bimanual_bench.perception.relations import compute_relations
from bimanual_bench.relation_bits import pack_relations
from bimanual_bench.sim import generate_recording, relations_of, simulate

KEYS = ("subject_2/task_1_k_cooking/take_0", "subject_1/task_9_w_sawing/take_1", "subject_5/task_6_w_hard_drive/take_7")


@cache
def rec(key):
    return generate_recording("bimacs-sim-v1", key)


@pytest.mark.parametrize("key", KEYS)
def test_relations_equal_compute_relations_frame_by_frame(key):
    r = rec(key)
    assert r.relations.dtype == np.uint16
    for t in range(r.num_frames):
        s = r.frame_slice(t)
        expected = pack_relations(compute_relations(r.boxes[s], r.past_boxes[s], mode="kit"))
        assert np.array_equal(r.frame_relations(t), expected), (key, t)


def test_vectorised_relations_match_on_a_noise_free_recording():
    r = simulate("subject_4/task_3_k_pouring/take_2", seed=3, noise="noise_free")
    assert np.array_equal(relations_of(r.frame_offsets, r.boxes, r.past_boxes), r.relations)
    for t in range(0, r.num_frames, 7):
        s = r.frame_slice(t)
        assert np.array_equal(r.frame_relations(t), pack_relations(compute_relations(r.boxes[s], r.past_boxes[s])))


def test_kit_quirks_show_in_the_files():
    # inside is never written in kit mode; every relation is among the 15 of the files
    bits = np.concatenate([rec(k).relations for k in KEYS])
    assert not (bits & (1 << vocab.RELATION_ID["inside"])).any()
    assert bits.max() < (1 << len(vocab.RELATIONS))
    assert (bits & (1 << vocab.RELATION_ID["contact"])).any()
    assert (bits & (1 << vocab.RELATION_ID["getting close"])).any()
    assert (bits & (1 << vocab.RELATION_ID["moving apart"])).any()


@pytest.mark.parametrize("key", KEYS)
def test_past_box_is_an_earlier_box_of_the_same_instance(key):
    r = rec(key)
    lag = int(round(r.fps / 3))  # 333 ms
    t_of = np.repeat(np.arange(r.num_frames), r.counts)
    where = {(t, i): m for m, (t, i) in enumerate(zip(t_of.tolist(), r.instance_ids.tolist()))}
    checked = 0
    for m in range(0, len(t_of), 5):
        t, i = int(t_of[m]), int(r.instance_ids[m])
        earlier = [where[(u, i)] for u in range(max(0, t - lag), t) if (u, i) in where]
        if earlier:  # the oldest observation within 333 ms
            assert np.array_equal(r.past_boxes[m], r.boxes[earlier[0]])
            checked += 1
        else:
            assert np.array_equal(r.past_boxes[m], r.boxes[m])
    assert checked > 0
