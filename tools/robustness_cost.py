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
from bimanual_bench.scoring.robustness import ALL_CELLS, CLEAN


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("timing", type=Path)
    p.add_argument("--note", default="", help="a sentence on the conditions of the run")
    p.add_argument("--wall", type=float, default=None, help="the whole command's wall time in seconds, if measured")
    p.add_argument("--command", default="", help="the command that was timed")
    args = p.parse_args()
    timing = json.loads(args.timing.read_text())
    corrupted = [c for c in ALL_CELLS[1:] if c in timing and "generate_s" in timing[c]]
    if CLEAN not in timing or not corrupted:
        raise SystemExit(f"{args.timing}: the clean cell and at least one corrupted cell must be timed")
    n = len(ALL_CELLS) - 1
    generate = n * sum(timing[c]["generate_s"] for c in corrupted) / len(corrupted)
    models = [m for m in timing[CLEAN] if m != "generate_s"]
    rows = []
    for m in models:
        timed = [c for c in corrupted if m in timing[c]]
        predict = timing[CLEAN][m] + n * sum(timing[c][m] for c in timed) / len(timed)
        rows.append(
            [m, len(timed), f"{timing[CLEAN][m]:.0f}", f"{predict / 60:.1f}", f"{(predict + generate) / 60:.1f}"]
        )
    headers = [
        "model",
        "corrupted cells timed",
        "clean cell (s)",
        "predictions, 51 cells (min)",
        "one worker alone, serial sum (min)",
    ]
    print(
        f"On {cpu_name()}, one thread each: the clean cell as timed (the per-frame baselines' includes training them "
        f"on the six folds), the {n} corrupted cells as {n} times the mean of those timed; generating the {n} sets: "
        f"{generate / 60:.1f} min (shared by the models of a run)."
    )
    print()
    print(tabulate(rows, headers=headers, tablefmt="github"))
    if args.wall is not None:
        minutes, seconds = divmod(round(args.wall), 60)
        print()
        what = f"The whole command `{args.command}`" if args.command else "The whole command"
        print(f"{what}: **{minutes} min {seconds:02d} s** wall time.")
    if args.note:
        print()
        print(args.note)


if __name__ == "__main__":
    main()
