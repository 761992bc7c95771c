"""bimanual_bench.pyg: GraphBatch <-> torch_geometric Batch round trips on real windows, per graph."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch_geometric")
import torch  # noqa: E402
from torch_geometric.data import Batch, Data  # noqa: E402

from bimanual_bench.env import mirror_observation  # noqa: E402
from bimanual_bench.graphs import GraphBatch  # noqa: E402
from bimanual_bench.pyg import from_pyg, to_data, to_pyg  # noqa: E402
from bimanual_bench.torch import HandSamples  # noqa: E402


def _frames(dataset, n=12, seed=0):
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(dataset.scene_graphs.num_frames, size=n, replace=False))


def _same_graphs(pyg_batch, batch: GraphBatch):
    """Graph by graph: the same node features, edges (sender, receiver) and edge attributes."""
    assert pyg_batch.num_graphs == batch.num_graphs
    x, e = batch.node_features(), batch.edge_features()
    for g in range(batch.num_graphs):
        d = pyg_batch.get_example(g)
        n0, n1 = batch.node_offsets[g : g + 2]
        e0, e1 = batch.edge_offsets[g : g + 2]
        assert np.array_equal(d.x.numpy(), x[n0:n1])
        links = np.stack([batch.senders[e0:e1], batch.receivers[e0:e1]]) - n0
        assert np.array_equal(d.edge_index.numpy(), links)
        assert np.array_equal(d.edge_attr.numpy(), e[e0:e1])
        assert bool(d.mirrored) == bool(batch.mirrored[g])


@pytest.mark.parametrize("window", [1, 10])
def test_round_trip_on_sim_windows(sim_mini, window):
    frames = _frames(sim_mini)
    mirror = np.arange(len(frames)) % 2 == 1  # both views: the left hands' mirrored
    batch = sim_mini.scene_graphs.batch(frames, window=window, mirror=mirror)
    pb = to_pyg(batch, labels=np.arange(len(frames)))
    assert isinstance(pb, Batch) and pb.y.tolist() == list(range(len(frames)))
    assert torch.equal(pb.batch, torch.from_numpy(batch.node_graph()))
    assert pb.ptr.tolist() == batch.node_offsets.tolist()
    _same_graphs(pb, batch)
    # the same as PyG's own collation of the per-graph Data
    ref = Batch.from_data_list(pb.to_data_list())
    for name in ("x", "edge_index", "edge_attr", "y", "batch", "ptr"):
        assert torch.equal(getattr(ref, name), getattr(pb, name)), name
    back = from_pyg(pb)
    for name in ("node_class", "edge_bits", "senders", "receivers", "node_offsets", "edge_offsets", "mirrored"):
        assert np.array_equal(getattr(back, name), getattr(batch, name)), name


def test_round_trip_on_tiny_with_a_feature_mode(tiny):
    frames = _frames(tiny, n=8, seed=1)
    batch = tiny.scene_graphs.batch(frames, window=3, mirror=True, features="contact")
    pb = to_pyg(batch)
    assert "y" not in pb
    _same_graphs(pb, batch)
    back = from_pyg(pb, features="contact")
    assert np.array_equal(back.edge_bits, batch.edge_bits) and back.mirrored.all()


def test_hand_samples_batches_convert(sim_mini):
    data = HandSamples(sim_mini, 1, "validation", window=10, seed=0)
    t = next(iter(data.loader(16, seed=0)))
    pb = to_pyg(t)
    assert pb.num_graphs == 16 and torch.equal(pb.y, t.labels)
    assert torch.equal(pb.x, t.nodes) and torch.equal(pb.edge_index, t.edge_index)


def test_observation_as_data(sim_mini):
    frames = _frames(sim_mini, n=2)
    batch = sim_mini.scene_graphs.batch(frames, window=10)
    obs = batch.instance(1)
    d = to_data(obs)
    assert isinstance(d, Data)
    _same_graphs(Batch.from_data_list([d]), batch.select([1]))
    left = to_data(mirror_observation(obs), mirrored=True)  # the left hand's view online = the mirrored window
    _same_graphs(Batch.from_data_list([left]), sim_mini.scene_graphs.batch(frames[1:], window=10, mirror=True))


def test_from_pyg_names_what_is_wrong(tiny):
    pb = to_pyg(tiny.scene_graphs.batch([2, 3], window=2, features="centroids"))
    with pytest.raises(ValueError, match="box feature modes"):
        from_pyg(pb)
    with pytest.raises(ValueError, match="no 'edge_attr'"):
        from_pyg(Data(x=torch.zeros(2, 16), edge_index=torch.zeros(2, 0, dtype=torch.long)))
