"""Float32 loss curves of the paper-size graph network: the split-weight pass against the straightforward one, and
the straightforward one against itself on another thread count.

Both implementations start from the same weights (seed 0) and take 20 Adam steps (lr 1e-3) on the same 20 batches
of 16 ten-frame windows (the training benchmark's synthetic recording). The algebra is exact (in float64 the
curves agree to 1e-10: ``tests/baselines/test_baselines_fast.py``); in float32 the rounding differs, and Adam's first
steps, which move every weight by about the learning rate whatever its gradient's size, amplify it. The second
comparison shows how far the straightforward implementation drifts from itself when only the summation order of its
matrix products changes (one thread against two): the yardstick for the first.

``python tools/loss_curve_parity.py [--steps 20] [--batch 16]`` prints both per-step differences (≈6 min on 2 cores).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from bench_inputs import synthetic_recording  # noqa: E402

from baselines.graph_network import GraphInputs  # noqa: E402
from baselines.graph_network.model import adam_losses  # noqa: E402
from baselines.graph_network.training import build_model  # noqa: E402
from baselines.registry import experiment  # noqa: E402
from bimanual_bench.graphs import SceneGraphs  # noqa: E402


def batches(steps: int, size: int) -> list:
    graphs = SceneGraphs([synthetic_recording(400)])
    rng = np.random.default_rng(2)
    out = []
    for _ in range(steps):
        frames = rng.integers(10, graphs.num_frames, size=size)
        batch = graphs.batch(frames, window=10, mirror=np.arange(size) % 2 == 1)
        labels = torch.from_numpy(graphs.labels[0, frames].astype(np.int64))
        out.append((GraphInputs.from_batch(batch).prepare(10, training=True), labels))
    return out


def curve(data: list, *, straightforward: bool, threads: int) -> np.ndarray:
    """The losses of 20 Adam steps from seed 0's paper-size reference model."""
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = build_model(experiment("reference", "paper")).train()
    return adam_losses(model, data, naive=straightforward)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--batch", type=int, default=16)
    args = p.parse_args(argv)
    data = batches(args.steps, args.batch)
    fast = curve(data, straightforward=False, threads=1)
    plain = curve(data, straightforward=True, threads=1)
    plain2 = curve(data, straightforward=True, threads=2)
    print("step  loss (fast)  |fast - straightforward|  |straightforward 1 thread - 2 threads|")
    for i, (a, d1, d2) in enumerate(zip(fast, np.abs(fast - plain), np.abs(plain - plain2)), 1):
        print(f"{i:4d}  {a:11.6f}  {d1:24.2e}  {d2:38.2e}")
    print(
        f"max over {args.steps} steps: fast vs straightforward {np.abs(fast - plain).max():.2e}; "
        f"straightforward vs itself on 2 threads {np.abs(plain - plain2).max():.2e}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
