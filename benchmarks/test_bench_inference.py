"""Graph-network inference at paper size (2 × 256, 10 steps, 10-frame windows of 7 objects): split-weight pass in
float32 and bfloat16 against the straightforward implementation (concatenate, then ``Linear``), same weights.

- online: one frame, both hands (the window graph and its mirror image as one batch of two graphs), from the
  benchmark's ``GraphBatch`` to the softmax scores — what the agent does per frame;
- batched: a chunk of frames, both hands, as prediction over a fold does it.

Run ``python -m pytest benchmarks/test_bench_inference.py --benchmark-enable -s``: each benchmark records its
throughput (``frames_per_s``) and, after the straightforward one of its group, ``ratio_vs_straightforward`` (of the
medians) in ``extra_info`` and prints it; the straightforward benchmarks run first, in the same session, so the ratios
are side by side. With the default ``--benchmark-disable`` each runs once on a smaller input, as a test.

Set ``OMP_WAIT_POLICY=PASSIVE`` on a shared machine (``tools/benchmark_table.py`` and the CLI do): with OpenMP's
default spin-waiting and other work on the cores, a one-frame call was measured 30x slower with two threads.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from bench_inputs import synthetic_recording

from baselines.graph_network import GraphInputs
from baselines.graph_network.training import build_model
from baselines.registry import experiment
from bimanual_bench.graphs import SceneGraphs

BATCH_FRAMES = 32  # frames per batched call (64 graphs)
_MEDIANS: dict[str, float] = {}  # "group/implementation" -> median seconds per frame


@pytest.fixture(scope="module")
def setup():
    graphs = SceneGraphs([synthetic_recording(400)])
    torch.manual_seed(0)
    model = build_model(experiment("reference", "paper")).eval()
    return graphs, model


def _both_hands(graphs, frames: np.ndarray):
    """The benchmark's batch of both hands of ``frames``: each window graph, then its mirror image."""
    frames = np.repeat(frames, 2)
    return graphs.batch(frames, window=10, mirror=np.arange(len(frames)) % 2 == 1)


def _scorer(model, implementation: str):
    """``batch -> softmax scores [graphs, 14]`` of an implementation (the fast ones' weights prepared once)."""
    if implementation == "straightforward":
        run = lambda g: model(g, naive=True)  # noqa: E731
    else:
        run = model.inference(torch.bfloat16 if implementation == "reduced" else torch.float32)

    @torch.no_grad()
    def score(batch) -> torch.Tensor:
        return torch.softmax(run(GraphInputs.from_batch(batch))[-1], -1)

    return score


def _record(benchmark, group: str, implementation: str, frames: int, edges: int) -> None:
    benchmark.extra_info.update(group=group, implementation=implementation, frames=frames, edges_per_graph=edges)
    if benchmark.disabled or benchmark.stats is None:
        return
    median = benchmark.stats.stats.median / frames
    _MEDIANS[f"{group}/{implementation}"] = median
    benchmark.extra_info["frames_per_s"] = round(1.0 / median, 1)
    line = f"\n{benchmark.name}: {median * 1e3:.2f} ms per frame (median), {1 / median:.1f} frames/s"
    base = _MEDIANS.get(f"{group}/straightforward")
    if base is not None and implementation != "straightforward":
        benchmark.extra_info["ratio_vs_straightforward"] = round(base / median, 2)
        line += f", {base / median:.2f}x the straightforward implementation"
    print(line)


@pytest.fixture(scope="module")
def online(setup):
    """24 frames' batches of both hands, and the straightforward scores of the first."""
    graphs, model = setup
    batches = [_both_hands(graphs, np.array([t])) for t in np.arange(10, graphs.num_frames, 13)[:24]]
    return batches, _scorer(model, "straightforward")(batches[0])


@pytest.mark.parametrize("implementation", ["straightforward", "fast", "reduced"])
def test_bench_online_both_hands(benchmark, setup, online, implementation):
    _, model = setup
    batches, reference = online
    score = _scorer(model, implementation)
    state = {"i": 0}

    def one_frame():
        batch = batches[state["i"] % len(batches)]
        state["i"] += 1
        return score(batch)

    first = score(batches[0])
    tolerance = 1e-4 if implementation != "reduced" else 0.05
    assert first.shape == (2, 14) and float((first - reference).abs().max()) < tolerance
    rounds = 5 if implementation == "straightforward" else 20
    benchmark.pedantic(one_frame, rounds=rounds, iterations=1, warmup_rounds=1)
    _record(benchmark, "online", implementation, 1, int(np.mean([b.n_edge.mean() for b in batches])))


@pytest.mark.parametrize("implementation", ["straightforward", "fast", "reduced"])
def test_bench_batched_frames(benchmark, setup, implementation):
    graphs, model = setup
    n = 2 if benchmark.disabled else BATCH_FRAMES
    batch = _both_hands(graphs, np.linspace(10, graphs.num_frames - 1, n).astype(int))
    probs = benchmark.pedantic(_scorer(model, implementation), args=(batch,), rounds=3, iterations=1, warmup_rounds=1)
    assert probs.shape == (2 * n, 14)
    np.testing.assert_allclose(probs.sum(-1).numpy(), 1.0, atol=1e-4)
    _record(benchmark, "batched", implementation, n, int(batch.n_edge.mean()))
