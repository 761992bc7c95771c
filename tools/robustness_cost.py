"""The robustness track's cost from a run's ``timing.json`` (``bimanual-bench-baselines robustness``), as Markdown.

    python tools/robustness_cost.py RUN/robustness/timing.json [--note TEXT] > cost.md

For each model: its prediction time over every cell (the per-frame baselines' clean cell includes their training on
the six folds), the generation time of the corrupted sets (shared by all models of a run), and the whole track for
that model alone (generation + its predictions), with the CPU it ran on.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tabulate import tabulate

from baselines.study import cpu_name
from bimanual_bench.scoring.robustness import ALL_CELLS


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("timing", type=Path)
    p.add_argument("--note", default="", help="a sentence on the conditions of the run")
    args = p.parse_args()
    timing = json.loads(args.timing.read_text())
    missing = [c for c in ALL_CELLS if c not in timing]
    if missing:
        raise SystemExit(f"{args.timing}: {len(missing)} cells not timed yet, e.g. {missing[0]}")
    generate = sum(timing[c]["generate_s"] for c in ALL_CELLS)
    models = [m for m in timing[ALL_CELLS[0]] if m != "generate_s"]
    rows = []
    for m in models:
        predict = sum(timing[c][m] for c in ALL_CELLS)
        rows.append([m, f"{predict / 60:.1f}", f"{generate / 60:.1f}", f"{(predict + generate) / 60:.1f}"])
    headers = ["model", "predictions, 51 cells (min)", "generating 50 sets (min)", "whole track alone (min)"]
    print(f"On {cpu_name()}, one thread each ({len(ALL_CELLS)} cells: clean and 10 corruptions x 5 severities):")
    print()
    print(tabulate(rows, headers=headers, tablefmt="github"))
    if args.note:
        print()
        print(args.note)


if __name__ == "__main__":
    main()
