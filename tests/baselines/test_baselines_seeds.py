"""``reproduce --seeds``: ordinary run folders per seed, Table II over seeds, one leaderboard entry of every seed."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from baselines.cli import main
from baselines.reproduce import reproduce
from baselines.seeds import SeedsError, run_folders, summarise
from baselines.submission import SubmissionRunError, submit_baselines
from bimanual_bench.leaderboard import verify
from bimanual_bench.predictions import load_predictions
from bimanual_bench.scoring import score

DATASET = "bimacs-sim-mini-v1"
FAST = {"latent_size": 8, "max_iterations": 2, "eval_every": 2, "val_samples": 64, "predict_batch": 512}
FAST_ARGS = [a for k, v in FAST.items() for a in ("--set", f"{k}={v}")]
QUIET = {"progress": False, "log": lambda s: None, "device": "cpu"}


@pytest.fixture(scope="module")
def multi(sim_mini, tmp_path_factory):
    """Seed 2 made alone (``reproduce --seed 2 --out DIR/seed_2``), then ``reproduce --seeds 2 --seed 1 --out DIR``."""
    out = tmp_path_factory.mktemp("seeds") / "multi"
    reproduce(sim_mini, models=["no-temporal"], out=out / "seed_2", overrides=FAST, seed=2, **QUIET)
    return out


@pytest.mark.slow
def test_seeds_reuse_a_separately_made_seed_and_summarise(multi, sim_mini, capsys):
    args = ["reproduce", "--dataset", DATASET, "--models", "no-temporal", "--seeds", "2", "--seed", "1"]
    assert main([*args, "--out", str(multi), "--no-progress", "--device", "cpu", *FAST_ARGS]) == 0
    printed = capsys.readouterr().out
    assert "Table II over 2 seeds (1..2" in printed and "6 pairs trained, 6 reused" in printed
    assert [s for s, _ in run_folders(multi)] == [1, 2]
    for s in (1, 2):  # each an ordinary run folder of its seed
        run = json.loads((multi / f"seed_{s}" / "run.json").read_text())
        assert run["seed"] == s and (multi / f"seed_{s}" / "table_ii.md").is_file()
    summary = json.loads((multi / "seeds.json").read_text())
    per_seed = [
        score(load_predictions(multi / f"seed_{s}" / "predictions" / "no-temporal.npz"), sim_mini).summary()
        for s in (1, 2)
    ]
    fig = summary["models"]["no-temporal"]["top1_macro_f1"]
    values = [p["top1_macro_f1"] for p in per_seed]
    assert fig["per_seed"] == {"1": values[0], "2": values[1]}
    assert fig["mean"] == pytest.approx(np.mean(values), abs=1e-15)
    assert fig["std"] == pytest.approx(np.std(values, ddof=1), abs=1e-15)
    row = f"{fig['mean']:.3f} ± {fig['std']:.3f}"
    assert row in printed and row in (multi / "table_ii.md").read_text()
    assert summary["seeds"] == [1, 2] and summary["runs"] == ["seed_1", "seed_2"]


@pytest.mark.slow
def test_a_multi_seed_folder_is_one_entry_of_every_seed(multi, sim_mini, tmp_path):
    if not (multi / "seeds.json").exists():
        pytest.skip("needs the previous test's run")
    lb = tmp_path / "lb"
    args = ["submit", "--dataset", DATASET, "--run", str(multi), "--models", "no-temporal"]
    assert main([*args, "--leaderboard", str(lb), "--latency-recordings", "1"]) == 0
    entry = lb / DATASET / "no-temporal"
    assert (entry / "predictions.npz").is_file() and (entry / "predictions.2.npz").is_file()
    assert not (entry / "predictions.3.npz").exists()
    meta = json.loads((entry / "meta.json").read_text())
    assert meta["seeds"] == [101, 102, 103, 104, 105, 106, 201, 202, 203, 204, 205, 206]
    assert "--seeds 2 --seed 1" in meta["notes"]
    doc = json.loads((entry / "scores.json").read_text())
    values = [
        score(load_predictions(multi / f"seed_{s}" / "predictions" / "no-temporal.npz"), sim_mini).summary()[
            "top1_macro_f1"
        ]
        for s in (1, 2)
    ]
    assert doc["runs"] == 2 and [r["top1_macro_f1"] for r in doc["seed_runs"]] == values
    assert doc["top1_macro_f1"] == pytest.approx(np.mean(values), abs=1e-12)
    assert verify(lb).ok
    # one seed folder alone is an ordinary one-seed submission
    single = submit_baselines(["no-temporal"], sim_mini, run=multi / "seed_2", leaderboard=lb, suffix="-2", log=print)
    assert "runs" not in single[0].scores and single[0].scores["top1_macro_f1"] == values[1]


def test_bad_multi_seed_folders_are_refused(multi, tmp_path, capsys):
    with pytest.raises(SeedsError, match="nor a multi-seed one"):
        run_folders(tmp_path)
    bad = tmp_path / "bad"
    shutil.copytree(multi / "seed_2", bad / "seed_7")
    with pytest.raises(SeedsError, match="made with seed 2, but its folder is seed_7"):
        summarise(bad, [7])
    (bad / "seed_8").mkdir()
    with pytest.raises(SeedsError, match="without run.json"):
        run_folders(bad)
    with pytest.raises(SubmissionRunError, match="without run.json"):
        submit_baselines(["no-temporal"], None, run=bad, leaderboard=tmp_path / "lb", log=lambda s: None)
    args = ["reproduce", "--dataset", DATASET, "--seeds", "2", "--out", str(multi / "seed_2"), "--device", "cpu"]
    assert main(args) != 0
    assert "is an ordinary run folder" in capsys.readouterr().err
    assert main(["reproduce", "--dataset", DATASET, "--seeds", "0", "--out", str(tmp_path / "x")]) != 0
    assert "positive number of seeds" in capsys.readouterr().err
