"""``study``: the processing-steps x latent-size study (:mod:`baselines.study`)."""

from __future__ import annotations

import shutil

from bimanual_bench.errors import option_errors
from bimanual_bench.splits import parse_folds

from ..presets import PRESETS
from . import add_common, load, set_threads


def cmd_study(args) -> int:
    from ..reproduce import parse_models
    from ..study import parse_grid, report, run_study

    set_threads(args.threads)
    if not args.report_only:
        with option_errors():
            models, grid = parse_models(args.models), parse_grid(args.grid)
        with option_errors("--folds"):
            folds = parse_folds(args.folds)
        dataset = load(args.dataset, args.root)
        run_study(
            dataset,
            args.out,
            models=models,
            grid=grid,
            folds=folds,
            preset=args.preset,
            seed=args.seed,
            max_iterations=args.max_iterations,
            progress=not args.no_progress,
        )
    files = report(args.out)
    if args.figure:
        shutil.copyfile(files["figure"], args.figure)
        files["copy"] = args.figure
    print(files["table"].read_text())
    print(f"written: {', '.join(str(p) for p in files.values())}")
    return 0


def add_parser(subparsers) -> None:
    """Add ``study``."""
    st = subparsers.add_parser(
        "study",
        help="the processing-steps x latent-size study: each cell trained to its stopping rule and scored",
        description="Cells already in OUT/cells are kept, so a study can be resumed, extended or split over several "
        "processes (e.g. one per fold). The table, JSON and figure of all finished cells go to OUT/study.*.",
    )
    add_common(st)
    st.add_argument("--out", default="runs/study", help="study folder (default: runs/study)")
    st.add_argument("--models", default="reference,no-temporal", help="comma-separated models")
    st.add_argument("--grid", default="1x32,1x64,2x32,2x64,4x32,4x64", help="STEPSxLATENT cells, comma-separated")
    st.add_argument("--folds", default="1,2", help="folds (default: 1,2)")
    st.add_argument(
        "--preset",
        default="quick",
        choices=list(PRESETS),
        help="the recipe the cells share besides steps and latent size (default: quick)",
    )
    st.add_argument("--seed", type=int, default=0, help="every cell of fold k trains with seed 100*seed + k")
    st.add_argument("--max-iterations", type=int, default=3000, help="iteration cap (default 3000, the paper's)")
    st.add_argument("--report-only", action="store_true", help="only pool the finished cells into OUT/study.*")
    st.add_argument("--figure", default=None, help="also copy the figure (OUT/study.png) to this path")
    st.set_defaults(func=cmd_study)
