"""``bimanual-bench-baselines``: the paper's tables in one command, and the template baseline.

Subcommands:

- ``reproduce``: train every model (reference and ablations) on every fold, predict, score, write the tables,
  figures and predictions (see :mod:`baselines.reproduce`). The README's main command::

      bimanual-bench-baselines reproduce --dataset bimacs-sim-v1 --preset quick --out runs/quick

  ``--executor ray [--address auto] [--cpus-per-task C] [--gpus-per-task G]`` runs each pair as a Ray task
  (:mod:`baselines.executors`); it exits 1, naming the failed pairs, if some failed after a retry.

- ``predict``: a saved checkpoint's predictions for its fold's test subject (checked against the dataset hash).
- ``template``, ``logistic``: train and evaluate :mod:`baselines.template` or :mod:`baselines.logistic` (one model
  per fold) through the evaluation runner.
- ``submit``: a reproduce run's models and the template as leaderboard entries (see :mod:`baselines.submission`).
- ``study``: the processing-steps × latent-size study (see :mod:`baselines.study`).
- ``presets``: list the models and presets with their full configurations.
- ``bench-inference``: online-inference latency (fast, bfloat16, straightforward) and the bfloat16 agreement
  (see :mod:`baselines.bench_inference`).
"""

from __future__ import annotations

import os

# Idle OpenMP threads sleep instead of spinning (read when torch loads, so before any import of it): with numpy
# batch building between torch calls, spinning workers starve the main thread (measured on a busy 2-core machine:
# 2 threads ran 10x slower than 1 without this, as fast with it).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

from bimanual_bench.errors import BimanualBenchError  # noqa: E402

from .executors import EXECUTORS  # noqa: E402
from .graph_network.config import ALL_MODELS, MODELS, PRESETS, experiment  # noqa: E402


def _value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _overrides(items) -> dict:
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep:
            raise BimanualBenchError(f"--set expects FIELD=VALUE, got {item!r}")
        out[key.strip()] = _value(value)
    return out


def _threads(n: int | None) -> None:
    if n is not None:
        import torch

        torch.set_num_threads(n)


def _load(name: str, root: str | None):
    import bimanual_bench

    return bimanual_bench.load_dataset(name, root=root)


def cmd_reproduce(args) -> int:
    from .executors import make_executor
    from .reproduce import PairsFailedError, check_arguments, reproduce

    _threads(args.threads)
    executor = make_executor(
        args.executor,
        address=args.address,
        cpus_per_task=args.cpus_per_task,
        gpus_per_task=args.gpus_per_task,
        threads=args.threads,
    )
    # before loading data
    check_arguments(args.preset, args.models, args.folds, args.device, _overrides(args.set), executor=executor)
    t0 = time.perf_counter()
    dataset = _load(args.dataset, args.root)
    load_s = time.perf_counter() - t0
    try:
        result = reproduce(
            dataset,
            preset=args.preset,
            models=args.models,
            folds=args.folds,
            out=args.out,
            device=args.device,
            seed=args.seed,
            overrides=_overrides(args.set),
            progress=not args.no_progress,
            executor=executor,
        )
    except PairsFailedError as exc:  # everything that did not need the failed pairs is written
        print(f"\nbimanual-bench-baselines: {exc}", file=sys.stderr)
        return 1
    main = "reference" if "reference" in result.reports else next(iter(result.reports))
    print(f"\nTable I ({main}; {dataset.id}, preset {args.preset}, folds {args.folds})\n")
    print(result.reports[main].table_i())
    from bimanual_bench.scoring import table_ii

    print("\nTable II (macro F1; F1@k per-sequence convention)\n")
    print(table_ii(result.reports, paper=True))
    total = time.perf_counter() - t0
    print(
        f"\n{len(result.ran)} pairs trained, {len(result.skipped)} reused; {total:.0f} s "
        f"(dataset load {load_s:.0f} s). Results in {result.out}/"
    )
    return 0


def cmd_predict(args) -> int:
    from bimanual_bench.evaluation import save_predictions

    from .graph_network.checkpoint import load_checkpoint
    from .graph_network.config import ExperimentConfig
    from .graph_network.training import predict

    _threads(args.threads)
    dataset = _load(args.dataset, args.root)
    model, meta = load_checkpoint(args.checkpoint, dataset=dataset, preset=args.preset, map_location=args.device)
    config = ExperimentConfig.from_dict(meta["config"])
    fold = dataset.fold(meta["fold"])
    preds = predict(model, dataset, fold.test, config, device=args.device, progress=not args.no_progress)
    save_predictions(args.out, preds)
    print(f"{config.model_name} fold {meta['fold']}: predictions for {len(preds)} recordings written to {args.out}")
    return 0


def cmd_frame_baseline(args) -> int:
    """``template`` and ``logistic``: one per-frame agent per fold, through the evaluation runner, scored."""
    from bimanual_bench.evaluation import evaluate
    from bimanual_bench.scoring import score

    from .reproduce import parse_folds
    from .submission import frame_baseline

    _threads(args.threads)
    fit = frame_baseline(args.command)[0]
    dataset = _load(args.dataset, args.root)
    folds = parse_folds(args.folds)
    predictions = {}
    for fold in folds:
        agent = fit(dataset, dataset.fold(fold).train, seed=args.seed * 100 + fold)
        predictions.update(evaluate(agent, dataset, folds=[fold], batched=True, progress=False).predictions)
    report = score(predictions, dataset, folds)
    print(report.table_i())
    s = report.summary()
    print(f"\nmacro F1 {s['top1_macro_f1']:.3f} (top-1) / {s['top3_macro_f1']:.3f} (top-3), F1@50 {s['f1@50']:.3f}")
    if args.out:
        from bimanual_bench.evaluation import save_predictions

        save_predictions(args.out, predictions)
        print(f"predictions written to {args.out}")
    return 0


def cmd_submit(args) -> int:
    from .submission import submit_baselines

    _threads(args.threads)
    names = [n.strip() for n in args.models.split(",") if n.strip()]
    dataset = _load(args.dataset, args.root)
    submit_baselines(
        names,
        dataset,
        run=args.run,
        leaderboard=args.leaderboard,
        overwrite=args.overwrite,
        seed=args.seed,
        latency_recordings=args.latency_recordings,
        suffix=args.entry_suffix,
    )
    return 0


def cmd_study(args) -> int:
    from .reproduce import parse_folds, parse_models
    from .study import parse_grid, report, run_study

    _threads(args.threads)
    if not args.report_only:
        models, grid, folds = parse_models(args.models), parse_grid(args.grid), parse_folds(args.folds)
        dataset = _load(args.dataset, args.root)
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
        import shutil

        shutil.copyfile(files["figure"], args.figure)
        files["copy"] = args.figure
    print(files["table"].read_text())
    print(f"written: {', '.join(str(p) for p in files.values())}")
    return 0


def cmd_presets(args) -> int:
    for name, preset in PRESETS.items():
        print(f"{name}: {preset.description}")
        for model in ALL_MODELS:
            print(f"  {model}: {json.dumps(experiment(model, name).to_dict())}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="bimanual-bench-baselines", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)

    def common(sp, dataset=True):
        if dataset:
            sp.add_argument("--dataset", default="bimacs-sim-v1", help="dataset id (default: bimacs-sim-v1)")
            sp.add_argument("--root", default=None, help="KIT folder (only for the real dataset bimacs-v1)")
        sp.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)")
        sp.add_argument("--no-progress", action="store_true", help="no progress bars")

    r = sub.add_parser("reproduce", help="train, predict and score every model on every fold (Tables I and II)")
    common(r)
    r.add_argument("--preset", default="quick", help=f"one of {list(PRESETS)} (default: quick)")
    r.add_argument(
        "--models",
        default=",".join(MODELS),
        help=f"comma-separated, from {list(ALL_MODELS)} (default: the paper's four, {','.join(MODELS)})",
    )
    r.add_argument("--folds", default="1-6", help="folds as a range or list: 1-6, 1,3, 2 (default: 1-6)")
    r.add_argument("--out", default=None, help="output folder (default: baselines-results/<dataset>-<preset>)")
    r.add_argument("--device", default=None, help="cpu or cuda (default: cuda when available)")
    r.add_argument("--seed", type=int, default=0, help="base seed; pair (model, fold) uses 100*seed + fold")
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

    q = sub.add_parser("predict", help="predict a checkpoint's fold's test subject")
    common(q)
    q.add_argument("--checkpoint", required=True, help="a checkpoint folder (weights.pt + checkpoint.json)")
    q.add_argument("--preset", default=None, help="refuse a checkpoint of another preset")
    q.add_argument("--out", required=True, help="predictions .npz to write")
    q.add_argument("--device", default="cpu")
    q.set_defaults(func=cmd_predict)

    for name, what in (
        ("template", "the template baseline (baselines/template.py)"),
        ("logistic", "the logistic-regression baseline on the current frame's hand relations (baselines/logistic.py)"),
    ):
        t = sub.add_parser(name, help=f"train and evaluate {what}, one model per fold")
        common(t)
        t.add_argument("--folds", default="1-6")
        t.add_argument("--seed", type=int, default=0)
        t.add_argument("--out", default=None, help="predictions .npz to write (optional)")
        t.set_defaults(func=cmd_frame_baseline)

    u = sub.add_parser(
        "submit",
        help="submit a reproduce run's models (and/or the template) as leaderboard entries",
        description="Each name becomes leaderboards/<dataset>/<name>/: the run's predictions with full metadata "
        "(parameters, seeds, per-fold validation scores, online latency measured here with evaluate).",
    )
    common(u)
    u.add_argument("--run", default=None, help="the reproduce --out folder (for graph-network models)")
    u.add_argument(
        "--models",
        default="reference,contact,centroids,sizes,no-temporal,template,logistic",
        help="comma-separated entries to submit (default: the paper's models, the template and logistic)",
    )
    u.add_argument("--leaderboard", default="leaderboards", help="leaderboard folder (default: leaderboards)")
    u.add_argument("--overwrite", action="store_true", help="replace existing entries of these names")
    u.add_argument("--seed", type=int, default=0, help="the template's base seed (fold k trains with 100*seed + k)")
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

    st = sub.add_parser(
        "study",
        help="the processing-steps x latent-size study: each cell trained to its stopping rule and scored",
        description="Cells already in OUT/cells are kept, so a study can be resumed, extended or split over several "
        "processes (e.g. one per fold). The table, JSON and figure of all finished cells go to OUT/study.*.",
    )
    common(st)
    st.add_argument("--out", default="runs/study", help="study folder (default: runs/study)")
    st.add_argument("--models", default="reference,no-temporal", help="comma-separated models")
    st.add_argument("--grid", default="1x32,1x64,2x32,2x64,4x32,4x64", help="STEPSxLATENT cells, comma-separated")
    st.add_argument("--folds", default="1,2", help="folds (default: 1,2)")
    st.add_argument("--preset", default="quick", help="the recipe the cells share besides steps and latent size")
    st.add_argument("--seed", type=int, default=0, help="every cell of fold k trains with seed 100*seed + k")
    st.add_argument("--max-iterations", type=int, default=3000, help="iteration cap (default 3000, the paper's)")
    st.add_argument("--report-only", action="store_true", help="only pool the finished cells into OUT/study.*")
    st.add_argument("--figure", default=None, help="also copy the figure (OUT/study.png) to this path")
    st.set_defaults(func=cmd_study)

    s = sub.add_parser("presets", help="list the models and presets")
    s.set_defaults(func=cmd_presets)

    from .bench_inference import add_parser as add_bench_inference

    add_bench_inference(sub)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "command", None) == "reproduce" and args.out is None:
        args.out = f"baselines-results/{args.dataset}-{args.preset}"
    try:
        return args.func(args)
    except BimanualBenchError as exc:
        print(f"bimanual-bench-baselines: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; re-run the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
