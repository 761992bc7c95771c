"""Malformed baseline files (issue 18, item 7): a checkpoint.json without its configuration or not UTF-8, a run's
run.json or result.json that is not JSON or lacks a field. Each is a clear error naming the file and field, through
``load_checkpoint`` and through ``bimanual-bench-baselines submit --run`` (exit code 2, one message, no traceback)."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import pytest
import torch

from baselines.cli import main
from baselines.graph_network import CheckpointError, load_checkpoint, save_checkpoint
from baselines.graph_network.training import build_model
from baselines.registry import experiment
from baselines.submission import SubmissionRunError, submit_baselines

DATASET = "bimacs-sim-mini-v1"


@pytest.fixture
def checkpoint(tiny, tmp_path) -> Path:
    config = experiment("contact", "quick", latent_size=8)
    torch.manual_seed(0)
    meta = {"config": config.to_dict(), "dataset": {"id": tiny.id, "content_hash": tiny.content_hash}, "fold": 2}
    return save_checkpoint(tmp_path / "ckpt", build_model(config), {**meta, "seed": 7})


def _edit(path: Path, change) -> None:
    path.write_text(json.dumps(change(json.loads(path.read_text()))))


def _without(key):
    return lambda d: {k: v for k, v in d.items() if k != key}


@pytest.mark.parametrize(
    "change, message",
    [
        (_without("config"), "checkpoint.json: field 'config' missing"),
        (lambda d: {**d, "dataset": []}, "checkpoint.json: field 'dataset' must be an object, got list"),
        (lambda d: {**d, "dataset": {"id": "x"}}, "checkpoint.json: field 'dataset.content_hash' missing"),
        (lambda d: {**d, "fold": "2"}, "checkpoint.json: field 'fold' must be an integer, got str"),
        (lambda d: {**d, "config": {"preset": "quick"}}, "checkpoint.json: field 'config': not an experiment config"),
    ],
)
def test_malformed_checkpoint_json_names_the_file_and_field(checkpoint, tiny, change, message):
    _edit(checkpoint / "checkpoint.json", change)
    with pytest.raises(CheckpointError, match=re.escape(f"{checkpoint}/{message}")):
        load_checkpoint(checkpoint, dataset=tiny)


def test_checkpoint_json_that_is_not_utf8(checkpoint):
    path = checkpoint / "checkpoint.json"
    path.write_bytes(path.read_bytes().replace(b'"contact"', b'"cont\xffact"'))
    with pytest.raises(CheckpointError, match=re.escape(f"{path}: not UTF-8 text")):
        load_checkpoint(checkpoint)


# --- submit --run with a malformed run folder ------------------------------------------------------------------------


def _fake_run(tmp_path: Path, sim_mini) -> Path:
    """A valid-looking run folder up to what a submission reads first: run.json, every fold's result.json and
    checkpoint.json (whose weights hash matches), but checkpoints without a configuration."""
    run = tmp_path / "run"
    record = {
        "format": "bimanual-bench-baselines/reproduce-run",
        "dataset": {"id": sim_mini.id, "content_hash": sim_mini.content_hash},
        "preset": "quick",
        "seed": 0,
        "overrides": {},
    }
    run.mkdir()
    (run / "run.json").write_text(json.dumps(record))
    (run / "predictions").mkdir()
    (run / "predictions" / "reference.npz").write_bytes(b"")
    for fold in range(1, 7):
        pair = run / "models" / "reference" / f"fold_{fold}"
        pair.mkdir(parents=True)
        (pair / "result.json").write_text(json.dumps({"seed": fold, "training": {"best_val_loss": 0.5}}))
        weights = b"not really weights"
        (pair / "weights.pt").write_bytes(weights)
        checkpoint = {
            "format": "bimanual-bench-baselines/graph-network",
            "format_version": 1,
            "dataset": record["dataset"],
            "fold": fold,
            "seed": fold,
            "weights_sha256": hashlib.sha256(weights).hexdigest(),
        }
        (pair / "checkpoint.json").write_text(json.dumps(checkpoint))
    return run


def _write(name: str, data: bytes):
    return lambda run: (run / name).write_bytes(data)


RESULT = "models/reference/fold_1/result.json"
RUN_CASES = {
    "run-not-json": (_write("run.json", b'{"dataset": '), "run.json: not valid JSON (line 1, column 13"),
    "run-without-dataset": (
        _write("run.json", json.dumps({"preset": "quick", "seed": 0, "overrides": {}}).encode()),
        "run.json: field 'dataset' missing",
    ),
    "run-without-hash": (
        _write("run.json", b'{"dataset": {"id": "x"}, "preset": "quick", "seed": 0, "overrides": {}}'),
        "run.json: field 'dataset.content_hash' missing",
    ),
    "run-a-list": (_write("run.json", b"[]"), "run.json: must be a JSON object, got list"),
    "result-without-training": (_write(RESULT, b'{"seed": 1}'), f"{RESULT}: field 'training' missing"),
    "result-not-utf8": (_write(RESULT, b'{"seed": 1, "note": "\xff"}'), f"{RESULT}: not UTF-8 text"),
    "checkpoint-without-config": (lambda run: None, "models/reference/fold_1/checkpoint.json: field 'config' missing"),
}


@pytest.mark.parametrize("case", sorted(RUN_CASES))
def test_submit_run_with_malformed_files_names_the_file_and_field(case, sim_mini, tmp_path, capsys):
    spoil, message = RUN_CASES[case]
    run = _fake_run(tmp_path, sim_mini)
    spoil(run)
    lb = tmp_path / "lb"
    error = CheckpointError if case.startswith("checkpoint") else SubmissionRunError
    with pytest.raises(error, match=re.escape(f"{run}/{message}")):
        submit_baselines(["reference"], sim_mini, run=run, leaderboard=lb, log=lambda s: None)
    rc = main(["submit", "--dataset", DATASET, "--run", str(run), "--models", "reference", "--leaderboard", str(lb)])
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err  # the work failed on a bad file: exit 1 (bimanual_bench.cli)
    assert err.startswith("bimanual-bench-baselines: error: ") and f"{run}/{message}" in err, err
    assert not lb.exists()
