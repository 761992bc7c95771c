"""bimanual_bench.torch: the training samples of a fold as a torch Dataset, collated into flat GraphBatch tensors."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch

from bimanual_bench import vocab
from bimanual_bench.samples import LEFT, hand_samples, keep_one_in
from bimanual_bench.torch import GraphTensors, HandSamples, graph_tensors


def test_import_bimanual_bench_does_not_import_torch():
    code = "import bimanual_bench, sys; assert 'torch' not in sys.modules, 'torch imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_samples_follow_the_papers_filters(sim_mini):
    data = HandSamples(sim_mini, 1, "train", window=10, seed=0)
    s = data.samples
    assert len(data) > 0 and (s.labels >= 0).all()
    batch = sim_mini.scene_graphs.batch(s.frames, window=10)
    assert (batch.n_edge > 0).all()  # edgeless graphs dropped
    keys = set(sim_mini.fold(1).train)
    starts = sim_mini.scene_graphs.recording_starts
    rec = np.searchsorted(starts, s.frames, side="right") - 1
    assert {sim_mini.keys[r] for r in np.unique(rec)} <= keys  # only the fold's training recordings
    # subsampling keeps about a third of idle and hold, every other action in full
    full = HandSamples(sim_mini, 1, "train", window=10, subsample=False)
    for name in ("idle", "hold"):
        a = vocab.ACTION_ID[name]
        n_full, n_sub = int((full.samples.labels == a).sum()), int((s.labels == a).sum())
        assert n_sub == -(-n_full // 3)
    other = ~np.isin(full.samples.labels, [vocab.ACTION_ID["idle"], vocab.ACTION_ID["hold"]])
    assert int(other.sum()) == int((~np.isin(s.labels, [vocab.ACTION_ID["idle"], vocab.ACTION_ID["hold"]])).sum())


def test_edgeless_samples_are_dropped_at_window_one(sim_mini):
    """With one frame of contact relations some labelled samples have no edge (at ``window=10`` every window has
    one): exactly those are dropped, the rest kept in order."""
    data = HandSamples(sim_mini, 1, "test", window=1, features="contact", subsample=False)
    labelled = hand_samples(sim_mini, sim_mini.fold(1).split("test"))
    labelled = labelled.take(labelled.labels >= 0)
    n_edge = sim_mini.scene_graphs.batch(labelled.frames, window=1, features="contact").n_edge
    edgeless = int((n_edge == 0).sum())
    assert 0 < edgeless < len(labelled)  # the boundary is exercised: some edgeless samples, not all
    assert len(data) == len(labelled) - edgeless
    assert np.array_equal(data.samples.frames, labelled.frames[n_edge > 0])
    assert np.array_equal(data.samples.hands, labelled.hands[n_edge > 0])
    assert (data.batch(data.samples).n_edge > 0).all()  # also with the left hands mirrored


def test_deterministic_for_a_seed(sim_mini):
    a, b = (HandSamples(sim_mini, 2, "validation", window=10, seed=3) for _ in range(2))
    c = HandSamples(sim_mini, 2, "validation", window=10, seed=4)
    assert np.array_equal(a.samples.frames, b.samples.frames) and np.array_equal(a.samples.hands, b.samples.hands)
    assert not (len(a) == len(c) and np.array_equal(a.samples.frames, c.samples.frames))
    first = [next(iter(d.loader(32, seed=5))) for d in (a, b)]
    assert torch.equal(first[0].labels, first[1].labels) and torch.equal(first[0].edges, first[1].edges)


def test_collate_is_the_graph_batch(sim_mini):
    data = HandSamples(sim_mini, 1, "test", window=4, features="contact", seed=0)
    items = [data[i] for i in (0, 5, len(data) - 1, len(data) // 2)]
    out = data.collate(items)
    frames = np.array([i[0] for i in items])
    hands = np.array([i[1] for i in items])
    ref = sim_mini.scene_graphs.batch(frames, window=4, mirror=hands == LEFT, features="contact")
    assert isinstance(out, GraphTensors) and out.num_graphs == 4
    assert np.array_equal(out.nodes.numpy(), ref.node_features())
    assert np.array_equal(out.edges.numpy(), ref.edge_features())
    assert np.array_equal(out.senders.numpy(), ref.senders) and np.array_equal(out.receivers.numpy(), ref.receivers)
    assert np.array_equal(out.node_graph.numpy(), ref.node_graph())
    assert out.labels.tolist() == [i[2] for i in items]
    assert out.mirrored.tolist() == (hands == LEFT).tolist()
    assert out.edge_index.shape == (2, len(ref.senders))
    # the left hands' graphs are the mirror images: hand classes swapped
    left = int(np.flatnonzero(hands == LEFT)[0]) if (hands == LEFT).any() else None
    if left is not None:
        own = sim_mini.scene_graphs.batch(frames[[left]], window=4, features="contact")
        assert not np.array_equal(data.collate([items[left]]).nodes.numpy(), own.node_features())


def test_dataloader_with_workers_gives_the_same_batches(sim_mini):
    data = HandSamples(sim_mini, 1, "validation", window=10, seed=0)
    serial = list(data.loader(256, seed=1))
    parallel = list(data.loader(256, seed=1, num_workers=2))
    assert len(serial) == len(parallel) == -(-len(data) // 256)
    for x, y in zip(serial, parallel):
        assert torch.equal(x.nodes, y.nodes) and torch.equal(x.senders, y.senders) and torch.equal(x.labels, y.labels)
    assert sum(b.num_graphs for b in serial) == len(data)


def test_graph_tensors_checks_labels(tiny):
    batch = tiny.scene_graphs.batch([3, 4], window=2)
    assert graph_tensors(batch).labels.tolist() == [-1, -1]
    with pytest.raises(ValueError, match="one per graph"):
        graph_tensors(batch, [1, 2, 3])


def test_the_reference_trainer_uses_the_same_rule():
    from baselines.graph_network import training

    assert training.keep_one_in is keep_one_in and training.hand_samples is hand_samples


def test_bad_split_and_mode(tiny):
    with pytest.raises(ValueError, match="unknown split"):
        HandSamples(tiny, 1, "dev")
    with pytest.raises(ValueError, match="unknown feature mode"):
        HandSamples(tiny, 1, features="edges")
