"""Compare leaderboard entries: does the reference beat the others on top-1 macro F1, by how much, significantly?

    python tools/compare_entries.py leaderboards/bimacs-sim-v1 --against reference \\
        --entries no-temporal,logistic,template [--against reference-cpu --entries no-temporal-cpu,...] > cmp.md

Reads each entry's ``scores.json`` (written by ``submit`` from its predictions; ``leaderboard verify`` re-scores
them) and prints a Markdown table: the pooled top-1 macro F1 (mean ± std over seeds for an entry of several), its
95 % bootstrap interval over recordings, its mean ± std over the six folds, each fold's value, the difference to the
``--against`` entry per fold and how many folds the latter wins, and the paired bootstrap test of that difference
(:mod:`bimanual_bench.scoring.bootstrap`: the same resampled recordings for both entries). An entry stored before
intervals existed has no ``bootstrap`` block; its interval is computed here from its predictions (the dataset is
loaded for it), exactly as ``submit`` would store it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from bimanual_bench.leaderboard.runs import entry_bootstrap, n_runs
from bimanual_bench.scoring.bootstrap import comparable, paired_test

_DATASETS: dict = {}


def load(board: Path, name: str) -> dict:
    """An entry's ``scores.json``, with its ``bootstrap`` block (computed from its predictions when not stored)."""
    path = board / name / "scores.json"
    if not path.is_file():
        raise SystemExit(f"{path}: no such entry (submit it first)")
    scores = json.loads(path.read_text())
    if not isinstance(scores.get("bootstrap"), dict):
        import bimanual_bench

        dataset_id = scores["dataset"]
        if dataset_id not in _DATASETS:
            _DATASETS[dataset_id] = bimanual_bench.load_dataset(dataset_id, progress=False)
        scores["bootstrap"] = entry_bootstrap(board / name, _DATASETS[dataset_id])
    return scores


def per_fold(scores: dict) -> list[float]:
    folds = scores["per_fold"] if "per_fold" in scores else _mean_folds(scores["seed_runs"])
    return [folds[k]["top1_macro_f1"] for k in sorted(folds, key=int)]


def _mean_folds(runs: list[dict]) -> dict:
    """Each fold's top-1 macro F1, averaged over an entry's runs."""
    return {
        k: {"top1_macro_f1": sum(r["per_fold"][k]["top1_macro_f1"] for r in runs) / len(runs)}
        for k in runs[0]["per_fold"]
    }


def headline(s: dict) -> str:
    if n_runs(s) > 1:
        return f"{s['top1_macro_f1']:.3f} ± {s['top1_macro_f1_seed_std']:.3f}"
    return f"{s['top1_macro_f1']:.3f}"


def paired(ref: dict, s: dict) -> str:
    """``ref`` minus ``s`` by the paired bootstrap: the difference, its 95 % interval, significant or not."""
    a, b = ref["bootstrap"], s["bootstrap"]
    if not comparable(a, b) or ref["content_hash"] != s["content_hash"]:
        return "not comparable (other draws or dataset)"
    t = paired_test(a["replicates"], b["replicates"])
    verdict = "significant" if t["significant"] else "not significant"
    d = ref["top1_macro_f1"] - s["top1_macro_f1"]
    return f"{d:+.3f} ({t['interval'][0]:+.3f}, {t['interval'][1]:+.3f}): {verdict}, p {t['p_value']:.3f}"


def block(board: Path, against: str, entries: list[str]) -> list[str]:
    ref = load(board, against)
    ref_folds = per_fold(ref)
    lines = []
    for name in [against, *entries]:
        s = load(board, name)
        folds = per_fold(s)
        mean, std = s["top1_macro_f1_fold_mean"], s["top1_macro_f1_fold_std"]
        lo, hi = s["bootstrap"]["interval"]
        if name == against:
            diff = test = "—"
        else:
            d = [a - b for a, b in zip(ref_folds, folds)]
            wins = sum(x > 0 for x in d)
            diff = f"{sum(d) / len(d):+.3f} ({wins} of {len(d)} folds)"
            test = paired(ref, s)
        lines.append(
            f"| {name} | {n_runs(s)} | {headline(s)} | {lo:.3f}–{hi:.3f} | {mean:.3f} ± {std:.3f} | "
            f"{' / '.join(f'{v:.3f}' for v in folds)} | {s['f1@50']:.3f} | {diff} | {test} |"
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
        "| entry | seeds | top-1 macro F1 | 95 % interval | fold mean ± std | folds 1-6 | F1@50 | its block's first "
        "row minus this one: mean (folds it wins) | paired bootstrap: first row minus this one (95 % interval) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for against, entries in zip(args.against, args.entries):
        out += block(args.board, against, [e.strip() for e in entries.split(",") if e.strip()])
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
