"""``submit``: a reproduce run's models and the per-frame baselines as leaderboard entries."""

from __future__ import annotations

from . import add_common, comma_list, load, set_threads


def cmd_submit(args) -> int:
    from ..submission import submit_baselines

    set_threads(args.threads)
    names = comma_list(args.models)
    dataset = load(args.dataset, args.root)
    submit_baselines(
        names,
        dataset,
        run=args.run,
        leaderboard=args.leaderboard,
        overwrite=args.overwrite,
        seed=args.seed,
        seeds=args.seeds,
        latency_recordings=args.latency_recordings,
        suffix=args.entry_suffix,
    )
    return 0


def add_parser(subparsers) -> None:
    """Add ``submit``."""
    u = subparsers.add_parser(
        "submit",
        help="submit a reproduce run's models (and/or the template) as leaderboard entries",
        description="Each name becomes leaderboards/<dataset>/<name>/: the run's predictions with full metadata "
        "(parameters, seeds, per-fold validation scores, online latency measured here with evaluate).",
    )
    add_common(u)
    u.add_argument(
        "--run",
        default=None,
        help="the reproduce --out folder (for graph-network models): one run, or a reproduce --seeds folder of "
        "seed_<s>/ runs, submitted as one entry of every seed",
    )
    u.add_argument(
        "--models",
        default="reference,contact,centroids,sizes,no-temporal,template,logistic",
        help="comma-separated entries to submit (default: the paper's models, the template and logistic)",
    )
    u.add_argument("--leaderboard", default="leaderboards", help="leaderboard folder (default: leaderboards)")
    u.add_argument("--overwrite", action="store_true", help="replace existing entries of these names")
    u.add_argument("--seed", type=int, default=0, help="the template's base seed (fold k trains with 100*seed + k)")
    u.add_argument(
        "--seeds",
        type=int,
        default=1,
        help="training runs of the per-frame baselines, base seeds --seed .. --seed+K-1, one entry of all (default: 1)",
    )
    u.add_argument(
        "--latency-recordings",
        type=int,
        default=3,
        help="fold-1 test recordings the online latency is measured on (default: 3)",
    )
    u.add_argument(
        "--entry-suffix",
        default="",
        help="appended to each entry's name, e.g. --entry-suffix=-cpu (with '=': it starts with a dash) for the cpu "
        "preset's run beside the quick one (default: none)",
    )
    u.set_defaults(func=cmd_submit)
