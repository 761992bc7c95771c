"""The evaluation runner and the end-to-end scorer on a tiny hand-made dataset."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import f1_score

from bimanual_bench.agents import Agent, AgentSettings, BatchAgent, check_agent
from bimanual_bench.evaluation import evaluate
from bimanual_bench.graphs import scene_graph
from bimanual_bench.predictions import load_predictions, save_predictions
from bimanual_bench.scoring import PredictionsError, plot_confusion, plot_timeline, score, table_ii


class CountingAgent:
    """Deterministic: scores depend on the observation only (node and edge counts)."""

    window = 3

    def __init__(self):
        self.resets = []

    def reset(self, key):
        self.resets.append(key)

    def act(self, obs, info):
        scores = np.zeros((2, 14), np.float32)
        scores[0, len(obs.nodes) % 14] = 1.0
        scores[1, len(obs.edges) % 14] = 1.0
        return scores

    def act_batch(self, observations, infos):
        return np.stack([self.act(o, i) for o, i in zip(observations, infos)])


def _perfect(tiny, keys):
    out = {}
    for k in keys:
        labels = np.clip(tiny[k].labels, 0, None)
        out[k] = np.eye(14, dtype=np.float32)[labels.T]
    return out


def test_evaluate_online_and_batched_agree(tiny):
    agent = CountingAgent()
    online = evaluate(agent, tiny, folds=(1, 2), progress=False)
    keys = list(tiny.fold(1).test + tiny.fold(2).test)
    assert list(online.predictions) == keys and agent.resets == keys
    n_frames = sum(tiny[k].num_frames for k in keys)
    assert len(online.latencies_ms) == n_frames
    assert 0 < online.latency_ms_median <= online.latency_ms_p95
    batched = evaluate(CountingAgent(), tiny, folds=(1, 2), batched=True, progress=False)
    for k in keys:
        assert np.array_equal(online.predictions[k], batched.predictions[k])
        assert online.predictions[k].shape == (tiny[k].num_frames, 2, 14)


def test_evaluate_a_subset_of_recordings(tiny):
    """``recordings`` runs only those test episodes (in fold order), with the same scores as the full run."""
    keys = list(tiny.fold(1).test + tiny.fold(2).test)
    pick = [keys[-1], keys[0]]
    agent = CountingAgent()
    part = evaluate(agent, tiny, folds=(1, 2), recordings=pick, progress=False)
    full = evaluate(CountingAgent(), tiny, folds=(1, 2), progress=False)
    assert list(part.predictions) == [keys[0], keys[-1]] and agent.resets == [keys[0], keys[-1]]
    assert len(part.latencies_ms) == tiny[keys[0]].num_frames + tiny[keys[-1]].num_frames
    for k in pick:
        assert np.array_equal(part.predictions[k], full.predictions[k])
    with pytest.raises(PredictionsError, match="not among them"):
        evaluate(CountingAgent(), tiny, folds=(1,), recordings=[keys[-1]], progress=False)
    with pytest.raises(PredictionsError, match="none given"):
        evaluate(CountingAgent(), tiny, folds=(1,), recordings=[], progress=False)


def test_evaluate_the_validation_recordings(tiny):
    """``split="validation"`` runs each fold's validation take (for a submission's validation scores)."""
    val = evaluate(CountingAgent(), tiny, folds=(1,), split="validation", batched=True, progress=False)
    assert list(val.predictions) == list(tiny.fold(1).validation)
    assert not set(val.predictions) & set(tiny.fold(1).test)
    with pytest.raises(PredictionsError, match="split must be 'test' or 'validation'"):
        evaluate(CountingAgent(), tiny, folds=(1,), split="train", progress=False)


def test_score_pools_both_hands_and_all_folds(tiny):
    result = evaluate(CountingAgent(), tiny, progress=False)
    report = score(result.predictions, tiny)
    y_true, y_pred = [], []
    for k in tiny.keys:
        labels = tiny[k].labels
        pred = result.predictions[k].argmax(axis=2)
        for t in range(labels.shape[1]):
            for hand in range(2):
                if labels[hand, t] >= 0:
                    y_true.append(labels[hand, t])
                    y_pred.append(pred[t, hand])
    expected = f1_score(y_true, y_pred, labels=list(range(14)), average="macro", zero_division=0)
    assert report.top1["macro"]["f1"] == pytest.approx(expected, abs=1e-12)
    assert report.top1["frames"] == len(y_true)
    assert set(report.per_fold) == {1, 2, 3, 4, 5, 6}
    mean, std = report.fold_mean_std("top1_macro_f1")
    assert mean == pytest.approx(np.mean([v["top1_macro_f1"] for v in report.per_fold.values()]))
    assert report.top3["macro"]["f1"] >= report.top1["macro"]["f1"]
    summary = report.summary()
    for key in ("top1_macro_f1", "top3_macro_f1", "f1@10", "f1@25", "f1@50", "f1@50_pooled", "edit"):
        assert 0.0 <= summary[key] <= 1.0
    assert summary["f1@10"] >= summary["f1@25"] >= summary["f1@50"]
    assert report.confusion_top1.shape == (14, 14)
    table = report.table_i()
    assert "macro avg" in table and "| idle" in table
    assert "reference" in table_ii({"reference": report})
    assert "paper" not in table_ii({"reference": report})
    lines = table_ii({"reference": report, "sizes": report, "centroids": report}, paper=True).splitlines()
    paper = [line.split("|")[1:4] for line in lines if "paper (real data)" in line]
    assert [[c.strip() for c in row] for row in paper] == [
        ["paper (real data): reference", "0.63", "0.86"],
        ["paper (real data): centroids (its code: sizes)", "0.31", "0.55"],
    ]  # no row for centroids: the paper's number is the sizes variant's


def test_perfect_predictions_score_one(tiny):
    report = score(_perfect(tiny, tiny.keys), tiny)
    assert report.top1["macro"]["f1"] == 1.0
    assert report.segmental["per-sequence"]["f1@50"] == 1.0
    assert report.segmental["pooled"]["f1@50"] == 1.0
    assert report.segmental["per-sequence"]["edit"] == 1.0
    assert np.allclose(np.diag(report.confusion_top1), 1.0)


def test_bad_predictions_name_the_recording(tiny):
    keys = tiny.fold(1).test
    good = _perfect(tiny, keys)
    with pytest.raises(PredictionsError, match=f"no predictions for recording {keys[1]}"):
        score({k: v for k, v in good.items() if k != keys[1]}, tiny, folds=(1,))
    with pytest.raises(PredictionsError, match="not a recording of tiny-test"):
        score({**good, "subject_1/task_3_k_pouring/take_0": good[keys[0]]}, tiny, folds=(1,))
    with pytest.raises(PredictionsError, match="not a test recording of folds"):
        score({**good, tiny.fold(2).test[0]: good[keys[0]]}, tiny, folds=(1,))
    bad = dict(good)
    bad[keys[0]] = good[keys[0]][:, 0]
    with pytest.raises(PredictionsError, match=f"{keys[0]}: scores have shape"):
        score(bad, tiny, folds=(1,))
    bad[keys[0]] = good[keys[0]].copy()
    bad[keys[0]][2, 1, 3] = np.nan
    with pytest.raises(PredictionsError, match=f"{keys[0]}: NaN or infinite scores at frame 2"):
        score(bad, tiny, folds=(1,))


def test_predictions_file_round_trip_and_damage(tmp_path, tiny):
    preds = _perfect(tiny, tiny.fold(1).test)
    path = save_predictions(tmp_path / "p.npz", preds)
    back = load_predictions(path)
    assert set(back) == set(preds) and all(np.array_equal(back[k], preds[k]) for k in preds)
    path.write_bytes(path.read_bytes()[:50])
    with pytest.raises(PredictionsError, match="not a readable predictions"):
        load_predictions(path)


def test_figures_are_written(tmp_path, tiny):
    preds = _perfect(tiny, tiny.keys)
    report = score(preds, tiny)
    png = plot_confusion(report.confusion_top1, tmp_path / "cm.png", title="top-1")
    timeline = plot_timeline(tiny, preds, tiny.keys[0], tmp_path / "timeline.png")
    for p in (png, timeline):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000


class OnlyAct:
    """The smallest agent: ``act`` and nothing else (all settings default)."""

    def act(self, obs, info):
        return np.zeros((2, 14), np.float32)


def test_agent_protocols():
    assert isinstance(CountingAgent(), Agent) and isinstance(CountingAgent(), BatchAgent)
    assert isinstance(OnlyAct(), Agent) and not isinstance(OnlyAct(), BatchAgent)
    assert check_agent(OnlyAct()) == AgentSettings(window=1, include_boxes=False, context=())
    assert check_agent(CountingAgent(), batched=True) == AgentSettings(window=3)


def test_evaluate_checks_the_agent_and_names_what_is_missing(tiny):
    class NoAct:
        window = 3

    class NotCallable:
        act = 5

    class BadReset(OnlyAct):
        reset = 3

    with pytest.raises(TypeError, match=r"NoAct does not implement the Agent protocol: it has no act\(\) method"):
        evaluate(NoAct(), tiny, folds=(1,), progress=False)
    with pytest.raises(TypeError, match=r"NotCallable does not implement the Agent protocol: it has no act\(\)"):
        evaluate(NotCallable(), tiny, folds=(1,), progress=False)
    with pytest.raises(TypeError, match=r"OnlyAct does not implement the BatchAgent protocol: it has no act_batch\(\)"):
        evaluate(OnlyAct(), tiny, folds=(1,), batched=True, progress=False)
    with pytest.raises(TypeError, match=r"NoAct does not .* no act\(\) and act_batch\(\) method"):
        evaluate(NoAct(), tiny, folds=(1,), batched=True, progress=False)
    with pytest.raises(TypeError, match="BadReset.reset must be a method"):
        evaluate(BadReset(), tiny, folds=(1,), progress=False)
    for attribute, value, error, message in [
        ("window", 0, ValueError, "W.window: window must be at least 1 frame, got 0"),
        ("window", 2.5, TypeError, "W.window: window must be a whole number of frames, got 2.5"),
        ("include_boxes", "yes", TypeError, "W.include_boxes must be True or False, got 'yes'"),
        ("context", ("floor",), ValueError, "W.context: unknown context node 'floor'"),
        ("context", 7, TypeError, "W.context must be a sequence of context node names, got 7"),
    ]:
        agent = type("W", (OnlyAct,), {attribute: value})()
        with pytest.raises(error, match=message):
            evaluate(agent, tiny, folds=(1,), progress=False)


def test_evaluate_makes_the_environment_the_agent_asks_for(tiny):
    """The agent's ``window`` and ``include_boxes`` are the environment's arguments: its observations are the
    windowed graphs of :func:`scene_graph` with the box columns."""

    class Watcher(OnlyAct):
        window = 4
        include_boxes = True

        def __init__(self):
            self.seen = []

        def act(self, obs, info):
            self.seen.append((info["recording"], info["frame"], obs))
            return super().act(obs, info)

    agent = Watcher()
    evaluate(agent, tiny, folds=(2,), progress=False)
    assert len(agent.seen) == sum(tiny[k].num_frames for k in tiny.fold(2).test)
    for key, t, obs in agent.seen[::7]:
        g = scene_graph(tiny[key], t, window=4)
        assert np.array_equal(obs.nodes[:, :16], g.node_features()) and obs.nodes.shape[1] == 16 + 7
        assert np.array_equal(obs.edges, g.edge_features())
        assert np.array_equal(obs.edge_links, np.stack([g.senders, g.receivers], 1))
