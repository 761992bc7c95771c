"""``bimanual-bench robustness PREDICTIONS``: score the robustness track's predictions, cell by cell, with CE and mCE.

PREDICTIONS is a robustness ``.npz`` (:mod:`bimanual_bench.robustness`) or a folder of one file per cell (what
``bimanual-bench-baselines robustness`` writes). The CE normaliser is the leaderboard's ``reference`` entry
(``--normaliser``: its folder or its ``robustness.json``); without one, the cells' figures alone are printed.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tabulate import tabulate

from ..registry import CORRUPTIONS, SEVERITIES
from .robustness import CLEAN, cell_name, corruption_errors

DEFAULT_NORMALISER = Path("leaderboards/bimacs-sim-v2/reference")


def _normaliser(path: Path | None) -> dict | None:
    from ..leaderboard.robustness import ROBUSTNESS_JSON, read_robustness

    if path is None:
        path = DEFAULT_NORMALISER
        if not (path / ROBUSTNESS_JSON).is_file():
            return None
    if path.is_file():
        path = path.parent
    return read_robustness(path)["cells"]


def _fmt(v, scale: float = 1.0, digits: int = 1) -> str:
    return "–" if v is None else f"{v * scale:.{digits}f}"


def corruptions_table(tablefmt: str = "github") -> str:
    """The corruptions of the track with their terms, rule and five levels (the registry's values)."""
    rows = [
        [
            c.name + (" (validation)" if c.validation else ""),
            ", ".join(f"`{t}`" for t in c.terms),
            {"scale": "x level", "toward_one": "f + level (1 - f)", "value": "= level"}[c.rule],
            " / ".join(f"{v:g}" for v in c.levels),
            c.description,
        ]
        for c in CORRUPTIONS.values()
    ]
    return tabulate(rows, headers=["corruption", "raises", "rule", "levels s1..s5", "failure"], tablefmt=tablefmt)


def run(args: argparse.Namespace) -> int:
    from ..data import load_dataset
    from ..errors import UsageError
    from ..robustness import check_base, load, load_folder

    if args.corruptions:
        print(corruptions_table())
        return 0
    if args.predictions is None:
        raise UsageError("give PREDICTIONS (a robustness .npz or a folder of them), or --corruptions")
    path = Path(args.predictions)
    rp = load_folder(path) if path.is_dir() else load(path)
    dataset = load_dataset(rp.dataset, progress=False)
    check_base(rp, dataset, where=str(path))
    cells = rp.scores(dataset)
    rows = []
    for c in CORRUPTIONS:
        row = [c + (" (val.)" if CORRUPTIONS[c].validation else "")]
        for s in SEVERITIES:
            v = cells.get(cell_name(c, s))
            row.append("–" if v is None else f"{v['top1_macro_f1']:.3f} / {v['f1@50']:.3f}")
        rows.append(row)
    if CLEAN in cells:
        print(f"clean: top-1 macro F1 {cells[CLEAN]['top1_macro_f1']:.3f}, F1@50 {cells[CLEAN]['f1@50']:.3f}")
    print(tabulate(rows, headers=["corruption", *(f"s{s}: F1 / F1@50" for s in SEVERITIES)], tablefmt="github"))
    out = {"cells": cells}
    ref = _normaliser(args.normaliser)
    if ref is None:
        print(f"no normaliser ({DEFAULT_NORMALISER}/robustness.json, or --normaliser): CE and mCE not computed")
    elif len(cells) < len(ref):
        print(f"{len(cells)} of the track's {len(ref)} cells: CE and mCE need all of them")
    else:
        errs = corruption_errors(cells, ref)
        out["errors"] = errs
        print(
            f"mCE {_fmt(errs['mce'])}, relative mCE {_fmt(errs['relative_mce'])} (test corruptions); validation "
            f"mCE {_fmt(errs['validation_mce'])}, relative {_fmt(errs['validation_relative_mce'])}"
        )
        print(", ".join(f"{c} CE {_fmt(v['ce'], 100, 0)}" for c, v in errs["per_corruption"].items()))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``robustness``."""
    p = subparsers.add_parser(
        "robustness",
        help="score the robustness track's predictions (per cell; CE, mCE against the reference entry)",
        description=__doc__.split("\n\n")[1],
    )
    p.add_argument(
        "predictions", type=Path, nargs="?", metavar="PREDICTIONS", help="robustness .npz or a folder of them"
    )
    p.add_argument("--corruptions", action="store_true", help="list the corruptions and their severities, and exit")
    p.add_argument(
        "--normaliser",
        type=Path,
        default=None,
        help=f"the CE normaliser's entry folder or robustness.json (default: {DEFAULT_NORMALISER})",
    )
    p.add_argument("--json", default=None, metavar="OUT", help="also write the figures as JSON")
    p.set_defaults(func=run)
    return p
