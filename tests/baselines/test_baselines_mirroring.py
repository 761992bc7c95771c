"""The baselines' mirroring rule (issue #33): new configurations use the mirror image, a v1 record (no
``mirroring`` field) reads as v1's ``lateral-bits`` and is trained, predicted and scored with it, never silently
with the new rule."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from baselines.experiment import ConfigError, ExperimentConfig, ModelConfig
from baselines.graph_network import load_checkpoint, predict, save_checkpoint
from baselines.graph_network.agent import GraphNetworkAgent
from baselines.graph_network.model import GraphInputs
from baselines.graph_network.training import build_model
from baselines.registry import experiment
from bimanual_bench import vocab
from bimanual_bench.env import BimanualActionsEnv


def _v1_record(config: ExperimentConfig) -> dict:
    """``config``'s record as v1 wrote it: no ``mirroring`` field."""
    d = config.to_dict()
    del d["model"]["mirroring"]
    return d


def test_new_configs_mirror_and_v1_records_read_as_lateral_bits():
    config = experiment("centroids", "quick")
    assert config.model.mirroring == "mirror-image" and config.to_dict()["model"]["mirroring"] == "mirror-image"
    old = _v1_record(config)
    legacy = ExperimentConfig.from_dict(old)
    assert legacy.model.mirroring == "lateral-bits"
    assert legacy.to_dict() == old  # a v1 record round-trips unchanged, and differs from the new one
    assert old != config.to_dict()  # so reproduce refuses to reuse a v1 pair ("made with another configuration")
    assert experiment("centroids", "quick", mirroring="lateral-bits").to_dict() == old  # v1 is reachable
    with pytest.raises(ConfigError, match="model field 'mirroring': unknown rule 'flip'"):
        ModelConfig(mirroring="flip")


def _scores(model, batch) -> np.ndarray:
    with torch.no_grad():
        out = torch.softmax(model(GraphInputs.from_batch(batch))[-1], -1).numpy()
    out[batch.n_edge == 0] = 0.0  # an edgeless graph gets no prediction
    return out


def test_a_v1_checkpoint_predicts_and_acts_with_v1s_rule(tiny, tmp_path):
    new = experiment("centroids", "quick", latent_size=8, num_steps=1)
    torch.manual_seed(0)
    model = build_model(new).eval()
    meta = {"config": _v1_record(new), "dataset": {"id": tiny.id, "content_hash": tiny.content_hash}}
    save_checkpoint(tmp_path, model, {**meta, "fold": 2, "seed": 0})
    loaded, got = load_checkpoint(tmp_path, dataset=tiny, fold=2)
    old = ExperimentConfig.from_dict(got["config"])
    assert old.model.mirroring == "lateral-bits"

    key = tiny.fold(2).test[0]
    i, graphs = tiny.index(key), tiny.scene_graphs
    frames = np.arange(graphs.recording_starts[i], graphs.recording_starts[i + 1])
    by_rule = {
        rule: _scores(loaded, graphs.batch(frames, window=10, mirror=True, features="centroids", mirroring=rule))
        for rule in ("lateral-bits", "mirror-image")
    }
    assert not np.allclose(by_rule["lateral-bits"], by_rule["mirror-image"])  # the rule matters for this model
    for config, rule in ((old, "lateral-bits"), (new, "mirror-image")):
        left = predict(loaded, tiny, [key], config, progress=False)[key][:, 1]
        np.testing.assert_allclose(left, by_rule[rule], rtol=1e-5, atol=1e-6)

    # the agent of the environment: the left hand's view by the checkpoint's rule
    env = BimanualActionsEnv(tiny, fold=2, split="test", window=10, include_boxes=True)
    obs, _ = env.reset(options={"recording": key})
    observations = [obs]
    for _ in range(4):
        obs, *_ = env.step(np.zeros((2, vocab.NUM_ACTIONS), np.float32))
        observations.append(obs)
    for config, rule in ((old, "lateral-bits"), (new, "mirror-image")):
        agent = GraphNetworkAgent(loaded, config)
        assert agent.mirroring == rule
        left = agent.act_batch(observations, [{}] * len(observations))[:, 1]
        np.testing.assert_allclose(left, by_rule[rule][:5], rtol=1e-4, atol=1e-5)


def test_baselines_submissions_state_their_rule():
    """New entries say ``mirror-image`` (the frame baselines' rule: the package's default; a run's entries say the
    rule of its checkpoints' configuration: test_baselines_submission)."""
    from baselines import submission
    from bimanual_bench.leaderboard.meta import meta_problems

    assert submission._meta_base("centroids")["mirroring"] == "mirror-image"
    v1 = json.loads(
        (Path(__file__).resolve().parents[2] / "leaderboards/bimacs-sim-v1/centroids/meta.json").read_text()
    )
    assert meta_problems({**v1, **submission._meta_base("centroids")}) == []
