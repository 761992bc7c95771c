"""Building a training batch: 512 ten-frame windowed graphs of ~7 objects per frame.

The vectorised :class:`SceneGraphs` path is measured beside the straightforward way (a Python loop over graphs,
frames and pairs, written from the definition); compare the two as a ratio.
Run: ``python -m pytest benchmarks/test_bench_graphs.py --benchmark-enable``.
"""

from __future__ import annotations

import numpy as np
from bench_inputs import synthetic_recording

from bimanual_bench.graphs import TEMPORAL_BIT, SceneGraphs

BATCH, WINDOW = 512, 10


def _plain_batch(rec, frames):
    """The straightforward builder: loops over graphs, window frames and ordered pairs."""
    node_class, senders, receivers, bits = [], [], [], []
    for t in frames:
        window = range(max(0, t - WINDOW + 1), t + 1)
        first = {}
        for f in window:
            sl = rec.frame_slice(f)
            first[f] = len(node_class)
            node_class.extend(rec.class_ids[sl].tolist())
            masks = rec.frame_relations(f)
            n = sl.stop - sl.start
            for i in range(n):
                for j in range(n):
                    if masks[i, j]:
                        senders.append(first[f] + i)
                        receivers.append(first[f] + j)
                        bits.append(int(masks[i, j]))
            if f - 1 in first:
                prev = rec.frame_slice(f - 1)
                for i in range(n):
                    for j in range(prev.stop - prev.start):
                        if rec.instance_ids[sl.start + i] == rec.instance_ids[prev.start + j]:
                            senders.append(first[f] + i)
                            receivers.append(first[f - 1] + j)
                            bits.append(int(TEMPORAL_BIT))
    return np.array(node_class), np.array(senders), np.array(receivers), np.array(bits, dtype=np.uint16)


def _frames(graphs):
    return np.random.default_rng(1).integers(0, graphs.num_frames, size=BATCH)


def test_bench_batch_512_windows(benchmark):
    graphs = SceneGraphs([synthetic_recording()])
    frames = _frames(graphs)
    batch = benchmark(graphs.batch, frames, window=WINDOW, mirror=frames % 2 == 1)
    benchmark.extra_info.update(nodes=int(batch.n_node.sum()), edges=int(batch.n_edge.sum()))
    assert batch.num_graphs == BATCH
    assert 400 < batch.n_edge.mean() < 500  # ~480 edges per ten-frame graph of 7 objects


def test_bench_batch_512_windows_with_dense_features(benchmark):
    graphs = SceneGraphs([synthetic_recording()])
    frames = _frames(graphs)

    def build():
        batch = graphs.batch(frames, window=WINDOW)
        return batch.node_features(), batch.edge_features()

    nodes, edges = benchmark(build)
    assert nodes.shape[1] == 16 and edges.shape[1] == 16


def test_bench_batch_512_windows_plain_loops(benchmark):
    rec = synthetic_recording()
    graphs = SceneGraphs([rec])
    frames = _frames(graphs)
    node_class, senders, _, _ = benchmark.pedantic(_plain_batch, args=(rec, frames), rounds=1, iterations=1)
    fast = graphs.batch(frames, window=WINDOW)
    assert np.array_equal(node_class, fast.node_class) and len(senders) == len(fast.senders)
