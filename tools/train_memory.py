"""Peak memory (resident set) of training one fold of the graph network on the CPU.

Runs :func:`baselines.graph_network.train` for a fold at a preset (default: the reference at ``paper`` size) for a
few iterations, everything as in ``reproduce`` (the dataset, the whole validation set built, the loader thread, the
batches in pieces of ``max_batch_edges``), and prints the process's peak resident memory. Memory does not grow with
the iterations, so a few show the peak. ``--val-batches N`` runs each validation pass on the first N batches of the
validation set only (it is still built in full): at paper size one pass over all of it takes most of an hour on
2 cores, and runs without autograd in batches of ``predict_batch``, so it is not what sets the peak.

``python tools/train_memory.py [--model reference] [--preset paper] [--fold 1] [--iterations 6] [--val-batches 2]``
"""

from __future__ import annotations

import argparse
import resource
import time

import torch

import bimanual_bench
from baselines.graph_network import training
from baselines.registry import experiment
from bimanual_bench.errors import BimanualBenchError
from bimanual_bench.splits import FOLDS


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", default="reference")
    p.add_argument("--preset", default="paper")
    p.add_argument("--fold", type=int, default=1, choices=FOLDS)
    p.add_argument("--iterations", type=int, default=6)
    p.add_argument("--val-batches", type=int, default=None, help="validation batches per check (default: all)")
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)
    try:
        config = experiment(
            args.model, args.preset, max_iterations=args.iterations, eval_every=max(1, args.iterations // 2)
        )
    except BimanualBenchError as exc:
        p.error(str(exc))
    if config.sequence is not None:
        p.error(f"{args.model} is not trained by baselines.graph_network.train; pick a graph-network model")
    torch.set_num_threads(args.threads)
    dataset = bimanual_bench.load_dataset("bimacs-sim-v1", progress=False)
    if args.val_batches is not None:
        full = training.validation_loss
        training.validation_loss = lambda model, batches: full(model, batches[: args.val_batches])
    start = time.perf_counter()
    result = training.train(dataset, dataset.fold(args.fold), config, seed=args.fold, progress=False)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"{args.model} ({args.preset}), fold {args.fold}: {result.iterations} iterations in "
        f"{time.perf_counter() - start:.0f} s, batches in pieces of at most {config.train.max_batch_edges} edges; "
        f"peak resident memory {peak_mb / 1024:.2f} GB"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
