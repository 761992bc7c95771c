"""Scene graphs: a hand-checked example, mirroring, feature modes, and parity with a plain-loop builder."""

from __future__ import annotations

import numpy as np
import pytest
from builders import RELATION_BIT, make_recording

from bimanual_bench import vocab
from bimanual_bench.graphs import (
    TEMPORAL_BIT,
    SceneGraphs,
    mirror_bits,
    mirror_classes,
    scene_graph,
)

B = RELATION_BIT
T = int(TEMPORAL_BIT)
HAND, BOWL, WHISK = "RightHand_1", "bowl_2", "whisk_3"


@pytest.fixture
def three_frames():
    """3 frames of the same 3 instances; frame 2 lists them in another order."""
    frames = [[HAND, BOWL, WHISK], [HAND, BOWL, WHISK], [WHISK, HAND, BOWL]]
    relations = [
        {(0, 1): ["left of"], (1, 0): ["right of"], (1, 2): ["contact"], (2, 1): ["contact"]},
        {
            (0, 1): ["left of"],
            (1, 0): ["right of"],
            (0, 2): ["contact", "moving together"],
            (2, 0): ["contact", "moving together"],
            (1, 2): ["above"],
            (2, 1): ["below"],
        },
        {
            (0, 1): ["contact"],
            (1, 0): ["contact"],
            (1, 2): ["left of", "above"],
            (2, 1): ["right of", "below"],
        },
    ]
    return make_recording(frames, relations)


def test_hand_checked_window(three_frames):
    g = scene_graph(three_frames, 2, window=10)
    assert g.num_graphs == 1
    # 3 frames x 3 nodes, oldest frame first.
    assert g.n_node.tolist() == [9]
    assert g.node_class.tolist() == [15, 0, 4, 15, 0, 4, 4, 15, 0]
    assert g.node_age.tolist() == [2, 2, 2, 1, 1, 1, 0, 0, 0]
    # 4 + 6 + 4 spatial edges and 3 + 3 temporal edges.
    assert g.n_edge.tolist() == [20]
    edges = list(zip(g.senders.tolist(), g.receivers.tolist(), g.edge_bits.tolist()))
    assert edges == [
        # frame 0 (nodes 0..2)
        (0, 1, B["left of"]),
        (1, 0, B["right of"]),
        (1, 2, B["contact"]),
        (2, 1, B["contact"]),
        # frame 1 (nodes 3..5)
        (3, 4, B["left of"]),
        (3, 5, B["contact"] | B["moving together"]),
        (4, 3, B["right of"]),
        (4, 5, B["above"]),
        (5, 3, B["contact"] | B["moving together"]),
        (5, 4, B["below"]),
        # temporal frame 1 -> frame 0, current -> past, same instance
        (3, 0, T),
        (4, 1, T),
        (5, 2, T),
        # frame 2 (nodes 6..8: whisk, hand, bowl)
        (6, 7, B["contact"]),
        (7, 6, B["contact"]),
        (7, 8, B["left of"] | B["above"]),
        (8, 7, B["right of"] | B["below"]),
        # temporal frame 2 -> frame 1 by instance, not by list position
        (6, 5, T),
        (7, 3, T),
        (8, 4, T),
    ]


def test_window_clipped_at_recording_start_and_single_frame(three_frames):
    first = scene_graph(three_frames, 0, window=10)
    assert (first.n_node.tolist(), first.n_edge.tolist()) == ([3], [4])
    assert not (first.edge_bits & T).any()
    single = scene_graph(three_frames, 2, window=1)
    assert (single.n_node.tolist(), single.n_edge.tolist()) == ([3], [4])
    two = scene_graph(three_frames, 2, window=2)
    assert (two.n_node.tolist(), two.n_edge.tolist()) == ([6], [13])


def test_mirrored_view(three_frames):
    plain = scene_graph(three_frames, 2, window=10)
    mirrored = scene_graph(three_frames, 2, window=10, mirror=True)
    assert mirrored.node_class.tolist() == [14, 0, 4, 14, 0, 4, 4, 14, 0]
    assert mirrored.senders.tolist() == plain.senders.tolist()
    assert mirrored.edge_bits[0] == B["right of"] and mirrored.edge_bits[1] == B["left of"]
    assert mirrored.edge_bits[15] == B["right of"] | B["above"]
    assert mirrored.edge_bits[16] == B["left of"] | B["below"]
    # contact, dynamic and temporal bits unchanged
    keep = ~np.uint16(B["left of"] | B["right of"])
    assert np.array_equal(mirrored.edge_bits & keep, plain.edge_bits & keep)
    assert mirrored.mirrored.tolist() == [True]


def test_mirror_helpers():
    assert mirror_classes(np.array([0, 13, 14, 15], dtype=np.int8)).tolist() == [0, 13, 15, 14]
    bits = np.array([B["left of"], B["right of"], B["left of"] | B["right of"] | B["contact"], T], dtype=np.uint16)
    assert mirror_bits(bits).tolist() == [B["right of"], B["left of"], bits[2], T]
    assert np.array_equal(mirror_bits(mirror_bits(bits)), bits)


def test_feature_modes(three_frames):
    contact = scene_graph(three_frames, 2, window=10, features="contact")
    # contact edges: frame 0 bowl<->whisk, frame 1 hand<->whisk, frame 2 whisk<->hand; plus 6 temporal
    assert contact.n_edge.tolist() == [12]
    assert set(contact.edge_bits.tolist()) == {B["contact"], T}
    centroids = scene_graph(three_frames, 2, window=10, features="centroids")
    assert centroids.n_edge.tolist() == [6]
    assert set(centroids.edge_bits.tolist()) == {T}
    feats = centroids.node_features()
    assert feats.shape == (9, 19)
    assert np.allclose(feats[:, 16:], [0.005, 0.005, -1.005])
    assert scene_graph(three_frames, 2, window=10).node_features().shape == (9, 16)
    with pytest.raises(ValueError, match="unknown feature mode"):
        scene_graph(three_frames, 2, features="extents")


def test_sizes_mode_carries_box_side_lengths_and_only_temporal_edges():
    """The released code's centroid variant: the same edges as ``centroids``, nodes carry (x1-x0, y1-y0, z1-z0) m."""
    frames = [[HAND, BOWL], [HAND, BOWL]]
    relations = [{(0, 1): ["contact"], (1, 0): ["contact"]}, {(0, 1): ["left of"], (1, 0): ["right of"]}]
    boxes = np.array(
        [
            [0.0, 80.0, 10.0, 30.0, -1000.0, -950.0],  # frame 0 hand: 80 x 20 x 50 mm
            [100.0, 250.0, 0.0, 150.0, -1010.0, -940.0],  # frame 0 bowl: 150 x 150 x 70 mm
            [np.nan, 80.0, 10.0, 30.0, -1000.0, -950.0],  # frame 1 hand: box unknown
            [100.0, 260.0, 0.0, 150.0, -1010.0, -940.0],  # frame 1 bowl: 160 x 150 x 70 mm
        ]
    )
    rec = make_recording(frames, relations, boxes=boxes)
    sizes, centroids = (
        scene_graph(rec, 1, window=10, features="sizes"),
        scene_graph(rec, 1, window=10, features="centroids"),
    )
    assert sizes.edge_bits.tolist() == centroids.edge_bits.tolist() == [T, T]
    assert sizes.senders.tolist() == centroids.senders.tolist()
    feats = sizes.node_features()
    assert feats.shape == (4, 19) and sizes.node_feature_size == 19
    assert np.allclose(feats[:, 16:], [[0.08, 0.02, 0.05], [0.15, 0.15, 0.07], [0, 0, 0], [0.16, 0.15, 0.07]])
    assert np.array_equal(feats[:, :16], centroids.node_features()[:, :16])
    assert np.allclose(centroids.node_features()[1, 16:], [0.175, 0.075, -0.975])


def test_dense_features(three_frames):
    g = scene_graph(three_frames, 1, window=1)
    nodes = g.node_features()
    assert nodes.sum(axis=1).tolist() == [1, 1, 1]
    assert nodes[0, vocab.RIGHT_HAND] == 1 and nodes[2, vocab.OBJECT_ID["whisk"]] == 1
    edges = g.edge_features()
    assert edges.shape == (6, 16)
    assert edges[1].nonzero()[0].tolist() == [
        vocab.RELATION_ID["contact"],
        vocab.RELATION_ID["moving together"],
    ]


def test_batch_of_many_matches_single_graphs(three_frames):
    other = make_recording(
        [[BOWL, HAND], [HAND]],
        [{(0, 1): ["below"], (1, 0): ["above"]}, {}],
        key="subject_2/task_1_k_cooking/take_3",
    )
    graphs = SceneGraphs([three_frames, other])
    frames = [graphs.frame_index(0, 2), graphs.frame_index(1, 1), graphs.frame_index(0, 0)]
    batch = graphs.batch(frames, window=10, mirror=[False, True, False])
    assert batch.n_node.tolist() == [9, 3, 3]
    # the other recording's frame 1: its own 2 frames only; HAND links back to HAND (no edge across recordings)
    assert batch.n_edge.tolist() == [20, 3, 4]
    lo, hi = batch.edge_offsets[1], batch.edge_offsets[2]
    assert batch.senders[lo:hi].tolist() == [9, 10, 11] and batch.receivers[lo:hi].tolist() == [10, 9, 10]
    assert batch.edge_bits[lo:hi].tolist() == [B["below"], B["above"], T]
    assert batch.node_class[9:12].tolist() == [0, 14, 14]
    assert batch.edge_graph().tolist() == [0] * 20 + [1] * 3 + [2] * 4
    assert batch.node_graph().tolist() == [0] * 9 + [1] * 3 + [2] * 3


def _reference_graph(rec, t, window, mirror, features):
    """Plain-loop scene graph straight from the definition (independent of SceneGraphs)."""
    keep = {"all": 0xFFFF, "contact": B["contact"] | T, "centroids": T}[features]
    nodes, edges, first_node = [], [], []
    frames = list(range(max(0, t - window + 1), t + 1))
    for k, f in enumerate(frames):
        sl = rec.frame_slice(f)
        first_node.append(len(nodes))
        n = sl.stop - sl.start
        for i in range(n):
            c = int(rec.class_ids[sl.start + i])
            if mirror and c in (vocab.LEFT_HAND, vocab.RIGHT_HAND):
                c = vocab.LEFT_HAND + vocab.RIGHT_HAND - c
            nodes.append(c)
        masks = rec.frame_relations(f)
        for i in range(n):
            for j in range(n):
                bits = int(masks[i, j]) & keep
                if mirror:
                    left, right = bits & B["left of"], bits & B["right of"]
                    bits = bits & ~(B["left of"] | B["right of"])
                    bits |= (B["right of"] if left else 0) | (B["left of"] if right else 0)
                if bits:
                    edges.append((first_node[k] + i, first_node[k] + j, bits))
        if k > 0:
            prev = rec.frame_slice(frames[k - 1])
            for i in range(n):
                for j in range(prev.stop - prev.start):
                    if rec.instance_ids[sl.start + i] == rec.instance_ids[prev.start + j]:
                        edges.append((first_node[k] + i, first_node[k - 1] + j, T))
    return nodes, edges


def _random_recording(rng, key):
    pool = [f"{vocab.OBJECTS[c]}_{i}" for i, c in enumerate(rng.integers(0, 16, size=9))]
    frames, relations = [], []
    for _ in range(int(rng.integers(1, 14))):
        objs = list(rng.choice(pool, size=int(rng.integers(0, 6)), replace=False))
        n = len(objs)
        rel = {}
        for i in range(n):
            for j in range(n):
                if i != j and rng.random() < 0.6:
                    rel[(i, j)] = list(rng.choice(vocab.RELATIONS, size=int(rng.integers(1, 4)), replace=False))
        frames.append(objs)
        relations.append(rel)
    return make_recording(frames, relations, key=key)


@pytest.mark.parametrize("seed", range(6))
def test_parity_with_plain_loop_builder(seed):
    rng = np.random.default_rng(seed)
    recs = [_random_recording(rng, f"subject_{s}/task_2_k_cooking_with_bowls/take_0") for s in range(1, 4)]
    graphs = SceneGraphs(recs)
    samples = [(r, t) for r, rec in enumerate(recs) for t in range(rec.num_frames)]
    for window in (1, 3, 10):
        for features in ("all", "contact", "centroids"):
            mirror = rng.random(len(samples)) < 0.5
            frames = [graphs.frame_index(r, t) for r, t in samples]
            batch = graphs.batch(frames, window=window, mirror=mirror, features=features)
            for g, ((r, t), m) in enumerate(zip(samples, mirror)):
                nodes, edges = _reference_graph(recs[r], t, window, bool(m), features)
                n0, n1 = batch.node_offsets[g], batch.node_offsets[g + 1]
                e0, e1 = batch.edge_offsets[g], batch.edge_offsets[g + 1]
                assert batch.node_class[n0:n1].tolist() == nodes
                got = sorted(
                    zip(
                        (batch.senders[e0:e1] - n0).tolist(),
                        (batch.receivers[e0:e1] - n0).tolist(),
                        batch.edge_bits[e0:e1].tolist(),
                    )
                )
                assert got == sorted(edges)


def test_bad_arguments(three_frames):
    graphs = SceneGraphs([three_frames])
    with pytest.raises(IndexError, match="frame out of range"):
        graphs.frame_index(0, 3)
    with pytest.raises(IndexError):
        graphs.batch([5])
    with pytest.raises(ValueError, match="window"):
        graphs.batch([0], window=0)
    with pytest.raises(ValueError, match="at least one recording"):
        SceneGraphs([])
