"""The early-stopping helper both trainers use: best state, patience, history, stop reason."""

from __future__ import annotations

import dataclasses
import math
import types

import pytest
import torch

from baselines import early_stopping
from baselines.early_stopping import EarlyStopping, stopped_by
from baselines.graph_network import train
from baselines.registry import experiment
from bimanual_bench.splits import SplitError


def _run(val_losses, *, patience, max_iterations, eval_every=1, start=None):
    model = torch.nn.Linear(1, 1, bias=False)
    torch.nn.init.zeros_(model.weight)  # the initial state holds 0
    stop = EarlyStopping(model, patience=patience, max_iterations=max_iterations, eval_every=eval_every, progress=False)
    if start is not None:
        stop.start(start)
    losses = iter(val_losses)
    while not stop.done:
        with torch.no_grad():
            model.weight.fill_(stop.iteration + 1)  # the state after iteration k holds k
        if stop.step(loss=0.5, samples=4):
            stop.check(next(losses))
    stop.finish()
    return stop, float(model.weight.detach())


def test_the_rule_stops_after_patience_checks_without_a_new_minimum_and_keeps_the_best_state():
    stop, weight = _run([3.0, 2.0, 2.5, 2.0, 1.0], patience=2, max_iterations=10)
    assert stop.stopped_early and stop.stopped_by == "rule" and stop.iteration == 4  # 2.5, then 2.0 (not < 2.0)
    assert (stop.best_iteration, stop.best_loss, weight) == (2, 2.0, 2.0)  # the best state is loaded back
    assert [h["iteration"] for h in stop.history] == [1, 2, 3, 4]
    assert stop.history[0] == {"iteration": 1, "loss": 0.5, "val_loss": 3.0} and stop.samples_seen == 16


def test_the_cap_ends_training_when_the_rule_does_not():
    stop, weight = _run([3.0, 2.0, 1.0], patience=3, max_iterations=5, eval_every=2)
    assert not stop.stopped_early and stop.stopped_by == "cap" and stop.iteration == 5
    assert [h["iteration"] for h in stop.history] == [2, 4, 5]  # every eval_every iterations and at the last
    assert (stop.best_iteration, weight) == (5, 5.0)
    assert stopped_by(True) == "rule" and stopped_by(False) == "cap"


def test_a_start_check_and_no_improvement_keep_the_initial_state():
    stop, weight = _run([4.0, 5.0], patience=2, max_iterations=10, start=3.0)
    assert stop.stopped_early and stop.best_iteration == 0 and stop.best_loss == 3.0 and weight == 0.0
    assert math.isnan(stop.history[0]["loss"]) and stop.history[0]["iteration"] == 0


def test_without_a_start_check_the_initial_state_is_kept_until_a_check_improves_on_it():
    # NaN is never < the initial best (inf): no check improves, so the rule counts from 0 and the initial state is
    # the one loaded back, a copy taken before training changed the weights
    stop, weight = _run([math.nan, math.nan, 1.0], patience=2, max_iterations=10)
    assert stop.stopped_early and stop.iteration == 2 and stop.checks_without_gain == 2
    assert (stop.best_iteration, stop.best_loss, weight) == (0, math.inf, 0.0)


def test_the_start_checks_entry_has_the_same_fields_as_the_others():
    stop, _ = _run([4.0, 5.0], patience=2, max_iterations=10, start=3.0)
    assert [sorted(h) for h in stop.history] == [["iteration", "loss", "val_loss"]] * 3
    assert stop.history[0]["val_loss"] == 3.0


def test_the_progress_bar_is_shown_by_default_and_counts_to_the_cap():
    stop = EarlyStopping(torch.nn.Linear(1, 1), patience=1, max_iterations=7, eval_every=1)
    try:
        bar = stop._bar
        assert (bar.disable, bar.total, bar.desc, bar.unit, bar.leave) == (False, 7, "train", "it", False)
    finally:
        stop.finish()
    quiet = EarlyStopping(torch.nn.Linear(1, 1), patience=1, max_iterations=7, eval_every=3, progress=False)
    assert quiet._bar.disable
    quiet.step(loss=1.0, samples=4)  # without postfix_every the figures change only at a check
    assert not getattr(quiet._bar, "postfix", None)


def test_each_check_records_the_mean_loss_and_throughput_since_the_previous_one(monkeypatch):
    """Hand-computed: a fake clock, eval_every=3, the bar's figures refreshed every iteration."""
    clock = {"t": 100.0}
    monkeypatch.setattr(early_stopping, "time", types.SimpleNamespace(perf_counter=lambda: clock["t"]))
    stop = EarlyStopping(
        torch.nn.Linear(1, 1), patience=5, max_iterations=6, eval_every=3, throughput=True, postfix_every=1
    )
    bar = stop._bar
    shown = []
    for t, loss, samples, val_loss in [
        (102, 1.0, 4, None),  # window: 4 samples, mean 1.0, 4 / 2 s
        (104, 4.0, 1, None),  # (4 + 4) / 5 = 1.6; 5 / 4 s = 1.25
        (110, 2.0, 5, 3.0),  # check: (4 + 4 + 10) / 10 = 1.8; 10 / 10 s
        (112, 0.5, 2, None),  # a new window: 0.5; 2 / 2 s; val is the last check's
        (114, 0.5, 2, None),
        (120, 1.5, 4, 2.0),  # the cap: (1 + 1 + 6) / 8 = 1.0; 8 / 10 s
    ]:
        clock["t"] = t
        due = stop.step(loss=loss, samples=samples)
        assert due == (val_loss is not None)
        if due:
            stop.check(val_loss)
        shown.append(bar.postfix)
    stop.finish()
    assert stop.history == [
        {"iteration": 3, "loss": 1.8, "val_loss": 3.0, "samples_per_s": 1.0},
        {"iteration": 6, "loss": 1.0, "val_loss": 2.0, "samples_per_s": 0.8},
    ]
    assert shown[:4] == [  # tqdm shows the figures in name order
        "loss=1.000, sps=2, val=-",
        "loss=1.600, sps=1, val=-",
        "loss=1.800, sps=1, val=3.000",
        "loss=0.500, sps=1, val=3.000",
    ]
    assert shown[5] == "loss=1.000, sps=1, val=2.000" and bar.n == 6 and stop.samples_seen == 18


def test_trainers_refuse_a_fold_whose_test_recordings_are_trained_on(tiny):
    """The protocol's separation is an error (an ``assert`` would vanish under ``python -O``)."""
    from baselines import long_context

    fold = tiny.fold(1)
    leaked = dataclasses.replace(fold, train=fold.train + fold.test[:1])
    config = experiment("no-temporal", "quick", latent_size=8, max_iterations=2, eval_every=2, val_samples=16)
    with pytest.raises(SplitError, match="in both train and test"):
        train(tiny, leaked, config, seed=0, progress=False)
    lc = experiment("long-context", "quick", latent_size=8, max_iterations=2, eval_every=2, val_samples=16)
    with pytest.raises(SplitError, match="in both train and test"):
        long_context.train(tiny, leaked, lc, seed=0, progress=False)
