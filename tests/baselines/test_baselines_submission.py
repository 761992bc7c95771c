"""Baselines to leaderboard entries: a tiny reproduce run and the template, submitted, rendered and verified."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from baselines.cli import main
from baselines.reproduce import reproduce
from baselines.submission import SubmissionRunError, submit_baselines
from bimanual_bench.leaderboard import verify
from bimanual_bench.predictions import load_predictions
from bimanual_bench.scoring import score

DATASET = "bimacs-sim-mini-v1"
FAST = {"latent_size": 8, "max_iterations": 2, "eval_every": 2, "val_samples": 64, "predict_batch": 512}


@pytest.fixture(scope="module")
def run(sim_mini, tmp_path_factory):
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("run") / "quick"
    reproduce(
        sim_mini,
        models=["reference"],
        out=out,
        overrides=FAST,
        seed=2,
        progress=False,
        log=lambda s: None,
        device="cpu",
    )
    yield out
    torch.set_num_threads(before)


@pytest.mark.slow
def test_run_and_template_become_verified_entries(run, sim_mini, tmp_path):
    lb = tmp_path / "leaderboards"
    args = ["submit", "--dataset", DATASET, "--run", str(run), "--models", "reference,template"]
    assert main([*args, "--leaderboard", str(lb), "--latency-recordings", "1", "--seed", "1"]) == 0
    ref = lb / DATASET / "reference"
    meta = json.loads((ref / "meta.json").read_text())
    stored = json.loads((ref / "scores.json").read_text())
    # the entry re-scores the run's own predictions
    assert (
        stored["top1_macro_f1"]
        == score(load_predictions(run / "predictions" / "reference.npz"), sim_mini).summary()["top1_macro_f1"]
    )
    assert meta["seeds"] == [201, 202, 203, 204, 205, 206]  # pair seeds 100 * seed + fold
    assert meta["parameters"] > 0 and meta["code"] == "baselines/graph_network"
    assert sorted(meta["validation"]) == ["1", "2", "3", "4", "5", "6"]
    for fold_scores in meta["validation"].values():
        assert set(fold_scores) == {"val_loss", "top1_macro_f1", "top3_macro_f1"}
        assert 0.0 <= fold_scores["top1_macro_f1"] <= fold_scores["top3_macro_f1"] <= 1.0
    assert meta["latency_ms_median"] > 0 and meta["latency_batched"] is False
    assert meta["mirroring"] == "mirror-image"  # the run's configuration's rule (#33)
    template = json.loads((lb / DATASET / "template" / "meta.json").read_text())
    assert (
        template["seeds"] == [101, 102, 103, 104, 105, 106] and template["parameters"] == 256 * 64 + 64 + 64 * 14 + 14
    )
    board = (lb / DATASET / "README.md").read_text()
    assert "[reference](reference/)" in board and "[template](template/)" in board
    assert verify(lb).entries == [f"{DATASET}/reference", f"{DATASET}/template"]
    with pytest.raises(Exception, match="exists; pass --overwrite"):
        submit_baselines(["template"], sim_mini, leaderboard=lb, log=lambda s: None)


def test_incomplete_or_foreign_runs_are_refused(run, sim_mini, tmp_path):
    lb = tmp_path / "lb"
    with pytest.raises(SubmissionRunError, match="contact is not finished on every fold"):
        submit_baselines(["contact"], sim_mini, run=run, leaderboard=lb, log=lambda s: None)
    with pytest.raises(SubmissionRunError, match="needs the reproduce run folder"):
        submit_baselines(["reference"], sim_mini, leaderboard=lb, log=lambda s: None)
    with pytest.raises(SubmissionRunError, match="no leaderboard metadata for \\['mine'\\]"):
        submit_baselines(["mine"], sim_mini, run=run, leaderboard=lb, log=lambda s: None)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    record = json.loads((run / "run.json").read_text())
    record["dataset"]["content_hash"] = "0" * 64
    (foreign / "run.json").write_text(json.dumps(record))
    with pytest.raises(SubmissionRunError, match="content hash 0000000000000000"):
        submit_baselines(["reference"], sim_mini, run=foreign, leaderboard=lb, log=lambda s: None)
    assert not lb.exists()


@pytest.mark.slow
def test_frame_baseline_seeds_become_one_entry_of_every_run(sim_mini, tmp_path):
    """``submit --models logistic --seeds 2``: two training runs (base seeds 3, 4), one entry holding both."""
    lb = tmp_path / "leaderboards"
    args = ["submit", "--dataset", DATASET, "--models", "logistic", "--seed", "3", "--seeds", "2"]
    assert main([*args, "--leaderboard", str(lb), "--latency-recordings", "1"]) == 0
    entry = lb / DATASET / "logistic"
    meta = json.loads((entry / "meta.json").read_text())
    stored = json.loads((entry / "scores.json").read_text())
    assert meta["seeds"] == [301, 302, 303, 304, 305, 306, 401, 402, 403, 404, 405, 406]
    assert stored["runs"] == 2 and (entry / "predictions.2.npz").exists()
    per_run = [r["top1"]["macro"]["f1"] for r in stored["seed_runs"]]
    assert stored["top1_macro_f1"] == pytest.approx(np.mean(per_run))
    assert verify(lb).entries == [f"{DATASET}/logistic"]
    assert main([*args[:-1], "0", "--leaderboard", str(tmp_path / "other")]) == 1  # --seeds 0: an error line
    assert not (tmp_path / "other").exists()
