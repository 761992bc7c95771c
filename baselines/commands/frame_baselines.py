"""``template`` and ``logistic``: a per-frame baseline trained and evaluated on each fold, then scored."""

from __future__ import annotations

from bimanual_bench.errors import option_errors
from bimanual_bench.splits import parse_folds

from . import add_common, check_out_file, load, set_threads


def cmd_frame_baseline(args) -> int:
    """One per-frame agent per fold, through the evaluation runner, scored."""
    from bimanual_bench.evaluation import evaluate
    from bimanual_bench.predictions import save_predictions
    from bimanual_bench.scoring import score

    from ..registry import family
    from ..reproduce import pair_seed

    check_out_file(args.out)
    set_threads(args.threads)
    with option_errors("--folds"):
        folds = parse_folds(args.folds)
    fit = family(args.command).fit
    dataset = load(args.dataset, args.root)
    predictions = {}
    for fold in folds:
        agent = fit(dataset, dataset.fold(fold).train, seed=pair_seed(args.seed, fold))
        predictions.update(evaluate(agent, dataset, folds=[fold], batched=True, progress=False).predictions)
    report = score(predictions, dataset, folds)
    print(report.table_i())
    print(report.macro_note())
    s = report.summary()
    print(f"\nmacro F1 {s['top1_macro_f1']:.3f} (top-1) / {s['top3_macro_f1']:.3f} (top-3), F1@50 {s['f1@50']:.3f}")
    if args.out:
        save_predictions(args.out, predictions)
        print(f"predictions written to {args.out}")
    return 0


def add_parser(subparsers) -> None:
    """Add ``template`` and ``logistic``."""
    for name, what in (
        ("template", "the template baseline (baselines/template.py)"),
        ("logistic", "the logistic-regression baseline on the current frame's hand relations (baselines/logistic.py)"),
    ):
        t = subparsers.add_parser(name, help=f"train and evaluate {what}, one model per fold")
        add_common(t)
        t.add_argument("--folds", default="1-6")
        t.add_argument("--seed", type=int, default=0, help="fold k trains with seed 100*seed + k")
        t.add_argument("--out", default=None, help="predictions .npz to write (optional)")
        t.set_defaults(func=cmd_frame_baseline)
