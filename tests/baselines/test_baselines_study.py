"""The steps × latent study: cells on a tiny grid, resuming, scores as the official scorer's, choices by validation."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from builders import REPO

from baselines.cli import main
from baselines.study import (
    StudyError,
    choose,
    load_cells,
    parse_grid,
    report,
    run_estimate,
    run_study,
)
from bimanual_bench.scoring import PredictionsError, recording_scores, score

DATASET = "bimacs-sim-mini-v1"


def test_parse_grid():
    assert parse_grid("1x32, 4x64,1x32") == [(1, 32), (4, 64)]
    for bad in ("1x", "x32", "0x32", "4*64", "1x32,,"):
        with pytest.raises(StudyError, match="expected STEPSxLATENT"):
            parse_grid(bad)


def test_split_scores_are_the_official_scorers_on_the_test_subject(sim_mini):
    rng = np.random.default_rng(0)
    keys = sim_mini.fold(3).test
    preds = {k: rng.random((sim_mini[k].num_frames, 2, 14)).astype(np.float32) for k in keys}
    mine, official = recording_scores(preds, sim_mini, keys), score(preds, sim_mini, [3]).summary()
    for name in ("top1_macro_f1", "top3_macro_f1", "f1@10", "f1@50"):
        assert mine[name] == pytest.approx(official[name], abs=1e-12), name
    with pytest.raises(PredictionsError, match="no predictions for 1 recording"):
        recording_scores({k: v for k, v in list(preds.items())[1:]}, sim_mini, keys)
    with pytest.raises(PredictionsError, match=r"expected \(\d+, 2, 14\)"):
        recording_scores({**preds, keys[0]: preds[keys[0]][:, :1]}, sim_mini, keys)


def _row(steps, latent, model="reference", val=0.5, test=0.5, wall=60.0, rule=True):
    return {
        "model": model,
        "steps": steps,
        "latent": latent,
        "val_top1_macro_f1": val,
        "test_top1_macro_f1": test,
        "wall_seconds_per_fold": wall,
        "stopped_by_rule": rule,
    }


def test_choice_reads_validation_only_within_the_budget():
    rows = [
        _row(1, 64, val=0.60, test=0.70, wall=50),
        _row(1, 64, "no-temporal", wall=10),
        _row(2, 64, val=0.65, test=0.60, wall=80),  # best validation that fits 20 min: (4 * 80 + 10) * 3 = 990 s
        _row(2, 64, "no-temporal", wall=10),
        _row(4, 64, val=0.70, test=0.80, wall=400),  # over 20 minutes
        _row(4, 64, "no-temporal", wall=10),
        _row(4, 32, val=0.90, wall=10, rule=False),  # hit the cap: never chosen
        _row(4, 32, "no-temporal", wall=1),
        _row(10, 32, val=0.99, wall=1),  # no no-temporal cell: no estimate
    ]
    assert run_estimate(rows, 2, 64) == (4 * 80 + 10) * 6 / 2
    assert run_estimate(rows, 10, 32) is None
    assert (choose(rows, 20 * 60)["steps"], choose(rows, 20 * 60)["latent"]) == (2, 64)
    assert (choose(rows, 2 * 3600)["steps"], choose(rows, 2 * 3600)["latent"]) == (4, 64)
    assert choose(rows, 10) is None


@pytest.mark.slow
def test_study_on_a_tiny_grid_writes_cells_resumes_and_reports(sim_mini, tmp_path, capsys):
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        out, lines = tmp_path / "study", []
        kw = {"models": ("reference", "no-temporal"), "grid": [(1, 8), (2, 8)], "folds": (2,)}
        written = run_study(sim_mini, out, max_iterations=4, progress=False, log=lines.append, **kw)
        assert len(written) == 4 and len(load_cells(out)) == 4
        cell = json.loads((out / "cells" / "reference_s2_l8_f2.json").read_text())
        assert cell["seed"] == 2 and cell["config"]["model"]["num_steps"] == 2
        assert cell["config"]["model"]["latent_size"] == 8 and cell["config"]["train"]["max_iterations"] == 4
        assert set(cell["validation"]) == set(cell["test"]) == {"top1_macro_f1", "top3_macro_f1", "f1@50"}
        assert cell["training"]["iterations"] <= 4 and cell["val_curve"]
        assert any("HIT THE CAP" in line or "stopped by the rule" in line for line in lines)
        assert run_study(sim_mini, out, max_iterations=4, progress=False, log=lines.append, **kw) == []  # resumed
        files = report(out)
        text = files["table"].read_text()
        assert "| reference   | 2       | 8" in text and "Preset choices" in text
        assert files["figure"].stat().st_size > 0
        assert main(["study", "--out", str(out), "--report-only", "--no-progress"]) == 0
        assert "no-temporal" in capsys.readouterr().out
        with pytest.raises(StudyError, match="unknown model"):
            run_study(sim_mini, out, models=("template",), grid=[(1, 8)], folds=(2,), progress=False)
    finally:
        torch.set_num_threads(before)


def test_presets_are_the_committed_studys_choices():
    """``quick`` and ``cpu`` are what :func:`choose` picks from the committed cells (validation columns only)."""

    from baselines.registry import experiment
    from baselines.study import BUDGETS, summarize

    rows = summarize(load_cells(REPO / "baselines" / "results" / "study"))
    for name, budget in BUDGETS.items():
        chosen = choose(rows, budget)
        model = experiment("reference", name).model
        assert (model.num_steps, model.latent_size) == (chosen["steps"], chosen["latent"]), name
        assert experiment("reference", name).train.max_iterations == 3000  # the rule, not the cap, ends training
