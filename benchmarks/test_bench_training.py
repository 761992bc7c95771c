"""Graph-network training throughput at paper size (2 × 256, 10 steps): the split-weight pass against the
straightforward implementation (concatenate, then ``Linear``), from the same seed on the same batch.

One round is one training step (forward of every processing step, the mean cross-entropy over the step outputs,
backward, fused Adam) on a batch of 10-frame windows of 7 objects (``bench_inputs.synthetic_recording``); the batch's
inputs are built beforehand, as the training loop's loader thread does. Run
``python -m pytest benchmarks/test_bench_training.py --benchmark-enable -s``: each benchmark records ``samples_per_s``
and the loss of every round (``losses``: both start from the same weights, so the curves can be compared); the fast
one also ``ratio_vs_straightforward`` and ``max_loss_diff``, and prints them. With the default
``--benchmark-disable`` each runs one step on a smaller batch, as a test.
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

BATCH = 16
_RESULTS: dict[str, dict] = {}  # implementation -> {"median": seconds per sample, "losses": [...]}


@pytest.fixture(scope="module")
def graphs():
    return SceneGraphs([synthetic_recording(400)])


@pytest.mark.parametrize("implementation", ["straightforward", "fast"])
def test_bench_training_step_paper(benchmark, graphs, implementation):
    n = 2 if benchmark.disabled else BATCH
    frames = np.random.default_rng(2).integers(10, graphs.num_frames, size=n)
    batch = graphs.batch(frames, window=10, mirror=np.arange(n) % 2 == 1)
    inputs = GraphInputs.from_batch(batch).prepare(10, training=True)
    labels = torch.from_numpy(graphs.labels[0, frames].astype(np.int64))
    torch.manual_seed(0)
    model = build_model(experiment("reference", "paper"))
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, fused=True)
    losses: list[float] = []

    def step() -> float:
        loss = training_loss(model(inputs, naive=implementation == "straightforward"), labels)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
        return losses[-1]

    benchmark.pedantic(step, rounds=3, iterations=1, warmup_rounds=1)
    assert np.all(np.isfinite(losses))
    benchmark.extra_info.update(implementation=implementation, samples=n, edges=int(batch.n_edge.sum()), losses=losses)
    other = _RESULTS.get("straightforward")
    if other is not None and implementation == "fast":
        diff = float(np.abs(np.array(losses) - other["losses"][: len(losses)]).max())
        benchmark.extra_info["max_loss_diff"] = diff
        assert abs(losses[0] - other["losses"][0]) < 1e-4  # the same first loss: same weights, same batch
    if benchmark.disabled or benchmark.stats is None:
        _RESULTS[implementation] = {"losses": losses}
        return
    median = benchmark.stats.stats.median / n
    _RESULTS[implementation] = {"median": median, "losses": losses}
    benchmark.extra_info["samples_per_s"] = round(1.0 / median, 2)
    line = f"\n{benchmark.name}: {n} samples, {1 / median:.2f} samples/s (median step {median * n:.2f} s)"
    if other is not None and "median" in other and implementation == "fast":
        benchmark.extra_info["ratio_vs_straightforward"] = round(other["median"] / median, 2)
        line += f", {other['median'] / median:.2f}x the straightforward implementation"
        line += f"; losses {np.round(losses, 6).tolist()} vs {np.round(other['losses'], 6).tolist()}"
    print(line)
