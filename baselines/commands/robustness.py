"""``robustness``: a reproduce run's models (and the per-frame baselines) on every corrupted test set."""

from __future__ import annotations

from . import DEVICES, add_common, comma_list, set_threads


def cmd_robustness(args) -> int:
    from bimanual_bench.scoring.robustness import ALL_CELLS

    from ..robustness import run_folder, run_models, run_robustness

    set_threads(args.threads)
    if args.models:
        models = comma_list(args.models)
    else:
        models = run_models(run_folder(args.run)) if args.run else []
    cells = comma_list(args.cells) if args.cells else list(ALL_CELLS)
    run_robustness(
        args.run,
        models,
        dataset=args.dataset,
        out=args.out,
        cells=cells,
        seed=args.seed,
        device=args.device,
        processes=args.processes,
        jobs=args.jobs,
        progress=not args.no_progress,
    )
    return 0


def add_parser(subparsers) -> None:
    """Add ``robustness``."""
    u = subparsers.add_parser(
        "robustness",
        help="predict every corrupted test set of the robustness track with each fold's model of a run",
        description="For every cell (clean, then each corruption at severities 1-5) the corrupted bimacs-sim-v2 is "
        "generated once and each model predicts its folds' test recordings; one file per (model, cell) in "
        "OUT/<model>/ (default RUN/robustness), written when done: re-running resumes. Score with "
        "'bimanual-bench robustness OUT/<model>'; add to an entry with 'bimanual-bench leaderboard add-robustness'.",
    )
    add_common(u)
    u.set_defaults(dataset="bimacs-sim-v2")
    u.add_argument("--run", default=None, help="the reproduce --out folder (the first seed of a --seeds folder)")
    u.add_argument(
        "--models",
        default=None,
        help="comma-separated models: the run's, and/or template, logistic (trained here); default: the run's",
    )
    u.add_argument("--out", default=None, help="output folder (default: RUN/robustness)")
    u.add_argument("--cells", default=None, help="comma-separated cells, e.g. clean,depth-jitter/s3 (default: all)")
    u.add_argument("--seed", type=int, default=0, help="the per-frame baselines' base seed (fold k: 100*seed + k)")
    u.add_argument("--device", default="cpu", choices=DEVICES, help="where the networks run (default: cpu)")
    u.add_argument(
        "--processes", type=int, default=None, help="processes that generate each corrupted set (default: up to 4)"
    )
    u.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="cells worked on at once, one worker process of one thread each (2 on 2 cores: about twice as fast)",
    )
    u.set_defaults(func=cmd_robustness)
