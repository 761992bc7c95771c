"""The logistic baseline: the same model as scikit-learn fit directly, online equal to batched, a verified entry."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.linear_model import LogisticRegression

import bimanual_bench
from baselines.cli import main
from baselines.logistic import LogisticAgent
from baselines.submission import submit_baselines
from baselines.template import FEATURES, bag_of_relations
from bimanual_bench import vocab
from bimanual_bench.errors import BimanualBenchError
from bimanual_bench.evaluation import evaluate
from bimanual_bench.leaderboard import verify

DATASET = "bimacs-sim-mini-v1"


def _plain_features(sim_mini, key, frame, hand):
    """The bag of hand relations of one frame, built from the single-frame scene graph (independent path)."""
    g = bimanual_bench.graphs.scene_graph(sim_mini[key], frame, window=1, mirror=hand == 1)
    return bag_of_relations(g.node_class, g.edge_features(), g.senders, g.receivers, g.edge_graph(), 1)[0]


@pytest.mark.slow
def test_fit_equals_scikit_learn_on_every_fourth_frame(sim_mini):
    keys = sim_mini.fold(1).train
    agent = LogisticAgent.fit(sim_mini, keys, seed=3)
    frames = [(key, t) for key in keys for t in range(sim_mini[key].num_frames)][::4]  # every 4th frame, in order
    x, y = [], []
    for hand in (0, 1):  # the right hands' samples, then the left hands' (the mirrored graphs)
        for key, t in frames:
            if sim_mini[key].labels[hand, t] >= 0:
                x.append(_plain_features(sim_mini, key, t, hand))
                y.append(sim_mini[key].labels[hand, t])
    direct = LogisticRegression(max_iter=1000, random_state=3).fit(np.array(x), np.array(y))
    assert np.allclose(agent.classifier.coef_, direct.coef_, atol=1e-6)
    assert agent.parameters == direct.coef_.size + direct.intercept_.size == len(direct.classes_) * (FEATURES + 1)
    test_key = sim_mini.fold(1).test[0]
    scores = agent.predict(sim_mini, [test_key])[test_key]
    assert scores.shape == (sim_mini[test_key].num_frames, 2, len(vocab.ACTIONS))
    expected = direct.predict_proba(np.array([_plain_features(sim_mini, test_key, 5, 1)]))[0]
    assert np.allclose(scores[5, 1, direct.classes_], expected, atol=1e-6)
    absent = np.setdiff1d(np.arange(len(vocab.ACTIONS)), direct.classes_)
    assert np.all(scores[:, :, absent] == 0)  # actions never seen in training score zero
    assert np.allclose(scores.sum(-1), 1.0, atol=1e-5)


def test_online_equals_batched_and_dataset_predictions(sim_mini):
    agent = LogisticAgent.fit(sim_mini, sim_mini.fold(2).train, frame_stride=8)
    keys = list(sim_mini.fold(2).test[:2])
    online = evaluate(agent, sim_mini, folds=[2], recordings=keys, progress=False).predictions
    batched = evaluate(agent, sim_mini, folds=[2], recordings=keys, batched=True, progress=False).predictions
    direct = agent.predict(sim_mini, keys)
    for k in keys:
        assert np.allclose(online[k], direct[k], atol=1e-6) and np.allclose(batched[k], direct[k], atol=1e-6)


def test_bad_arguments_are_clear_errors(sim_mini):
    with pytest.raises(BimanualBenchError, match="frame_stride must be at least 1"):
        LogisticAgent.fit(sim_mini, sim_mini.fold(1).train, frame_stride=0)


@pytest.mark.slow
def test_logistic_entry_is_verified_and_the_cli_scores_it(sim_mini, tmp_path, capsys):
    lb = tmp_path / "lb"
    (entry,) = submit_baselines(["logistic"], sim_mini, leaderboard=lb, latency_recordings=1, log=lambda s: None)
    meta = json.loads((lb / DATASET / "logistic" / "meta.json").read_text())
    assert meta["code"] == "baselines/logistic.py" and meta["seeds"] == [1, 2, 3, 4, 5, 6]
    assert set(meta["validation"]) == {"1", "2", "3", "4", "5", "6"}
    assert verify(lb).entries == [f"{DATASET}/logistic"]
    assert main(["logistic", "--dataset", DATASET, "--folds", "1", "--no-progress"]) == 0  # the same fold-1 model
    printed = capsys.readouterr().out
    assert "classes with support; no support: cut, hammer, wipe" in printed
    assert f"macro F1 {entry.scores['per_fold']['1']['top1_macro_f1']:.3f} (top-1)" in printed
