"""The graph network's cost: one training step and one prediction pass, at the quick preset's size.

Inputs are 512 ten-frame windows of ~7 objects per frame (``bench_inputs.synthetic_recording``: ~440 edges per
window, denser than the simulator's ~370). Run: ``python -m pytest benchmarks/test_bench_baselines.py
--benchmark-enable``; by default (``--benchmark-disable``) each runs once as a test.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from bench_inputs import synthetic_recording

from baselines.graph_network import GraphInputs, training_loss
from baselines.graph_network.training import build_model
from baselines.registry import experiment
from bimanual_bench.graphs import SceneGraphs

BATCH = 512


@pytest.fixture(scope="module")
def setup():
    graphs = SceneGraphs([synthetic_recording()])
    frames = np.random.default_rng(2).integers(0, graphs.num_frames, size=BATCH)
    config = experiment("reference", "quick")
    batch = graphs.batch(frames, window=config.model.window, mirror=frames % 2 == 1)
    labels = torch.from_numpy(graphs.labels[0, frames].astype(np.int64))
    return graphs, frames, config, batch, labels


def test_bench_training_step_quick(benchmark, setup):
    graphs, frames, config, batch, labels = setup
    torch.manual_seed(0)
    model = build_model(config)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)

    def step():
        inputs = GraphInputs.from_batch(graphs.batch(frames, window=config.model.window, mirror=frames % 2 == 1))
        loss = training_loss(model(inputs), labels)
        opt.zero_grad()
        loss.backward()
        opt.step()
        return float(loss.detach())

    loss = benchmark(step)
    benchmark.extra_info.update(edges=int(batch.n_edge.sum()), samples=BATCH)
    assert np.isfinite(loss)


def test_bench_prediction_quick(benchmark, setup):
    graphs, frames, config, batch, _ = setup
    torch.manual_seed(0)
    model = build_model(config).eval()

    @torch.no_grad()
    def run():
        inputs = GraphInputs.from_batch(graphs.batch(frames, window=config.model.window, mirror=frames % 2 == 1))
        return torch.softmax(model(inputs, steps_out="last")[-1], -1)

    probs = benchmark(run)
    assert probs.shape == (BATCH, 14)


def test_bench_paper_size_forward_4_windows(benchmark, setup):
    graphs, frames, _, _, _ = setup
    config = experiment("reference", "paper")
    torch.manual_seed(0)
    model = build_model(config).eval()
    inputs = GraphInputs.from_batch(graphs.batch(frames[:4], window=10))
    with torch.no_grad():
        out = benchmark.pedantic(model, args=(inputs,), rounds=1, iterations=1)
    assert out.shape == (10, 4, 14)
