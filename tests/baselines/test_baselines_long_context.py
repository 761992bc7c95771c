"""The extended models: configuration, the context-node graph network's inputs, and the long-context model (causal
online through the environment, the protocol, overfitting a small batch, checkpoints)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from builders import tiny_dataset

import bimanual_bench
from baselines import long_context
from baselines.experiment import ExperimentConfig
from baselines.graph_network import GraphInputs, build_model
from baselines.graph_network import predict as gn_predict
from baselines.graph_network import train as gn_train
from baselines.long_context import LongContextAgent, LongContextModel
from baselines.long_context import training as lc_training
from baselines.registry import ALL_MODELS, EXTENDED_MODELS, MODELS, experiment
from bimanual_bench.data import Dataset
from bimanual_bench.recording import Recording

TINY = {"latent_size": 8, "max_iterations": 4, "eval_every": 2, "patience": 2, "val_samples": 64}
TINY_SEQ = {"seq_hidden": 8, "seq_iterations": 6, "seq_eval_every": 2, "seq_batch": 4, "seq_max_frames": 8}


@pytest.fixture(scope="module")
def dataset():
    tiny = tiny_dataset()
    return Dataset("bimacs-sim-mini-v1", tiny.recordings, tiny.content_hash)  # sim keys: context boxes are known


@pytest.fixture(scope="module")
def trained(dataset):
    config = experiment("long-context", "quick", **TINY, **TINY_SEQ)
    return config, lc_training.train(dataset, dataset.fold(2), config, seed=3, progress=False)


def test_paper_models_unchanged_and_extended_models_configured():
    assert MODELS == ("reference", "contact", "centroids", "sizes", "no-temporal")
    assert EXTENDED_MODELS == ("table-node", "head-node", "long-context", "pyg-gine")
    assert ALL_MODELS == MODELS + EXTENDED_MODELS
    ref = experiment("reference", "quick").to_dict()
    assert ref["model"] == {
        "features": "all",
        "window": 10,
        "latent_size": 64,
        "num_layers": 2,
        "num_steps": 1,
        "mirroring": "mirror-image",  # new since v1 (#33): v1's records lack it (and read as "lateral-bits")
    }
    assert set(ref) == {"model_name", "preset", "model", "train"}  # the extended models add nothing to it
    for name in EXTENDED_MODELS:
        config = experiment(name, "quick", seq_hidden=16)
        assert ExperimentConfig.from_dict(config.to_dict()) == config
    assert experiment("table-node").model.context == ("table",) and experiment("table-node").model.node_size == 18
    assert experiment("head-node").model.context == ("head",)
    lc = experiment("long-context", "quick", seq_hidden=16)
    assert (
        lc.sequence.seq_hidden == 16
        and lc.model.context == ()
        and experiment("reference", seq_hidden=16).sequence is None
    )


def test_context_inputs_match_the_dense_encoding(dataset):
    config = experiment("head-node", "quick", latent_size=16, num_steps=2)
    graphs = dataset.context_scene_graphs(config.model.context)
    batch = graphs.batch(np.arange(40), window=3, mirror=np.arange(40) % 2 == 1)
    torch.manual_seed(0)
    model = build_model(config).eval()
    symbolic = GraphInputs.from_batch(batch)

    class Dense:  # the same graphs through from_batch's per-node (non-symbolic) route
        feature_mode = "centroids"

        def __getattr__(self, name):
            return getattr(batch, name)

        def node_features(self):
            return batch.node_features()

    with torch.no_grad():
        fast, dense = model(symbolic), model(GraphInputs.from_batch(Dense()))
    assert symbolic.triples is not None and symbolic.node_types.shape[1] == 18
    torch.testing.assert_close(fast, dense, rtol=1e-5, atol=1e-5)


def test_context_node_model_trains_and_predicts(dataset):
    config = experiment("table-node", "quick", **TINY)
    fold = dataset.fold(4)
    result = gn_train(dataset, fold, config, seed=1, progress=False)
    preds = gn_predict(result.model, dataset, fold.test, config, progress=False)
    assert set(preds) == set(fold.test) and all(p.shape == (dataset[k].num_frames, 2, 14) for k, p in preds.items())


def _prefix(rec: Recording, k: int) -> Recording:
    """The recording's first ``k`` frames."""
    m, p = int(rec.frame_offsets[k]), int(rec.pair_offsets[k])
    arrays = {
        name: getattr(rec, name)[:m]
        for name in ("class_ids", "instance_ids", "boxes", "past_boxes", "certainties", "detector_class", "colours")
    }
    return Recording(
        key=rec.key,
        fps=rec.fps,
        frame_offsets=rec.frame_offsets[: k + 1],
        instance_names=rec.instance_names,
        relations=rec.relations[:p],
        labels=rec.labels[:, :k],
        **arrays,
    )


def test_online_frame_by_frame_equals_the_batched_run_over_each_prefix(dataset, trained):
    config, result = trained
    model = result.model
    keys = dataset.fold(2).test
    batched = long_context.predict(model, dataset, keys, config, progress=False)
    online = bimanual_bench.evaluate(LongContextAgent(model, config), dataset, folds=[2], progress=False)
    whole = bimanual_bench.evaluate(LongContextAgent(model, config), dataset, folds=[2], batched=True, progress=False)
    for key in keys:
        np.testing.assert_allclose(online.predictions[key], batched[key], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(whole.predictions[key], batched[key], rtol=1e-5, atol=1e-6)
        rec = dataset[key]
        for k in (1, 2, rec.num_frames // 2 + 1):
            prefix = Dataset(dataset.id, (_prefix(rec, k),), "0" * 64)
            # the batched run over frames 0..k-1 alone gives frame k-1 what the online run gave it then
            cut = long_context.predict(model, prefix, [key], config, progress=False)[key]
            np.testing.assert_allclose(cut, batched[key][:k], rtol=1e-5, atol=1e-6)
            np.testing.assert_allclose(cut[-1], online.predictions[key][k - 1], rtol=1e-5, atol=1e-6)
        assert np.allclose(batched[key].sum(-1), 1.0, atol=1e-5)


def test_train_reads_no_test_recording_and_records_both_stages(dataset, trained, monkeypatch):
    config, result = trained
    read = []
    original = lc_training.frame_embeddings
    monkeypatch.setattr(
        lc_training,
        "frame_embeddings",
        lambda m, ds, keys, *a, **k: read.extend(keys) or original(m, ds, keys, *a, **k),
    )
    fold = dataset.fold(5)
    again = lc_training.train(dataset, fold, config, seed=3, progress=False)
    assert read and set(read) <= set(fold.train) | set(fold.validation) and not set(read) & set(fold.test)
    stages = {h["stage"] for h in again.history}
    assert stages == {"frames", "sequence"} and again.summary()["iterations"] == again.iterations
    assert isinstance(result.model, LongContextModel) and result.best_val_loss == min(
        h["val_loss"] for h in result.history if h["stage"] == "sequence"
    )


def test_sequence_loss_mask_moves_the_paper_filters_to_the_loss():
    config = experiment("long-context", "quick")
    idle, hold, lift = 0, 5, 3
    labels = np.array([idle] * 7 + [-1, lift, lift] + [hold] * 4)
    mask = lc_training._loss_mask(labels, config)
    assert np.flatnonzero(mask).tolist() == [0, 3, 6, 8, 9, 10, 13]  # 1st, 4th, 7th idle / hold; lifts; no -1
    steady = torch.zeros(5, 2, 14)
    present = torch.ones(5, 2, dtype=torch.bool)
    assert float(lc_training.smoothing_loss(steady, present)) == 0.0
    jump = steady.clone()
    jump[3:, 0, 0] = 100.0  # sequence 0 switches to class 0 at frame 3
    present[4:, 1] = False  # sequence 1 ends at frame 3 (padding after)
    # 7 pairs of present frames; one changes: class 0 by ln 14, the 13 others by ~97 (truncated at tau² = 16)
    expect = (np.log(14) ** 2 + 13 * 16.0) / 14 / 7
    assert float(lc_training.smoothing_loss(jump, present)) == pytest.approx(expect, rel=1e-5)


def test_tiny_temporal_model_overfits_a_small_batch():
    """Targets that need memory: each frame's target is the class of the input two frames earlier."""
    config = experiment("long-context", "quick", latent_size=8, seq_hidden=32)
    torch.manual_seed(0)
    model = long_context.build_model(config)
    g = torch.Generator().manual_seed(0)
    prototypes = torch.randn(14, 8, generator=g)
    ids = torch.randint(0, 14, (20, 8), generator=g)  # [T, B]
    x, y = prototypes[ids], torch.roll(ids, 2, dims=0)
    params = [p for p in model.parameters() if p.requires_grad]
    assert {id(p) for p in params} == {id(p) for p in (*model.gru.parameters(), *model.head.parameters())}
    optimizer = torch.optim.Adam(params, lr=0.02)
    for _ in range(120):
        logits, _ = model(x)
        loss = torch.nn.functional.cross_entropy(logits[2:].reshape(-1, 14), y[2:].reshape(-1))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        logits, _ = model(x)
    assert float(loss.detach()) < 0.05 and bool((logits[2:].argmax(-1) == y[2:]).all())


def test_checkpoint_weights_load_into_build_model(trained, tmp_path):
    from baselines.graph_network.checkpoint import WEIGHTS, save_checkpoint

    config, result = trained
    save_checkpoint(tmp_path, result.model, {"config": config.to_dict()})
    fresh = long_context.build_model(ExperimentConfig.from_dict(config.to_dict()))
    fresh.load_state_dict(torch.load(tmp_path / WEIGHTS, weights_only=True), strict=True)
    for a, b in zip(fresh.state_dict().values(), result.model.state_dict().values()):
        assert torch.equal(a, b)
