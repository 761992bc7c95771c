"""``reproduce`` end to end: every promised file, resuming, stale folders, bad input (the CLI included)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from builders import tiny_dataset

import bimanual_bench
from baselines import registry
from baselines.cli import main
from baselines.graph_network import CheckpointError, load_checkpoint
from baselines.graph_network import training as gn_training
from baselines.registry import MODELS
from baselines.reproduce import ReproduceError, parse_models, reproduce
from baselines.run_folder import RunFolder
from bimanual_bench.data import Dataset
from bimanual_bench.predictions import load_predictions
from bimanual_bench.scoring import score
from bimanual_bench.splits import SplitError, parse_folds

FAST = {"latent_size": 8, "max_iterations": 3, "eval_every": 3, "val_samples": 64, "predict_batch": 512}
FAST_ARGS = [a for k, v in FAST.items() for a in ("--set", f"{k}={v}")]


def _run(dataset, out, **kw):
    kw = {"folds": "1", "overrides": FAST, "progress": False, "log": lambda s: None, "device": "cpu", **kw}
    return reproduce(dataset, out=out, **kw)


@pytest.mark.slow
def test_reproduce_on_mini_writes_every_promised_file(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["reproduce", "--dataset", "bimacs-sim-mini-v1", "--folds", "2", "--out", str(out), "--no-progress"]
    assert main([*args, "--device", "cpu", "--seed", "3", *FAST_ARGS]) == 0
    printed = capsys.readouterr().out
    assert "Table I (reference" in printed and "Table II" in printed
    assert "macro averages over the 11 classes with support; no support: cut, hammer, wipe" in printed  # mini: 4 tasks
    assert all(f"| {m}" in printed for m in MODELS)
    expected = ["run.json", "table_i.md", "table_i.json", "table_ii.md", "table_ii.json", "figures/timeline.png"]
    for m in MODELS:
        expected += [f"predictions/{m}.npz", f"reports/{m}.json", f"figures/confusion_{m}_top1.png"]
        expected += [f"figures/confusion_{m}_top3.png"]
        expected += [
            f"models/{m}/fold_2/{f}" for f in ("weights.pt", "checkpoint.json", "predictions.npz", "result.json")
        ]
    for f in expected:
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    assert not list(out.rglob("*.tmp*"))
    dataset = bimanual_bench.load_dataset("bimacs-sim-mini-v1")
    table = json.loads((out / "table_ii.json").read_text())
    assert table["content_hash"] == dataset.content_hash and table["folds"] == [2] and table["seed"] == 3
    assert set(table["models"]) == set(MODELS)
    for m in MODELS:
        preds = load_predictions(out / "predictions" / f"{m}.npz")
        assert set(preds) == set(dataset.fold(2).test)
        s = score(preds, dataset, [2]).summary()
        assert s["top1_macro_f1"] == pytest.approx(table["models"][m]["top1_macro_f1"])
    assert "| idle" in (out / "table_i.md").read_text()
    model, meta = load_checkpoint(out / "models/reference/fold_2", dataset=dataset, preset="quick", fold=2)
    assert meta["seed"] == 302 and meta["config"]["model"]["latent_size"] == 8


@pytest.mark.slow
def test_resume_skips_finished_pairs_and_redoes_interrupted_ones(tiny, tmp_path, monkeypatch):
    out = tmp_path / "run"
    models = ("reference", "no-temporal")
    calls = []
    real_train = gn_training.train

    def interrupted(dataset, fold, config, **kw):
        if config.model_name == "no-temporal":
            raise KeyboardInterrupt
        return real_train(dataset, fold, config, **kw)

    monkeypatch.setattr(gn_training, "train", interrupted)
    with pytest.raises(KeyboardInterrupt):
        _run(tiny, out, models=models, folds="1,2")
    assert (out / "models/reference/fold_2/result.json").exists()
    assert not (out / "models/no-temporal/fold_1/result.json").exists()
    monkeypatch.setattr(gn_training, "train", lambda *a, **kw: calls.append(a[1].fold) or real_train(*a, **kw))
    stamp = (out / "models/reference/fold_1/weights.pt").stat().st_mtime_ns
    first = _run(tiny, out, models=models, folds="1,2")
    assert first.ran == [("no-temporal", 1), ("no-temporal", 2)] and len(first.skipped) == 2
    assert (out / "models/reference/fold_1/weights.pt").stat().st_mtime_ns == stamp
    again = _run(tiny, out, models=models, folds="1,2")
    assert again.ran == [] and len(again.skipped) == 4 and calls == [1, 2]
    # a pair whose result.json is gone (killed while writing) is redone, its partial files replaced
    (out / "models/reference/fold_2/result.json").unlink()
    redo = _run(tiny, out, models=models, folds="1,2")
    assert redo.ran == [("reference", 2)]
    assert again.reports["reference"].summary() == redo.reports["reference"].summary()  # seeded: same result


def test_stale_output_folder_is_an_error(tiny, tmp_path):
    out = tmp_path / "run"
    _run(tiny, out, models=("no-temporal",))
    with pytest.raises(ReproduceError, match="another run"):
        _run(tiny, out, models=("no-temporal",), overrides={**FAST, "latent_size": 9})
    with pytest.raises(ReproduceError, match="another run"):
        _run(tiny, out, models=("no-temporal",), seed=1)
    with pytest.raises(ReproduceError, match="another run"):
        _run(tiny, out, models=("no-temporal",), preset="paper")
    other = Dataset(tiny.id, tiny.recordings, "e" * 64)
    with pytest.raises(ReproduceError, match="another run"):
        _run(other, out, models=("no-temporal",))
    result = out / "models/no-temporal/fold_1/result.json"
    record = json.loads(result.read_text())
    record["config"]["model"]["latent_size"] = 99
    result.write_text(json.dumps(record))
    with pytest.raises(ReproduceError, match="another configuration"):
        _run(tiny, out, models=("no-temporal",))
    record["config"]["model"]["latent_size"] = 8
    result.write_text(json.dumps(record))
    (out / "models/no-temporal/fold_1/predictions.npz").write_bytes(b"damaged")
    with pytest.raises(ReproduceError, match="changed"):
        _run(tiny, out, models=("no-temporal",))


def test_bad_arguments(tiny, tmp_path):
    with pytest.raises(ReproduceError, match="unknown model 'transformer'"):
        _run(tiny, tmp_path, models=("reference", "transformer"))
    with pytest.raises(ReproduceError, match="unknown preset 'slow'"):
        _run(tiny, tmp_path, preset="slow")
    with pytest.raises(ReproduceError, match="unknown configuration fields"):
        _run(tiny, tmp_path, overrides={"latnet_size": 3})
    five = tiny_dataset(subjects=range(1, 6))
    with pytest.raises(ReproduceError, match="fold 6 has no test recordings"):
        _run(five, tmp_path, folds="5-6")
    assert not (tmp_path / "run.json").exists()  # nothing written for a refused run
    assert parse_folds("1-6") == (1, 2, 3, 4, 5, 6) and parse_folds("1,3") == (1, 3) and parse_folds("2") == (2,)
    assert parse_folds("4-5,1") == (1, 4, 5) and parse_folds([2, 1]) == (1, 2)
    for bad, msg in (
        ("7", "unknown fold 7"),
        ("0-2", "unknown fold 0"),
        ("a", "not a fold"),
        ("3-1", "3-1"),
        ("", "empty"),
    ):
        with pytest.raises(SplitError, match=msg):  # the one folds parser (bimanual_bench.splits)
            parse_folds(bad)
        with pytest.raises(ReproduceError, match=msg):  # reproduce's own arguments error
            _run(tiny, tmp_path, folds=bad)
    assert parse_models("contact,reference,contact") == ("contact", "reference")


def _usage_exit(argv) -> int:
    """The exit code of a command line that argparse refuses (``choices=``): it exits with SystemExit itself."""
    with pytest.raises(SystemExit) as info:
        main(argv)
    return info.value.code


def test_cli_reports_errors_clearly(tmp_path, capsys):
    base = ["reproduce", "--out", str(tmp_path), "--no-progress", "--dataset", "bimacs-sim-mini-v1"]
    assert main([*base, "--models", "reference,nope"]) == 2
    assert "unknown model 'nope'" in capsys.readouterr().err
    assert _usage_exit([*base, "--preset", "fast"]) == 2
    assert "argument --preset: invalid choice: 'fast'" in capsys.readouterr().err
    assert main([*base, "--folds", "1-7"]) == 2
    assert "unknown fold 7" in capsys.readouterr().err
    assert main([*base, "--folds", "1,1"]) == 2
    assert "fold 1 is given twice" in capsys.readouterr().err
    assert _usage_exit([*base, "--device", "tpu"]) == 2
    assert "argument --device: invalid choice: 'tpu'" in capsys.readouterr().err
    assert main([*base, "--set", "latent_size"]) == 2
    assert "--set expects FIELD=VALUE" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # refused before anything is written


def test_cli_predict_refuses_a_checkpoint_of_another_preset_or_dataset(tiny, tmp_path, capsys):
    mini = bimanual_bench.load_dataset("bimacs-sim-mini-v1")
    _run(mini, tmp_path / "run", models=("no-temporal",), folds="3")
    ckpt = tmp_path / "run/models/no-temporal/fold_3"
    out = tmp_path / "p.npz"
    args = ["predict", "--checkpoint", str(ckpt), "--out", str(out), "--no-progress"]
    assert main([*args, "--dataset", "bimacs-sim-mini-v1", "--preset", "paper"]) == 1  # the work failed: exit 1
    assert "preset is 'quick', expected 'paper'" in capsys.readouterr().err
    assert main([*args, "--dataset", "bimacs-sim-mini-v1", "--preset", "quick"]) == 0
    preds = load_predictions(out)
    saved = load_predictions(ckpt / "predictions.npz")
    assert set(preds) == set(mini.fold(3).test)
    assert all(np.allclose(preds[k], saved[k], atol=1e-6) for k in preds)
    meta = json.loads((ckpt / "checkpoint.json").read_text())
    meta["dataset"]["content_hash"] = "0" * 64  # as if trained on another version of the data
    (ckpt / "checkpoint.json").write_text(json.dumps(meta))
    assert main([*args, "--dataset", "bimacs-sim-mini-v1"]) == 1
    assert "dataset content hash is '000" in capsys.readouterr().err


def test_extended_models_run_through_the_same_command(tiny, tmp_path):
    """``long-context`` trains and predicts by its own module; its checkpoint loads as that model."""
    from baselines.long_context import LongContextModel

    seq = {"seq_hidden": 8, "seq_iterations": 2, "seq_eval_every": 2, "seq_max_frames": 32, "seq_batch": 4}
    out = tmp_path / "run"
    result = _run(tiny, out, models=("long-context",), overrides={**FAST, **seq})
    assert result.ran == [("long-context", 1)]
    preds = load_predictions(out / "predictions" / "long-context.npz")
    assert set(preds) == set(tiny.fold(1).test)
    model, meta = registry.load_checkpoint(out / "models/long-context/fold_1", dataset=tiny, fold=1)
    with pytest.raises(CheckpointError, match=r"(?s)cannot load the weights .* baselines.registry.load_checkpoint"):
        load_checkpoint(out / "models/long-context/fold_1")  # the graph network's loader builds graph networks only
    assert isinstance(model, LongContextModel) and meta["config"]["sequence"]["seq_hidden"] == 8
    assert parse_models("table-node,head-node") == ("table-node", "head-node")


def test_run_records_why_training_stopped_and_warns_of_the_cap(tiny, tmp_path):
    out, lines = tmp_path / "run", []
    _run(tiny, out, models=("reference", "no-temporal"), log=lines.append)  # 3 iterations: the cap ends both
    run = json.loads((out / "run.json").read_text())
    for model in ("reference", "no-temporal"):
        s = run["training"][model]["1"]
        assert s["stopped_by"] == "cap" and s["iterations"] == 3 and s["best_iteration"] == 3
        assert [it for it, _ in s["val_curve"]] == [3]
        assert json.loads((out / "reports" / f"{model}.json").read_text())["training"]["1"] == s
        assert (out / "figures" / f"val_loss_{model}.png").stat().st_size > 0
    warning = [line for line in lines if line.startswith("WARNING")]
    assert len(warning) == 1 and "reference fold 1, no-temporal fold 1" in warning[0]


def test_stopping_record_reads_each_pair_and_offsets_a_second_stage(tmp_path):
    def write(model, fold, training):
        pair = tmp_path / "models" / model / f"fold_{fold}"
        pair.mkdir(parents=True)
        (pair / "result.json").write_text(json.dumps({"training": training}))

    rule = {"stopped_early": True, "best_iteration": 50, "iterations": 125, "best_val_loss": 0.9}
    rule["history"] = [{"iteration": i, "val_loss": v} for i, v in ((25, 1.2), (50, 0.9), (75, 1.0), (100, 1.1))]
    two = {"stopped_early": False, "best_iteration": 20, "iterations": 140, "best_val_loss": 0.7}
    two["history"] = [
        {"stage": "frames", "iteration": 100, "val_loss": 1.0},
        {"stage": "sequence", "iteration": 0, "val_loss": 0.9},
        {"stage": "sequence", "iteration": 20, "val_loss": 0.7},
        {"stage": "sequence", "iteration": 40, "val_loss": 0.8},
    ]
    write("reference", 2, rule)
    write("long-context", 2, two)
    record = RunFolder(tmp_path).stopping_record([("reference", 2), ("long-context", 2)], ValueError)
    assert record["reference"]["2"] == {
        "stopped_by": "rule",
        "best_iteration": 50,
        "iterations": 125,
        "best_val_loss": 0.9,
        "val_curve": [[25, 1.2], [50, 0.9], [75, 1.0], [100, 1.1]],
    }
    assert record["long-context"]["2"]["stopped_by"] == "cap"
    assert record["long-context"]["2"]["val_curve"] == [[100, 1.0], [100, 0.9], [120, 0.7], [140, 0.8]]


def test_cli_exit_codes_without_a_command_and_on_interrupt(monkeypatch, capsys):
    """The convention of bimanual_bench.cli: 2 (help) without a command, 130 on Ctrl-C."""
    from baselines.commands import reproduce as commands

    assert main([]) == 2
    assert "reproduce" in capsys.readouterr().out

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(commands, "cmd_presets", interrupted)
    assert main(["presets"]) == 130
    assert "interrupted; re-run the same command to resume" in capsys.readouterr().err
