"""Mirroring is a mirror image (issue #33): the relation engine on reflected boxes gives exactly the swapped bits,
and the graphs and the environment's observations with boxes reflect the boxes by the same rule.

The reflection is written out here by hand (``_reflect``: x -> -x, so ``(x0, x1) -> (-x1, -x0)``), independently
of the implementation, so the tests on the graphs and the environment fail on v1's rule, which kept the boxes.
"""

from __future__ import annotations

import numpy as np
import pytest

from bimanual_bench import vocab
from bimanual_bench.env import BimanualActionsEnv, mirror_observation
from bimanual_bench.graphs import box_features, mirror_bits
from bimanual_bench.perception.relations import compute_relation_bits
from bimanual_bench.wrappers import Mirror

LEFT, RIGHT = vocab.RELATION_ID["left of"], vocab.RELATION_ID["right of"]
RECORDINGS = slice(None, None, 4)
"""The mini dataset's recordings the property is checked on: every 4th (18 of 72, all six subjects), every frame."""


def _reflect(boxes: np.ndarray) -> np.ndarray:
    """``(x0, x1, y0, y1, z0, z1) -> (-x1, -x0, y0, y1, z0, z1)``, by hand."""
    boxes = np.asarray(boxes, dtype=np.float64)
    return np.concatenate([-boxes[..., 1:2], -boxes[..., 0:1], boxes[..., 2:]], axis=-1)


def _padded_frames(rec) -> tuple[np.ndarray, np.ndarray]:
    """A recording's boxes and past boxes as ``[T, N_max, 6]``, NaN past each frame's own objects (absent objects
    have no relation, and a pair's relations depend only on its two boxes and their order)."""
    counts = rec.counts
    t, n = rec.num_frames, int(counts.max(initial=0))
    frame = np.repeat(np.arange(t), counts)
    slot = np.arange(len(frame)) - rec.frame_offsets[frame]
    out = np.full((2, t, max(n, 2), 6), np.nan)
    out[0, frame, slot] = rec.boxes
    out[1, frame, slot] = rec.past_boxes
    return out[0], out[1]


@pytest.mark.parametrize("mode", ["kit", "corrected"])
def test_relations_of_the_reflected_boxes_are_the_mirrored_relations(sim_mini, mode):
    """The property behind the rule, frame by frame on the mini dataset: compute_relation_bits on reflected boxes
    (past boxes too) is exactly mirror_bits of it on the boxes (*left of* <-> *right of*, everything else equal)."""
    seen = np.zeros(2, dtype=np.int64)
    for rec in sim_mini.recordings[RECORDINGS]:
        boxes, past = _padded_frames(rec)
        bits = compute_relation_bits(boxes, past, mode=mode)
        mirrored = compute_relation_bits(_reflect(boxes), _reflect(past), mode=mode)
        np.testing.assert_array_equal(mirrored, mirror_bits(bits), err_msg=rec.key)
        seen += [np.count_nonzero(bits & (1 << LEFT)), np.count_nonzero(bits & (1 << RIGHT))]
        if mode == "kit":  # and the engine is what the dataset's stored relations are
            n = rec.counts
            for t in np.flatnonzero(n >= 2)[::25]:
                np.testing.assert_array_equal(bits[t, : n[t], : n[t]], rec.frame_relations(t))
    assert (seen > 0).all(), "no left of / right of relation: the property would be vacuous"


def test_the_property_on_hand_made_boxes():
    """Two boxes side by side, then one moving toward the other: every static and dynamic relation but the lateral
    ones is unchanged by the reflection; left of becomes right of."""
    a = [-200.0, -100.0, 0.0, 50.0, -1300.0, -1200.0]
    b = [0.0, 80.0, 10.0, 40.0, -1280.0, -1250.0]
    past = np.array([[-300.0, -200.0, 0.0, 50.0, -1300.0, -1200.0], b])  # a moved 100 mm toward b
    bits = compute_relation_bits(np.array([a, b]), past)
    mirrored = compute_relation_bits(_reflect([a, b]), _reflect(past))
    bit = {name: np.uint16(1 << vocab.RELATION_ID[name]) for name in ("left of", "right of", "getting close")}
    assert bits[0, 1] & bit["left of"] and bits[0, 1] & bit["getting close"]
    assert mirrored[0, 1] == (bits[0, 1] & ~bit["left of"]) | bit["right of"]
    assert mirrored[1, 0] == (bits[1, 0] & ~bit["right of"]) | bit["left of"]


def test_mirror_boxes_by_hand():
    from bimanual_bench.graphs import mirror_boxes

    box = np.array([[-200.0, -110.0, -780.0, -690.0, -1300.0, -1210.0], [np.nan] * 6])
    out = mirror_boxes(box)
    np.testing.assert_array_equal(out[0], [110.0, 200.0, -780.0, -690.0, -1300.0, -1210.0])
    assert np.isnan(out[1]).all() and np.array_equal(mirror_boxes(out), box, equal_nan=True)
    assert box[0, 0] == -200.0  # the input is not changed
    with pytest.raises(ValueError, match=r"boxes: expected \[\.\.\., 6\]"):
        mirror_boxes(np.zeros((2, 4)))


def _graphs_and_frames(dataset, context=()):
    graphs = dataset.context_scene_graphs(context) if context else dataset.scene_graphs
    frames = np.arange(0, graphs.num_frames, 7)
    return graphs, frames


@pytest.mark.parametrize("context", [(), ("table", "head")], ids=["plain", "table+head"])
def test_mirrored_batch_reflects_boxes_and_centroids(sim_mini, context):
    graphs, frames = _graphs_and_frames(sim_mini, context)
    plain = graphs.batch(frames, window=3, features="centroids")
    mirrored = graphs.batch(frames, window=3, features="centroids", mirror=True)
    valid = np.isfinite(plain.node_box).all(axis=1)
    assert valid.any() and (plain.node_box[valid, 0] != -plain.node_box[valid, 1]).any()
    np.testing.assert_array_equal(mirrored.node_box, _reflect(plain.node_box))
    np.testing.assert_array_equal(mirrored.node_centroid, plain.node_centroid * np.float32([-1, 1, 1]))
    # the centroid features: the negation commutes with the mm -> m scaling (no offset is subtracted)
    c = plain.num_classes
    got, want = mirrored.node_features()[:, c:], plain.node_features()[:, c:]
    np.testing.assert_array_equal(got[:, 0], -want[:, 0])
    np.testing.assert_array_equal(got[:, 1:], want[:, 1:])
    np.testing.assert_array_equal(got, box_features(_reflect(plain.node_box), "centroids"))
    if context:  # the context nodes' boxes are reflected like any instance's
        ctx = plain.node_class >= 16
        np.testing.assert_array_equal(mirrored.node_box[ctx], _reflect(plain.node_box[ctx]))


def test_sizes_are_unchanged_by_the_mirror(sim_mini):
    """Side lengths do not change under a reflection: the ``sizes`` features of the mirrored view are the same under
    both rules and equal those of the unmirrored view; its boxes still are reflected."""
    graphs, frames = _graphs_and_frames(sim_mini)
    plain = graphs.batch(frames, window=3, features="sizes")
    image = graphs.batch(frames, window=3, features="sizes", mirror=True)
    legacy = graphs.batch(frames, window=3, features="sizes", mirror=True, mirroring="lateral-bits")
    c = plain.num_classes
    assert (plain.node_features()[:, c:] > 0).any()
    np.testing.assert_array_equal(image.node_features()[:, c:], plain.node_features()[:, c:])
    np.testing.assert_array_equal(image.node_features(), legacy.node_features())
    np.testing.assert_array_equal(image.node_box, _reflect(plain.node_box))
    np.testing.assert_array_equal(legacy.node_box, plain.node_box)


def test_symbolic_modes_are_the_same_under_both_rules(sim_mini):
    graphs, frames = _graphs_and_frames(sim_mini)
    for features in ("all", "contact"):
        a = graphs.batch(frames, window=3, features=features, mirror=True)
        b = graphs.batch(frames, window=3, features=features, mirror=True, mirroring="lateral-bits")
        np.testing.assert_array_equal(a.node_features(), b.node_features())
        np.testing.assert_array_equal(a.edge_bits, b.edge_bits)
    with pytest.raises(ValueError, match=r"unknown mirroring 'mirror'; expected one of \['mirror-image', 'lateral"):
        graphs.batch(frames, mirror=True, mirroring="mirror")


@pytest.mark.parametrize("context", [(), ("table",)], ids=["plain", "table"])
def test_environment_left_hand_observations_with_boxes_are_mirror_images(sim_mini, context):
    """``Mirror`` of an ``include_boxes`` environment: every frame's observation is the mirrored batch's instance
    (boxes reflected), and its box columns are the right hand's reflected, by hand; invalid rows stay zero."""
    make = dict(fold=1, split="test", window=3, include_boxes=True, context=context)
    plain, left = BimanualActionsEnv(sim_mini, **make), Mirror(BimanualActionsEnv(sim_mini, **make))
    key = plain.keys[0]
    graphs = sim_mini.context_scene_graphs(context) if context else sim_mini.scene_graphs
    a, _ = plain.reset(options={"recording": key})
    b, _ = left.reset(options={"recording": key})
    c = graphs.num_classes
    for t in range(sim_mini[key].num_frames):
        frame = graphs.frame_index(sim_mini.index(key), t)
        want = graphs.batch([frame], window=3, mirror=True, boxes=True).instance(0, include_boxes=True)
        assert all(np.array_equal(x, y) for x, y in zip(b, want, strict=True)), t
        valid = a.nodes[:, c + 6] > 0
        np.testing.assert_array_equal(b.nodes[valid, c : c + 6], _reflect(a.nodes[valid, c : c + 6]))
        assert not b.nodes[~valid, c:].any()
        np.testing.assert_array_equal(mirror_observation(b).nodes, a.nodes)  # its own inverse
        if t + 1 < sim_mini[key].num_frames:
            a, *_ = plain.step(np.zeros((2, vocab.NUM_ACTIONS), np.float32))
            b, *_ = left.step(np.zeros((2, vocab.NUM_ACTIONS), np.float32))
    assert valid.any()
    legacy = Mirror(BimanualActionsEnv(sim_mini, **make), mirroring="lateral-bits")
    a, _ = plain.reset(options={"recording": key})
    b, _ = legacy.reset(options={"recording": key})
    np.testing.assert_array_equal(b.nodes[:, c:], a.nodes[:, c:])  # v1's rule: boxes where they are


def test_mirror_observation_checks_its_input(sim_mini):
    obs, _ = BimanualActionsEnv(sim_mini, fold=1, split="test").reset()
    bad = obs._replace(nodes=np.zeros((len(obs.nodes), 20), np.float32))
    with pytest.raises(ValueError, match="observation nodes: 20 columns"):
        mirror_observation(bad)
    with pytest.raises(ValueError, match="unknown mirroring"):
        mirror_observation(obs, mirroring="none")


def test_scene_graph_passes_the_rule(sim_mini):
    from bimanual_bench.graphs import scene_graph

    rec = sim_mini.recordings[0]
    a = scene_graph(rec, 5, window=1, mirror=True, features="centroids")
    b = scene_graph(rec, 5, window=1, mirror=True, features="centroids", mirroring="lateral-bits")
    np.testing.assert_array_equal(a.node_box, _reflect(b.node_box))
