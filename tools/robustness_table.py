"""The robustness track's results for the docs, from the committed leaderboard entries, as Markdown.

    python tools/robustness_table.py [LEADERBOARD] [--dataset bimacs-sim-v2] > results.md

The leaderboard's robustness table (the same as its README's), then per entry the drop of top-1 macro F1 from its
clean score at severity 3 and 5 of every corruption, and the corruption that hurts it most.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tabulate import tabulate

from bimanual_bench.leaderboard.entries import load_entries
from bimanual_bench.leaderboard.robustness import ROBUSTNESS_JSON, read_robustness, robustness_section
from bimanual_bench.registry import CORRUPTIONS
from bimanual_bench.scoring.robustness import CLEAN, cell_name


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("leaderboard", nargs="?", type=Path, default=Path("leaderboards"))
    p.add_argument("--dataset", default="bimacs-sim-v2")
    args = p.parse_args()
    entries = load_entries(args.leaderboard)[args.dataset]
    section = robustness_section(args.dataset, entries)
    print("\n".join(line for line in section if line.startswith("|")))  # the table (its text links the docs)
    print()
    rows = []
    for e in sorted(entries, key=lambda e: e.name):
        if not (Path(e.path) / ROBUSTNESS_JSON).is_file():
            continue
        cells = read_robustness(Path(e.path))["cells"]
        clean = cells[CLEAN]["top1_macro_f1"]
        drops = {
            c: (clean - cells[cell_name(c, 3)]["top1_macro_f1"], clean - cells[cell_name(c, 5)]["top1_macro_f1"])
            for c in CORRUPTIONS
        }
        worst = max((c for c in CORRUPTIONS if not CORRUPTIONS[c].validation), key=lambda c: drops[c][1])
        rows.append([e.name, *(f"{a:+.3f} / {b:+.3f}" for a, b in drops.values()), worst])
    print("Drop of top-1 macro F1 from the entry's clean score, at severity 3 / 5 (positive: worse):")
    print()
    print(tabulate(rows, headers=["entry", *CORRUPTIONS, "hurt most (test, s5)"], tablefmt="github"))


if __name__ == "__main__":
    main()
