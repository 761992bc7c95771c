"""The template baseline and the graph-network agent, through the benchmark's evaluation runner."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from builders import make_recording

from baselines.graph_network import predict
from baselines.graph_network.agent import GraphNetworkAgent
from baselines.graph_network.training import build_model
from baselines.registry import experiment
from baselines.template import FEATURES, TemplateAgent, bag_of_relations, observation_features
from bimanual_bench import vocab
from bimanual_bench.data import Dataset
from bimanual_bench.env import BimanualActionsEnv
from bimanual_bench.evaluation import evaluate
from bimanual_bench.graphs import SceneGraphs
from bimanual_bench.scoring import score


@pytest.fixture(scope="module")
def sim_keyed(tiny):
    """The tiny dataset under a simulated id: its keys are the simulator's, so their context boxes are known."""
    return Dataset("bimacs-sim-mini-v1", tiny.recordings, tiny.content_hash)


def test_bag_of_relations_of_each_hand():
    frames = [["RightHand_0", "LeftHand_1", "bowl_2"]]
    rel = [{(0, 2): ["contact", "left of"], (1, 2): ["above"], (2, 0): ["contact", "right of"]}]
    rec = make_recording(frames, rel)
    b = SceneGraphs([rec]).batch([0], window=1)
    x = bag_of_relations(b.node_class, b.edge_features(), b.senders, b.receivers, b.edge_graph(), 1)[0]
    bowl = vocab.OBJECT_ID["bowl"]
    on = {divmod(int(i), 16) for i in np.flatnonzero(x)}
    assert on == {(bowl, vocab.RELATION_ID["contact"]), (bowl, vocab.RELATION_ID["left of"])}
    mirrored = SceneGraphs([rec]).batch([0], window=1, mirror=True)
    y = bag_of_relations(
        mirrored.node_class, mirrored.edge_features(), mirrored.senders, mirrored.receivers, mirrored.edge_graph(), 1
    )[0]
    assert {divmod(int(i), 16) for i in np.flatnonzero(y)} == {(bowl, vocab.RELATION_ID["above"])}


def test_template_agent_through_the_evaluation_runner(tiny):
    fold = tiny.fold(1)
    agent = TemplateAgent.fit(tiny, fold.train, seed=1, epochs=2)
    batched = evaluate(agent, tiny, folds=[1], batched=True, progress=False)
    stepped = evaluate(agent, tiny, folds=[1], batched=False, progress=False)
    assert set(batched.predictions) == set(fold.test)
    for key in fold.test:
        np.testing.assert_allclose(batched.predictions[key], stepped.predictions[key], rtol=1e-5, atol=1e-6)
    report = score(batched.predictions, tiny, [1])
    assert 0.0 <= report.summary()["top1_macro_f1"] <= 1.0
    env = BimanualActionsEnv(tiny, fold=1, split="test")
    obs, _ = env.reset()
    assert observation_features(obs).shape == (2, FEATURES)


def test_graph_network_agent_matches_batched_prediction(sim_keyed):
    """Every graph-network model (Table II and the context-node variants) runs online through the runner with the
    scores of the batch builder's graphs."""
    for name in ("reference", "no-temporal", "contact", "centroids", "sizes", "table-node", "head-node"):
        config = experiment(name, "quick", latent_size=16, num_steps=2)
        torch.manual_seed(0)
        model = build_model(config).eval()
        agent = GraphNetworkAgent(model, config)
        assert agent.window == config.model.window
        via_env = evaluate(agent, sim_keyed, folds=[2], batched=True, progress=False).predictions
        direct = predict(model, sim_keyed, sim_keyed.fold(2).test, config, progress=False)
        for key in direct:
            np.testing.assert_allclose(via_env[key], direct[key], rtol=1e-4, atol=1e-5)
        assert agent.context == tuple(config.model.context)


def test_context_node_agent_steps_online(sim_keyed):
    """A context-node model frame by frame (the leaderboard's latency path) gives the batched scores; an
    environment without the nodes is refused by name."""
    config = experiment("head-node", "quick", latent_size=16, num_steps=2)
    torch.manual_seed(1)
    model = build_model(config).eval()
    agent = GraphNetworkAgent(model, config)
    key = sim_keyed.fold(3).test[0]
    stepped = evaluate(agent, sim_keyed, folds=[3], recordings=[key], progress=False)
    direct = predict(model, sim_keyed, [key], config, progress=False)
    np.testing.assert_allclose(stepped.predictions[key], direct[key], rtol=1e-4, atol=1e-5)
    assert stepped.latency_ms_median > 0
    env = BimanualActionsEnv(sim_keyed, fold=3, split="test", window=config.model.window)
    obs, info = env.reset(options={"recording": key})
    with pytest.raises(ValueError, match="18-class one-hot"):
        agent.act(obs, info)


def test_template_command_trains_scores_and_writes_predictions(tiny, monkeypatch, tmp_path, capsys):
    """``bimanual-bench-baselines template``: fold k's agent is the template fitted with seed 100*seed + k, its
    predictions are the evaluation runner's, and the printed figures are those predictions' scores."""
    import bimanual_bench
    from baselines.cli import main
    from bimanual_bench.predictions import load_predictions

    monkeypatch.setattr(bimanual_bench, "load_dataset", lambda *a, **k: tiny)
    out = tmp_path / "template.npz"
    args = ["template", "--dataset", "tiny", "--folds", "2", "--seed", "1", "--out", str(out), "--no-progress"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    saved = load_predictions(out)
    assert sorted(saved) == sorted(tiny.fold(2).test)
    agent = TemplateAgent.fit(tiny, tiny.fold(2).train, seed=102)
    direct = evaluate(agent, tiny, folds=[2], batched=True, progress=False).predictions
    for key in direct:
        assert saved[key].shape == (tiny[key].num_frames, 2, 14)
        np.testing.assert_allclose(saved[key], direct[key], rtol=0, atol=1e-6)
    summary = score(direct, tiny, [2]).summary()
    assert f"macro F1 {summary['top1_macro_f1']:.3f} (top-1) / {summary['top3_macro_f1']:.3f} (top-3)" in printed
    assert all(action in printed for action in vocab.ACTIONS)  # Table I: one row per action
    assert f"predictions written to {out}" in printed


def test_presets_command_lists_every_preset_and_model_with_its_configuration(capsys):
    import json

    from baselines.cli import main
    from baselines.presets import PRESETS
    from baselines.registry import ALL_MODELS

    assert main(["presets"]) == 0
    lines = capsys.readouterr().out.splitlines()
    tables: dict[str, dict[str, dict]] = {}
    body: list[str] = []
    for line in lines:
        if not line.startswith("  "):
            name, description = line.split(": ", 1)
            assert description == PRESETS[name].description
            tables[name] = {}
        elif not line.startswith("   "):  # "  model: {" then the configuration, indented JSON (#28 item 10)
            model, first = line.strip().split(": ", 1)
            body = [first]
            tables[name][model] = body
        else:
            body.append(line)
    tables = {p: {m: json.loads("\n".join(b)) for m, b in t.items()} for p, t in tables.items()}
    assert list(tables) == list(PRESETS) and all(list(t) == list(ALL_MODELS) for t in tables.values())
    quick = tables["quick"]["reference"]
    assert quick["preset"] == "quick" and quick["model_name"] == "reference"
    assert quick["model"]["latent_size"] == 64 and quick["model"]["num_steps"] == 1 and quick["model"]["window"] == 10
    assert quick["train"]["max_iterations"] == 3000 and quick["train"]["eval_every"] == 25
    paper = tables["paper"]["reference"]["model"]
    assert (paper["latent_size"], paper["num_layers"], paper["num_steps"]) == (256, 2, 10)
    assert tables["quick"]["no-temporal"]["model"]["window"] == 1
    assert tables["quick"]["contact"]["model"]["features"] == "contact"
