"""Re-reduce a leaderboard entry's stored top-3 ids from the full scores it was made from, under the scorer's current
tie rule (#28: a 2nd/3rd place tied with the 4th holds no action, :data:`~bimanual_bench.predictions.
NO_ACTION`), then ``bimanual-bench leaderboard rescore`` rewrites its scores.

    python tools/retop3.py leaderboards/bimacs-sim-v2/contact RUN_DIR/seed_0/models/contact [RUN_DIR/seed_1/...]

Each run folder holds ``fold_<k>/predictions.npz`` (full scores, as ``reproduce`` writes them), in the order of the
entry's ``predictions.npz``, ``predictions.2.npz``, ...; every place that is not tied must equal the stored id (the
files are the entry's own source), or nothing is written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from bimanual_bench import load_dataset
from bimanual_bench.leaderboard.entries import _npz_bytes
from bimanual_bench.leaderboard.runs import run_file
from bimanual_bench.predictions import NO_ACTION, compact_from_scores, load_predictions, read_predictions


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("entry", type=Path)
    p.add_argument("runs", type=Path, nargs="+")
    args = p.parse_args(argv)
    dataset = load_dataset(args.entry.parent.name, progress=False)
    out = {}
    for i, run in enumerate(args.runs):
        full = {}
        for fold_file in sorted(run.glob("fold_*/predictions.npz")):
            full |= load_predictions(fold_file)
        stored = read_predictions(args.entry / run_file(i), dataset)
        fresh = compact_from_scores(full, dataset)
        kept = fresh.top3 != NO_ACTION
        if not (np.array_equal(fresh.frame, stored.frame) and np.array_equal(fresh.top3[kept], stored.top3[kept])):
            print(f"{run}: not the source of {args.entry / run_file(i)} (ids differ outside ties)", file=sys.stderr)
            return 1
        out[args.entry / run_file(i)] = _npz_bytes(fresh)
        print(f"{args.entry / run_file(i)}: {int((~kept).sum())} tied places now hold no action")
    for path, data in out.items():
        path.write_bytes(data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
