"""Training batches per second: :class:`bimanual_bench.torch.HandSamples` through a ``DataLoader`` beside the
reference trainer's own batch builder, on the same fold (``bimacs-sim-mini-v1``, fold 1's training recordings,
10-frame windows, batches of 512).

One round walks ``BATCHES`` batches into an empty training loop: for the reference, what its loader thread hands
the model (``make_pieces`` of a seeded random chunk of 512 samples, the paper's in-batch filtering, then
``GraphInputs.prepare`` — the quick preset's 1-step model); for the Dataset, the ``DataLoader``'s collated
:class:`~bimanual_bench.torch.GraphTensors` (already filtered: every sample counts). Both record ``samples_per_s``
(samples that reach the loop); the Dataset's row also ``ratio_vs_straightforward``: its samples/s over the
reference's (≥ 1: at least as fast; the issue's bar is ≥ 1/1.5). With the default ``--benchmark-disable`` each runs
one small batch, as a test. Run: ``python -m pytest benchmarks/test_bench_torch.py --benchmark-enable -s``.
"""

from __future__ import annotations

import numpy as np
import pytest

import bimanual_bench
from baselines.graph_network.training import hand_samples, make_pieces
from baselines.registry import experiment
from bimanual_bench.torch import HandSamples

BATCH, BATCHES = 512, 8
_RATES: dict[str, float] = {}


@pytest.fixture(scope="module")
def dataset():
    return bimanual_bench.load_dataset("bimacs-sim-mini-v1", progress=False)


@pytest.mark.parametrize("builder", ["reference_make_pieces", "torch_dataset"])
def test_bench_training_batches(benchmark, dataset, builder):
    size, count = (16, 1) if benchmark.disabled else (BATCH, BATCHES)
    fold = dataset.fold(1)
    if builder == "reference_make_pieces":
        config = experiment("reference", "quick")
        graphs, pool = dataset.scene_graphs, hand_samples(dataset, fold.train)
        rng = np.random.default_rng(0)

        def walk() -> int:
            order, n = rng.permutation(len(pool)), 0
            for k in range(count):
                chunk = pool.take(order[k * size : (k + 1) * size])
                for inputs, labels in make_pieces(graphs, chunk, config):
                    inputs.prepare(config.model.num_steps, training=True)
                    n += len(labels)
            return n

    else:
        data = HandSamples(dataset, 1, "train", window=10, seed=0)

        def walk() -> int:
            n = 0
            for k, batch in enumerate(data.loader(size, seed=0)):
                n += batch.num_graphs
                if k + 1 == count:
                    break
            return n

    samples: list[int] = []
    benchmark.pedantic(lambda: samples.append(walk()), rounds=1 if benchmark.disabled else 5, warmup_rounds=0)
    assert samples[-1] > 0
    benchmark.extra_info.update(builder=builder, samples=samples[-1])
    if benchmark.disabled or benchmark.stats is None:
        return
    rate = samples[-1] / benchmark.stats.stats.median
    _RATES[builder] = rate
    benchmark.extra_info["samples_per_s"] = round(rate, 1)
    line = f"\n{benchmark.name}: {rate:,.0f} samples/s"
    if builder == "torch_dataset" and "reference_make_pieces" in _RATES:
        ratio = rate / _RATES["reference_make_pieces"]
        benchmark.extra_info["ratio_vs_straightforward"] = round(ratio, 2)
        line += f", {ratio:.2f}x the reference trainer's batch builder"
    print(line)
