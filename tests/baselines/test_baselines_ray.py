"""``reproduce --executor ray``: the local executor's predictions, a failed pair retried once and reported while the
others finish, a re-run doing only that pair; the messages without Ray (these run without Ray installed too).

One local Ray instance (2 CPUs, 127.0.0.1, no dashboard) serves the whole module. Figures are stubbed: they are
drawn by the driver alike for every executor, and matplotlib would be most of the time here.
"""

from __future__ import annotations

import json
import os
import sys
import types

import numpy as np
import pytest

import bimanual_bench
from baselines import reproduce as reproduce_module
from baselines import run_tables
from baselines.cli import main
from baselines.executors import ExecutorError, RayExecutor, Task, make_executor
from baselines.reproduce import FAIL_PAIRS_ENV, reproduce
from bimanual_bench.cache import CACHE_ENV
from bimanual_bench.predictions import load_predictions

FAST = {"latent_size": 8, "max_iterations": 3, "eval_every": 3, "val_samples": 64, "predict_batch": 512}
FAST_ARGS = [a for k, v in FAST.items() for a in ("--set", f"{k}={v}")]
MODELS, FOLDS = ("reference", "no-temporal"), "1,2"
PAIRS = [(m, f) for m in MODELS for f in (1, 2)]
CLI = ["reproduce", "--dataset", "bimacs-sim-mini-v1", "--models", ",".join(MODELS), "--folds", FOLDS]
CLI += ["--device", "cpu", "--threads", "1", "--no-progress", *FAST_ARGS]


@pytest.fixture(autouse=True)
def _no_figures(monkeypatch):
    monkeypatch.setattr(run_tables, "plot_confusion", lambda matrix, path, **kw: path.write_bytes(b"png"))
    monkeypatch.setattr(run_tables, "plot_timeline", lambda dataset, preds, key, path: path.write_bytes(b"png"))


@pytest.fixture(scope="module")
def ray_instance():
    ray = pytest.importorskip("ray")
    env = {"env_vars": {CACHE_ENV: os.environ[CACHE_ENV]}}  # the test session's dataset cache, never the user's
    ray.init(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False, runtime_env=env)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def mini():
    return bimanual_bench.load_dataset("bimacs-sim-mini-v1", progress=False)


def _run(dataset, out, **kw):
    kw = {"models": MODELS, "folds": FOLDS, "overrides": FAST, "progress": False, "device": "cpu", **kw}
    return reproduce(dataset, out=out, log=lambda s: None, **kw)


@pytest.fixture(scope="module")
def local_run(mini, tmp_path_factory, _one_thread):
    out = tmp_path_factory.mktemp("local")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(run_tables, "plot_confusion", lambda matrix, path, **kw: path.write_bytes(b"png"))
        mp.setattr(run_tables, "plot_timeline", lambda dataset, preds, key, path: path.write_bytes(b"png"))
        result = _run(mini, out)
    assert result.ran == PAIRS
    return out


def _same_predictions(a, b) -> None:
    for m in MODELS:
        pa, pb = load_predictions(a / "predictions" / f"{m}.npz"), load_predictions(b / "predictions" / f"{m}.npz")
        assert list(pa) == list(pb), m
        for key in pa:
            assert np.array_equal(pa[key], pb[key]), (m, key)


@pytest.mark.slow
def test_ray_executor_gives_the_local_executors_predictions(ray_instance, mini, local_run, tmp_path):
    out = tmp_path / "ray"
    result = _run(mini, out, executor=RayExecutor(cpus_per_task=1))
    assert result.ran == PAIRS and not result.failed and not result.skipped
    _same_predictions(local_run, out)
    assert (out / "table_ii.md").read_text() == (local_run / "table_ii.md").read_text()
    assert (out / "table_i.md").read_text() == (local_run / "table_i.md").read_text()
    for m, f in PAIRS:
        record = json.loads((out / f"models/{m}/fold_{f}/result.json").read_text())
        assert record["torch_threads"] == 1 and record["seed"] == f
    again = _run(mini, out, executor=RayExecutor())
    assert again.ran == [] and again.skipped == PAIRS


def test_a_failed_pair_is_retried_once_reported_and_redone_alone_on_rerun(
    ray_instance, local_run, tmp_path, monkeypatch, capsys
):
    out = tmp_path / "run"
    args = [*CLI, "--out", str(out), "--executor", "ray", "--cpus-per-task", "1"]
    monkeypatch.setenv(FAIL_PAIRS_ENV, "no-temporal:2")
    assert main(args) == 1
    printed = capsys.readouterr()
    assert printed.out.count("no-temporal fold 2: failed (RuntimeError: injected failure") == 1  # the retry
    assert "retrying (attempt 2)" in printed.out
    assert "1 of 4 pairs failed:\n  no-temporal fold 2 (RuntimeError: injected failure" in printed.err
    assert "2 attempts" in printed.err and "Re-run the same command" in printed.err
    for m, f in PAIRS:  # the other pairs finished
        assert (out / f"models/{m}/fold_{f}/result.json").exists() == ((m, f) != ("no-temporal", 2))
    failures = json.loads((out / "failures.json").read_text())
    assert [(x["model"], x["fold"], x["attempts"]) for x in failures["failed"]] == [("no-temporal", 2, 2)]
    assert "injected failure" in failures["failed"][0]["error"] and failures["complete_models"] == ["reference"]
    assert (out / "predictions/reference.npz").exists() and (out / "reports/reference.json").exists()
    assert not (out / "predictions/no-temporal.npz").exists()
    assert not (out / "table_ii.md").exists() and not (out / "table_i.json").exists()
    stamps = {p: (out / f"models/{p[0]}/fold_{p[1]}/weights.pt").stat().st_mtime_ns for p in PAIRS[:3]}

    monkeypatch.delenv(FAIL_PAIRS_ENV)
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "1 pairs trained, 3 reused" in printed and "no-temporal fold 2: 3 iterations" in printed
    assert all((out / f"models/{m}/fold_{f}/weights.pt").stat().st_mtime_ns == t for (m, f), t in stamps.items())
    assert not (out / "failures.json").exists() and (out / "table_ii.md").exists()
    _same_predictions(local_run, out)


def test_a_task_no_node_can_hold_is_refused(ray_instance):
    task = Task(("reference", 1), "reference fold 1", print, {})
    with pytest.raises(ExecutorError, match="no node of the Ray cluster has 1 CPU"):
        list(RayExecutor(gpus_per_task=1).run([task], log=lambda s: None))


def test_without_ray_the_ray_executor_says_how_to_install_it(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    with pytest.raises(ExecutorError, match=r'pip install -e "\.\[ray\]"'):
        make_executor("ray")
    out = tmp_path / "run"
    assert main([*CLI, "--out", str(out), "--executor", "ray"]) == 2
    err = capsys.readouterr().err
    assert "--executor ray needs Ray" in err and 'pip install -e ".[ray]"' in err
    assert not out.exists()  # refused before loading data or writing anything
    assert make_executor().name == "local"


def test_executor_options(monkeypatch, tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*CLI, "--out", str(out), "--gpus-per-task", "1"]) == 2
    assert "--gpus-per-task: only with --executor ray" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([*CLI, "--out", str(out), "--executor", "dask"])
    assert "invalid choice: 'dask'" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "ray", types.SimpleNamespace())  # options are checked without a cluster
    assert RayExecutor().resolve_device(None) == "cpu" and RayExecutor(gpus_per_task=0.5).resolve_device(None) == "cuda"
    assert RayExecutor(cpus_per_task=3).threads == 3 and RayExecutor(cpus_per_task=2, threads=1).threads == 1
    with pytest.raises(ExecutorError, match="needs --gpus-per-task"):
        RayExecutor().resolve_device("cuda")
    with pytest.raises(ExecutorError, match="unused"):
        RayExecutor(gpus_per_task=1).resolve_device("cpu")
    with pytest.raises(ExecutorError, match="--cpus-per-task must be > 0"):
        RayExecutor(cpus_per_task=0)
    from builders import tiny_dataset

    with pytest.raises(reproduce_module.ReproduceError, match="not a registered dataset"):
        _run(tiny_dataset(), out, folds="1", executor=RayExecutor())
    assert not out.exists()
