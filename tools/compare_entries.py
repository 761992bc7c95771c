"""Compare leaderboard entries fold by fold: does the reference beat the others on top-1 macro F1, by how much?

    python tools/compare_entries.py leaderboards/bimacs-sim-v1 --against reference \\
        --entries no-temporal,logistic,template [--against reference-cpu --entries no-temporal-cpu,...] > cmp.md

Reads each entry's ``scores.json`` (written by ``submit`` from its predictions; ``leaderboard verify`` re-scores
them) and prints a Markdown table: the pooled top-1 macro F1, its mean ± std over the six folds, each fold's value,
and for every entry the difference to the ``--against`` entry per fold and how many folds the latter wins.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def load(board: Path, name: str) -> dict:
    path = board / name / "scores.json"
    if not path.is_file():
        raise SystemExit(f"{path}: no such entry (submit it first)")
    return json.loads(path.read_text())


def per_fold(scores: dict) -> list[float]:
    folds = scores["per_fold"]
    return [folds[k]["top1_macro_f1"] for k in sorted(folds, key=int)]


def block(board: Path, against: str, entries: list[str]) -> list[str]:
    ref = load(board, against)
    ref_folds = per_fold(ref)
    lines = []
    for name in [against, *entries]:
        s = load(board, name)
        folds = per_fold(s)
        mean, std = s["top1_macro_f1_fold_mean"], s["top1_macro_f1_fold_std"]
        if name == against:
            diff = "—"
        else:
            d = [a - b for a, b in zip(ref_folds, folds)]
            wins = sum(x > 0 for x in d)
            diff = f"{sum(d) / len(d):+.3f} ({wins} of {len(d)} folds)"
        lines.append(
            f"| {name} | {s['top1_macro_f1']:.3f} | {mean:.3f} ± {std:.3f} | "
            f"{' / '.join(f'{v:.3f}' for v in folds)} | {s['f1@50']:.3f} | {diff} |"
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("board", type=Path, help="a dataset's leaderboard folder, e.g. leaderboards/bimacs-sim-v1")
    p.add_argument("--against", action="append", required=True, help="the entry the others are compared with")
    p.add_argument("--entries", action="append", required=True, help="comma-separated entries (one per --against)")
    args = p.parse_args(argv)
    if len(args.against) != len(args.entries):
        raise SystemExit("give one --entries list per --against")
    out = [
        "| entry | top-1 macro F1 | fold mean ± std | folds 1-6 | F1@50 | its block's first row minus this one: mean "
        "(folds it wins) |",
        "|---|---|---|---|---|---|",
    ]
    for against, entries in zip(args.against, args.entries):
        out += block(args.board, against, [e.strip() for e in entries.split(",") if e.strip()])
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
