"""GraphBatch's conversions: select, instance / instances and from_instances, on real windows.

The round trip ``from_instances([b.instance(i) ...]) == b`` is checked array by array on the tiny dataset and on
``bimacs-sim-mini-v1``, mirrored and not, with and without context nodes and boxes; ``select`` against building the
batch directly from the selected frames.
"""

from __future__ import annotations

import numpy as np
import pytest

from bimanual_bench import vocab
from bimanual_bench.data import Dataset
from bimanual_bench.env import BimanualActionsEnv, mirror_observation
from bimanual_bench.graphs import (
    BOX_FEATURE_MODES,
    FEATURE_MODES,
    GraphBatch,
    GraphInstance,
    edge_bits_of,
    edge_multi_hot,
    mirror_bits,
    mirror_classes,
)

CARRIED = ("node_class", "edge_bits", "senders", "receivers", "node_offsets", "edge_offsets", "mirrored")
"""What an observation carries (with ``mirrored`` given to from_instances): equal array by array, dtypes too."""
EVERY = (*CARRIED, "node_centroid", "node_instance", "node_age", "node_source")
CONTEXTS = [(), ("table",), ("table", "head")]
WINDOW = 4


@pytest.fixture(scope="module", params=["tiny", "sim_mini"])
def dataset(request, tiny):
    """The tiny dataset under a simulated id (so its context boxes are known), and the shipped mini dataset."""
    if request.param == "tiny":
        return Dataset("bimacs-sim-mini-v1", tiny.recordings, tiny.content_hash)
    return request.getfixturevalue("sim_mini")


def _frames(graphs, n: int = 60) -> np.ndarray:
    """Random frames plus every recording's first two (the clipped windows)."""
    rng = np.random.default_rng(n)
    starts = graphs.recording_starts[:-1]
    picked = np.concatenate([starts, starts + 1, rng.integers(0, graphs.num_frames, n)])
    return np.unique(np.minimum(picked, graphs.num_frames - 1))


def _mirror(kind: str, n: int) -> np.ndarray:
    return {"none": np.zeros(n, bool), "all": np.ones(n, bool), "alternate": np.arange(n) % 2 == 1}[kind]


def _assert_same(a: GraphBatch, b: GraphBatch, fields=EVERY) -> None:
    for name in fields:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype, name
        np.testing.assert_array_equal(x, y, err_msg=name)
    assert (a.feature_mode, a.num_classes, a.num_graphs) == (b.feature_mode, b.num_classes, b.num_graphs)


@pytest.mark.parametrize("context", CONTEXTS, ids=["plain", "table", "table+head"])
@pytest.mark.parametrize("mirror", ["none", "all", "alternate"])
@pytest.mark.parametrize("boxes", [False, True], ids=["no-boxes", "boxes"])
def test_round_trip_through_instances(dataset, context, mirror, boxes):
    graphs = dataset.context_scene_graphs(context)
    frames = _frames(graphs)
    b = graphs.batch(frames, window=WINDOW, mirror=_mirror(mirror, len(frames)), boxes=boxes)
    observations = [b.instance(i, include_boxes=boxes) for i in range(b.num_graphs)]
    assert all(isinstance(o, GraphInstance) for o in observations)
    back = GraphBatch.from_instances(observations, num_classes=b.num_classes, include_boxes=boxes, mirrored=b.mirrored)
    _assert_same(back, b, CARRIED)
    assert (back.node_instance == -1).all() and (back.node_age == -1).all() and (back.node_source == -1).all()
    if boxes:  # float32 metres in the observation: equal to float32 precision, NaN where the box is unknown
        np.testing.assert_allclose(back.node_box, b.node_box, rtol=1e-6, atol=1e-3)  # mm; float32 metres
        np.testing.assert_allclose(back.node_centroid, b.node_centroid, rtol=1e-6, atol=1e-3)
    else:
        assert back.node_box is None and np.isnan(back.node_centroid).all()
    # instances() encodes the whole batch once and slices: the same observations
    many = b.instances(include_boxes=boxes)
    assert len(many) == b.num_graphs
    for i in (0, b.num_graphs // 2, b.num_graphs - 1, -1):
        one, sliced = b.instance(i, include_boxes=boxes), many[i]
        for x, y in zip(one, sliced, strict=True):
            assert x.dtype == y.dtype and np.array_equal(x, y)


@pytest.mark.parametrize("features", [f for f in FEATURE_MODES if f != "all"])
def test_round_trip_in_every_feature_mode_and_from_the_environments_graphs(dataset, features):
    """A feature mode's batch round-trips; and the full graphs (what the environment yields) stacked with that mode
    give the mode's batch: the rule agents rely on."""
    graphs = dataset.context_scene_graphs(())
    frames = _frames(graphs)
    mirror = _mirror("alternate", len(frames))
    boxes = features in BOX_FEATURE_MODES
    b = graphs.batch(frames, window=WINDOW, mirror=mirror, features=features)
    layout = dict(features=features, include_boxes=boxes, mirrored=mirror)
    back = GraphBatch.from_instances([b.instance(i, include_boxes=boxes) for i in range(b.num_graphs)], **layout)
    _assert_same(back, b, CARRIED)
    full = graphs.batch(frames, window=WINDOW, mirror=mirror, boxes=boxes)
    filtered = GraphBatch.from_instances(list(full.instances(include_boxes=boxes)), **layout)
    _assert_same(filtered, b, CARRIED)
    np.testing.assert_allclose(filtered.node_features(), b.node_features(), rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("context", CONTEXTS, ids=["plain", "table", "table+head"])
@pytest.mark.parametrize("include_boxes", [False, True], ids=["no-boxes", "boxes"])
def test_environment_observations_are_the_batch_instances(dataset, context, include_boxes):
    """The environment serves ``instance(t)`` of its recording's batch; stacked back (with their mirror images) they
    give the batch that :class:`SceneGraphs` builds for those frames and hands."""
    env = BimanualActionsEnv(dataset, fold=1, split="test", window=WINDOW, context=context, include_boxes=include_boxes)
    key = env.keys[0]
    obs, _ = env.reset(options={"recording": key})
    seen, terminated = [obs], False
    while not terminated:
        obs, _, terminated, _, _ = env.step(np.zeros((2, vocab.NUM_ACTIONS), np.float32))
        seen.append(obs)
    seen = seen[:-1]  # the last step repeats the last frame
    graphs = dataset.context_scene_graphs(context)
    frames = graphs.frame_index(dataset.index(key), np.arange(len(seen)))
    b = graphs.batch(np.repeat(frames, 2), window=WINDOW, mirror=np.arange(2 * len(seen)) % 2 == 1, boxes=True)
    views = [v for o in seen for v in (o, mirror_observation(o))]
    back = GraphBatch.from_instances(
        views, num_classes=graphs.num_classes, include_boxes=include_boxes, mirrored=b.mirrored
    )
    _assert_same(back, b, CARRIED)
    for t in (0, len(seen) - 1):
        expected = b.instance(2 * t, include_boxes=include_boxes)
        assert all(np.array_equal(x, y) for x, y in zip(seen[t], expected, strict=True))


@pytest.mark.parametrize("context", [(), ("table", "head")], ids=["plain", "table+head"])
@pytest.mark.parametrize("features", ["all", "centroids"])
def test_select_equals_the_batch_of_the_selected_frames(dataset, context, features):
    graphs = dataset.context_scene_graphs(context)
    frames = _frames(graphs)
    mirror = _mirror("alternate", len(frames))
    rng = np.random.default_rng(3)
    b = graphs.batch(frames, window=WINDOW, mirror=mirror, features=features)

    def direct(index):
        return graphs.batch(frames[index], window=WINDOW, mirror=mirror[index], features=features)

    mask = rng.random(len(frames)) < 0.4
    mask[0] = False
    for index in (mask, np.ones(len(frames), bool), np.r_[rng.permutation(len(frames))[:9], 4, 4, 0]):
        picked, expected = b.select(index), direct(index)
        _assert_same(picked, expected)
        if features == "centroids":
            np.testing.assert_array_equal(picked.node_box, expected.node_box)
            np.testing.assert_array_equal(picked.node_features(), expected.node_features())
        else:
            assert picked.node_box is None
    empty = b.select(np.zeros(len(frames), bool))
    assert empty.num_graphs == 0 and len(empty.node_class) == 0 and len(empty.senders) == 0
    assert b.select([]).num_graphs == 0


def test_bad_arguments_are_named(tiny):
    graphs = tiny.scene_graphs
    b = graphs.batch(np.arange(6), window=3)
    with pytest.raises(ValueError, match=r"one flag per graph \(6\), got shape \(5,\)"):
        b.select(np.ones(5, bool))
    with pytest.raises(IndexError, match="graph index out of range 0..5"):
        b.select([0, 6])
    with pytest.raises(TypeError, match="bool mask or 1-D graph indices"):
        b.select(np.array([0.5]))
    with pytest.raises(IndexError, match="graph 6 out of range: the batch has 6 graphs"):
        b.instance(6)
    with pytest.raises(IndexError, match="graph 6 out of range"):
        b.instances()[6]
    with pytest.raises(ValueError, match="need the batch's node_box"):
        b.instance(0, include_boxes=True)

    good = [b.instance(i) for i in range(b.num_graphs)]
    with pytest.raises(ValueError, match=r"observation 0: nodes of shape \(\d+, 16\), expected \[n, 23\]"):
        GraphBatch.from_instances(good, include_boxes=True, features="centroids")
    with pytest.raises(ValueError, match=r"observation 1: nodes of shape \(\d+, 16\), expected \[n, 18\]"):
        wide = GraphInstance(np.eye(18, dtype=np.float32)[:3], np.zeros((0, 16), np.float32), np.zeros((0, 2), int))
        GraphBatch.from_instances([wide, good[0]], num_classes=18)
    with pytest.raises(ValueError, match="a 'sizes' batch needs the observations' boxes"):
        GraphBatch.from_instances(good, features="sizes")
    with pytest.raises(ValueError, match="unknown feature mode 'edges'"):
        GraphBatch.from_instances(good, features="edges")
    not_one_hot = GraphInstance(good[2].nodes * 2, good[2].edges, good[2].edge_links)
    with pytest.raises(ValueError, match="observation 2, node 0: not a 16-class one-hot"):
        GraphBatch.from_instances([*good[:2], not_one_hot])
    links = good[1].edge_links.copy()
    links[0, 1] = len(good[1].nodes)
    with pytest.raises(ValueError, match=r"observation 1: edge_links \[\d+, \d+\] outside its \d+ nodes"):
        GraphBatch.from_instances([good[0], GraphInstance(good[1].nodes, good[1].edges, links)])
    with pytest.raises(ValueError, match=r"observation 0: edges \(\d+, 15\) and edge_links"):
        GraphBatch.from_instances([GraphInstance(good[0].nodes, good[0].edges[:, :15], good[0].edge_links)])
    empty = GraphBatch.from_instances([])
    assert empty.num_graphs == 0 and empty.node_class.dtype == np.int8


def test_edge_bits_and_mirror_tables_are_vocabs():
    """The dense edge columns are the bits of ``vocab.EDGE_BIT``; mirroring is ``vocab.MIRROR_*`` as a permutation
    of the node one-hot's and the edge multi-hot's columns, and an involution."""
    bits = np.arange(1 << 16, dtype=np.uint16)
    dense = edge_multi_hot(bits, np.uint8)
    np.testing.assert_array_equal(dense, (bits[:, None] & np.array(vocab.EDGE_BIT)) != 0)
    np.testing.assert_array_equal(edge_bits_of(dense), bits)
    assert vocab.EDGE_BIT[vocab.TEMPORAL] == vocab.TEMPORAL_BIT and vocab.RELATION_BITS == sum(vocab.EDGE_BIT[:15])
    mirrored = edge_multi_hot(mirror_bits(bits), np.uint8)
    np.testing.assert_array_equal(mirrored[:, list(vocab.MIRROR_EDGE)], dense)
    np.testing.assert_array_equal(mirror_bits(mirror_bits(bits)), bits)
    classes = np.arange(18, dtype=np.int8)
    np.testing.assert_array_equal(mirror_classes(classes), [*vocab.MIRROR_OBJECT, 16, 17])
    assert vocab.MIRROR_OBJECT[vocab.LEFT_HAND] == vocab.RIGHT_HAND and vocab.NUM_ACTIONS == len(vocab.ACTIONS) == 14
