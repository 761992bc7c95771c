"""``reproduce`` (the paper's tables), ``predict`` (a checkpoint's test predictions) and ``presets``."""

from __future__ import annotations

import json
import sys
import time

from bimanual_bench.errors import option_errors

from ..executors import EXECUTORS
from ..presets import PRESETS
from ..registry import ALL_MODELS, MODELS, experiment
from . import DEVICES, add_common, check_out_file, load, parse_overrides, set_threads


def cmd_reproduce(args) -> int:
    from ..executors import make_executor
    from ..reproduce import PairsFailedError, check_arguments, reproduce

    set_threads(args.threads)
    out = args.out if args.out is not None else f"baselines-results/{args.dataset}-{args.preset}"
    with option_errors():  # before loading data
        overrides = parse_overrides(args.set)
        executor = make_executor(
            args.executor,
            address=args.address,
            cpus_per_task=args.cpus_per_task,
            gpus_per_task=args.gpus_per_task,
            threads=args.threads,
        )
        check_arguments(args.preset, args.models, args.folds, args.device, overrides, executor=executor)
        if args.seeds is not None:
            from ..seeds import check_seeds

            check_seeds(args.seeds, out)
    t0 = time.perf_counter()
    dataset = load(args.dataset, args.root)
    load_s = time.perf_counter() - t0
    if args.seeds is not None:
        return _reproduce_seeds(args, dataset, out, overrides, executor, t0)
    try:
        result = reproduce(
            dataset,
            preset=args.preset,
            models=args.models,
            folds=args.folds,
            out=out,
            device=args.device,
            seed=args.seed,
            overrides=overrides,
            progress=not args.no_progress,
            executor=executor,
        )
    except PairsFailedError as exc:  # everything that did not need the failed pairs is written
        print(f"\nbimanual-bench-baselines: {exc}", file=sys.stderr)
        return 1
    main = "reference" if "reference" in result.reports else next(iter(result.reports))
    print(f"\nTable I ({main}; {dataset.id}, preset {args.preset}, folds {args.folds})\n")
    print(result.reports[main].table_i())
    print(result.reports[main].macro_note())  # which classes the macro averages run over
    from bimanual_bench.scoring.report import table_i_agreement

    agreement = table_i_agreement(result.reports[main])
    print(
        f"against the paper's Table I (per-class F1, {agreement['top1_classes']} classes): Pearson r "
        f"{agreement['top1_pearson']:.3f} top-1, {agreement['top3_pearson']:.3f} top-3; mean absolute difference "
        f"{agreement['top1_mad']:.3f} top-1, {agreement['top3_mad']:.3f} top-3"
    )
    from bimanual_bench.scoring import table_ii

    print("\nTable II (macro F1; F1@k per-sequence convention)\n")
    print(table_ii(result.reports, paper=True))
    total = time.perf_counter() - t0
    print(
        f"\n{len(result.ran)} pairs trained, {len(result.skipped)} reused; {total:.0f} s "
        f"(dataset load {load_s:.0f} s). Results in {result.out}/"
    )
    return 0


def _reproduce_seeds(args, dataset, out, overrides, executor, t0) -> int:
    """``--seeds K``: one ordinary run folder per seed under ``out``, then Table II as mean ± std over seeds."""
    from ..reproduce import PairsFailedError
    from ..seeds import reproduce_seeds

    try:
        result = reproduce_seeds(
            dataset,
            seeds=args.seeds,
            seed=args.seed,
            out=out,
            preset=args.preset,
            models=args.models,
            folds=args.folds,
            device=args.device,
            overrides=overrides,
            progress=not args.no_progress,
            executor=executor,
        )
    except PairsFailedError as exc:
        print(f"\nbimanual-bench-baselines: {exc}", file=sys.stderr)
        return 1
    seeds = list(result.results)
    print(
        f"\nTable II over {len(seeds)} seeds ({seeds[0]}..{seeds[-1]}; {dataset.id}, preset {args.preset}, folds "
        f"{args.folds}): each seed's pooled figure, mean ± sample std over seeds\n"
    )
    print(result.table)
    ran = sum(len(r.ran) for r in result.results.values())
    reused = sum(len(r.skipped) for r in result.results.values())
    print(
        f"\n{ran} pairs trained, {reused} reused; {time.perf_counter() - t0:.0f} s. Results in {result.out}/ "
        f"(seed_<s>/ run folders, seeds.json, table_ii.md)"
    )
    return 0


def cmd_predict(args) -> int:
    from bimanual_bench.predictions import save_predictions

    from ..experiment import ExperimentConfig
    from ..registry import family, load_checkpoint

    check_out_file(args.out)
    set_threads(args.threads)
    dataset = load(args.dataset, args.root)
    model, meta = load_checkpoint(args.checkpoint, dataset=dataset, preset=args.preset, map_location=args.device)
    config = ExperimentConfig.from_dict(meta["config"])
    fold = dataset.fold(meta["fold"])
    predict = family(config.model_name).predict
    preds = predict(model, dataset, fold.test, config, device=args.device, progress=not args.no_progress)
    save_predictions(args.out, preds)
    print(f"{config.model_name} fold {meta['fold']}: predictions for {len(preds)} recordings written to {args.out}")
    return 0


def cmd_presets(args) -> int:
    for name, preset in PRESETS.items():
        print(f"{name}: {preset.description}")
        for model in ALL_MODELS:
            body = json.dumps(experiment(model, name).to_dict(), indent=2).replace("\n", "\n    ")
            print(f"  {model}: {body}")
    return 0


def add_parser(subparsers) -> None:
    """Add ``reproduce``, ``predict`` and ``presets``."""
    r = subparsers.add_parser("reproduce", help="train, predict and score every model on every fold (Tables I and II)")
    add_common(r)
    r.add_argument("--preset", default="quick", choices=list(PRESETS), help="training preset (default: quick)")
    r.add_argument(
        "--models",
        default=",".join(MODELS),
        help=f"comma-separated, from {list(ALL_MODELS)} (default: Table II's {len(MODELS)}, {','.join(MODELS)})",
    )
    r.add_argument("--folds", default="1-6", help="folds as a range or list: 1-6, 1,3, 2 (default: 1-6)")
    r.add_argument("--out", default=None, help="output folder (default: baselines-results/<dataset>-<preset>)")
    r.add_argument("--device", default=None, choices=DEVICES, help="default: cuda when available, else cpu")
    r.add_argument("--seed", type=int, default=0, help="base seed; pair (model, fold) uses 100*seed + fold")
    r.add_argument(
        "--seeds",
        type=int,
        default=None,
        metavar="K",
        help="K runs, seeds --seed .. --seed+K-1, each an ordinary run folder OUT/seed_<s>/, then Table II as mean ± "
        "std over them (OUT/seeds.json, OUT/table_ii.md); default: one run, OUT itself",
    )
    r.add_argument("--set", action="append", metavar="FIELD=VALUE", help="override a configuration field")
    r.add_argument(
        "--executor",
        default="local",
        choices=EXECUTORS,
        help="where the (model, fold) pairs run: local (here, in order; default) or ray (one Ray task each; "
        "needs the ray extra, and an --out that every node reaches)",
    )
    r.add_argument(
        "--address", default=None, help="ray: the cluster to join (auto, or HEAD:6379; default: start a local one)"
    )
    r.add_argument("--cpus-per-task", type=float, default=None, help="ray: CPUs per pair (default: 1)")
    r.add_argument("--gpus-per-task", type=float, default=None, help="ray: GPUs per pair (default: 0)")
    r.set_defaults(func=cmd_reproduce)

    q = subparsers.add_parser("predict", help="predict a checkpoint's fold's test subject")
    add_common(q)
    q.add_argument("--checkpoint", required=True, help="a checkpoint folder (weights.pt + checkpoint.json)")
    q.add_argument("--preset", default=None, choices=list(PRESETS), help="refuse a checkpoint of another preset")
    q.add_argument("--out", required=True, help="predictions .npz to write")
    q.add_argument("--device", default="cpu", choices=DEVICES, help="default: cpu")
    q.set_defaults(func=cmd_predict)

    s = subparsers.add_parser("presets", help="list the models and presets")
    s.set_defaults(func=cmd_presets)
