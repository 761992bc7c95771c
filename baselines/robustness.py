"""The robustness track for the baselines: each fold's model predicts its test subject in every corrupted test set.

``bimanual-bench-baselines robustness --run DIR`` takes the models of a ``reproduce`` run (the first seed of a
``--seeds`` folder) and, with ``--models template,logistic``, the per-frame baselines, trained here on each fold's
training recordings with ``submit``'s first seeds (``pair_seed(seed, fold)``). For every cell of the track
(:data:`bimanual_bench.scoring.robustness.ALL_CELLS`: clean, then 10 corruptions x 5 severities) the corrupted
dataset is generated once (:func:`bimanual_bench.data.load_corrupted`) and every model predicts it; each (model,
cell) is one file ``<out>/<model>/<corruption>_s<k>.npz`` (:mod:`bimanual_bench.robustness`), written when done,
so an interrupted run resumes where it stopped. ``<out>/timing.json`` keeps each cell's generation and prediction
times (the track's cost).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from bimanual_bench import robustness as rb
from bimanual_bench.atomic import write_text_atomic
from bimanual_bench.data import load_corrupted, load_dataset
from bimanual_bench.errors import UsageError
from bimanual_bench.scoring.robustness import ALL_CELLS, parse_cell
from bimanual_bench.splits import FOLDS

from . import registry
from .experiment import ExperimentConfig
from .reproduce import pair_seed
from .run_folder import RunFolder


def run_folder(run: str | Path) -> Path:
    """The reproduce run of ``run``: itself, or the first ``seed_<s>/`` of a ``reproduce --seeds`` folder."""
    run = Path(run)
    if RunFolder(run).is_run():
        return run
    seeds = sorted((p for p in run.glob("seed_*") if RunFolder(p).is_run()), key=lambda p: int(p.name[5:]))
    if not seeds:
        raise UsageError(f"{run}: not a reproduce run folder (no run.json, no seed_<s>/run.json)")
    return seeds[0]


def run_models(run: Path) -> list[str]:
    """The models of a run that finished every fold."""
    return RunFolder(run).finished_models(FOLDS)


class _Predictors:
    """Each (model, fold)'s predictor, loaded (or, for a per-frame baseline, trained) once."""

    def __init__(self, run: Path | None, base, seed: int, device: str) -> None:
        self.run, self.base, self.seed, self.device = run, base, seed, device
        self._memo: dict[tuple[str, int], Callable] = {}

    def __call__(self, model: str, fold: int) -> Callable:
        key = (model, fold)
        if key not in self._memo:
            family = registry.family(model)
            if model in registry.frame_baselines():
                agent = family.fit(self.base, self.base.fold(fold).train, seed=pair_seed(self.seed, fold))
                self._memo[key] = agent.predict
            else:
                pair = RunFolder(self.run).pair(model, fold)
                net, meta = registry.load_checkpoint(pair, dataset=self.base, model_name=model, fold=fold)
                cfg = ExperimentConfig.from_dict(meta["config"])

                def predict(dataset, keys, net=net, cfg=cfg, family=family):
                    return family.predict(net, dataset, keys, cfg, device=self.device, progress=False)

                self._memo[key] = predict
        return self._memo[key]


def _predict_cell(predictors: _Predictors, models, dataset: str, out: Path, cell: str, processes) -> dict:
    """Generate one cell's dataset and write each of ``models``' predictions of it; the cell's times."""
    t0 = time.perf_counter()
    which = parse_cell(cell)
    base = predictors.base
    ds = base if which is None else load_corrupted(dataset, *which, progress=False, processes=processes)
    times = {"generate_s": round(time.perf_counter() - t0, 2)}
    for model in models:
        t1 = time.perf_counter()
        preds = {}
        for fold in FOLDS:
            preds.update(predictors(model, fold)(ds, ds.fold(fold).test))
        rb.save(rb.cell_file(out / model, cell), rb.from_predictions(preds, ds))
        times[model] = round(time.perf_counter() - t1, 2)
    return times


_WORKER: dict = {}
"""A worker process's predictors, made on its first cell and kept for the next ones."""


def _worker_cell(args: tuple) -> tuple[str, dict]:
    run, models, dataset, out, cell, seed, device = args
    if "predictors" not in _WORKER:
        import torch

        torch.set_num_threads(1)
        base = load_dataset(dataset, progress=False)
        _WORKER["predictors"] = _Predictors(run, base, seed, device)
    return cell, _predict_cell(_WORKER["predictors"], models, dataset, out, cell, 1)


def run_robustness(
    run: str | Path | None,
    models: Sequence[str],
    *,
    dataset: str = "bimacs-sim-v2",
    out: str | Path | None = None,
    cells: Sequence[str] = ALL_CELLS,
    seed: int = 0,
    device: str = "cpu",
    processes: int | None = None,
    jobs: int = 1,
    progress: bool = True,
    log: Callable[[str], None] = print,
) -> Path:
    """Predict every cell of ``cells`` with every fold's model of each of ``models``; returns the output folder.

    ``jobs > 1`` works on that many cells at once, each in a worker process of one torch thread (on 2 cores, two
    jobs halve the track's time: a cell's prediction barely gains from a second thread); each worker loads the
    checkpoints, and trains the per-frame baselines, once. ``processes`` generates each corrupted set in a pool
    (with ``jobs == 1``).
    """
    from tqdm import tqdm

    run = run_folder(run) if run is not None else None
    base = load_dataset(dataset, progress=progress)
    if run is not None:
        record = RunFolder(run).read_run(UsageError)
        if record["dataset"]["id"] != base.id or record["dataset"]["content_hash"] != base.content_hash:
            raise UsageError(f"{run}: a run on {record['dataset']['id']}, not on {base.id} as it is now")
        have = run_models(run)
    else:
        have = []
    frame = registry.frame_baselines()
    unknown = [m for m in models if m not in frame and m not in have]
    if unknown:
        where = f"{run} has finished {have}" if run is not None else "no --run given"
        raise UsageError(f"models {unknown}: neither per-frame baselines {list(frame)} nor in the run ({where})")
    for c in cells:
        parse_cell(c)
    if out is None:
        if run is None:
            raise UsageError("--out is needed without --run")
        out = run / "robustness"
    out = Path(out)
    timing_path = out / "timing.json"

    def pending(cell: str) -> list[str]:  # looked at when the cell comes: another run may have made it meanwhile
        return [m for m in models if not rb.cell_file(out / m, cell).exists()]

    def record(cell: str, times: dict) -> None:
        timing = json.loads(timing_path.read_text()) if timing_path.is_file() else {}  # another run's too
        timing[cell] = {**timing.get(cell, {}), **times}
        write_text_atomic(timing_path, json.dumps(timing, indent=1) + "\n")

    if not isinstance(jobs, int) or jobs < 1:
        raise UsageError(f"--jobs must be a positive number of worker processes, got {jobs!r}")
    todo = [c for c in cells if pending(c)]
    bar = tqdm(total=len(todo), desc="robustness", unit="cell", disable=not progress)
    try:
        if jobs == 1:
            predictors = _Predictors(run, base, seed, device)
            for cell in todo:
                bar.set_postfix_str(cell)
                record(cell, _predict_cell(predictors, pending(cell), dataset, out, cell, processes))
                bar.update(1)
        else:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor, as_completed

            work = [(run, pending(c), dataset, out, c, seed, device) for c in todo]
            with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
                for future in as_completed([pool.submit(_worker_cell, w) for w in work]):
                    cell, times = future.result()
                    record(cell, times)
                    bar.set_postfix_str(cell)
                    bar.update(1)
    finally:
        bar.close()
    log(f"robustness predictions of {list(models)} in {out}")
    return out


__all__ = ["run_folder", "run_models", "run_robustness"]
