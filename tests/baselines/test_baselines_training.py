"""Training samples and batches, mirroring, early stopping, prediction and checkpoints of the graph network."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch
from builders import make_recording, train_reading_recordings

from baselines.graph_network import (
    CheckpointError,
    GraphInputs,
    hand_samples,
    keep_one_in,
    load_checkpoint,
    make_batch,
    predict,
    save_checkpoint,
    train,
    training_loss,
)
from baselines.graph_network import training as training_module
from baselines.graph_network.training import (
    Samples,
    build_model,
    edge_groups,
    make_pieces,
    piece_edges,
    validation_set,
)
from baselines.registry import experiment
from bimanual_bench import vocab
from bimanual_bench.data import Dataset

IDLE, HOLD, LIFT = vocab.ACTION_ID["idle"], vocab.ACTION_ID["hold"], vocab.ACTION_ID["lift"]
TINY = {"latent_size": 8, "num_steps": 2, "max_iterations": 6, "eval_every": 2, "patience": 2, "val_samples": 64}


def test_keep_one_in_three_of_idle_and_hold():
    labels = np.array([IDLE] * 9 + [HOLD] * 6 + [LIFT] * 4)
    labels = labels[np.random.default_rng(0).permutation(len(labels))]
    keep = keep_one_in(labels, (IDLE, HOLD), 3)
    assert (labels[keep] == IDLE).sum() == 3 and (labels[keep] == HOLD).sum() == 2 and (labels[keep] == LIFT).sum() == 4
    idle_positions = np.flatnonzero(labels == IDLE)
    assert list(np.flatnonzero(keep & (labels == IDLE))) == list(idle_positions[[0, 3, 6]])  # 1st, 4th, 7th
    assert keep_one_in(np.array([IDLE] * 10), (IDLE,), 3).sum() == 4  # ceil(10 / 3)


def _recording(key, labels):
    """Three frames: RightHand left of a bowl and touching it (frames 0, 1), no relation at all in frame 2."""
    frames = [["RightHand_0", "LeftHand_1", "bowl_2"]] * 3
    rel = {(0, 2): ["left of", "contact"], (2, 0): ["right of", "contact"]}
    return make_recording(frames, [rel, rel, {}], key=key, labels=np.asarray(labels, dtype=np.int16))


def test_batch_drops_unlabelled_and_edgeless_and_subsamples(tiny):
    config = experiment("no-temporal", "quick")
    rec = _recording("subject_1/task_1_k_cooking/take_0", [[LIFT, -1, LIFT], [IDLE, IDLE, IDLE]])
    ds = Dataset("t", (rec,), "1" * 64)
    samples = hand_samples(ds, ds.keys)
    assert list(samples.hands) == [0, 0, 0, 1, 1, 1] and list(samples.labels) == [LIFT, -1, LIFT, IDLE, IDLE, IDLE]
    inputs, labels, kept = make_batch(ds.scene_graphs, samples, config)
    # frame 1 right: unlabelled; frame 2: no edges (both hands); left idle at frames 0, 1: 1st kept, 2nd dropped
    assert list(kept.frames) == [0, 0] and list(kept.hands) == [0, 1]
    assert labels.tolist() == [LIFT, IDLE] and inputs.num_graphs == 2
    # the real dataset-sized rule: at most batch_size samples, idle/hold thinned
    pool = hand_samples(tiny, tiny.fold(1).train)
    inputs, labels, kept = make_batch(tiny.scene_graphs, pool.take(slice(0, 512)), experiment("reference", "quick"))
    chunk = pool.take(slice(0, 512))
    labelled = chunk.labels[chunk.labels >= 0]
    assert len(labels) <= 512 and (kept.labels >= 0).all()
    assert (labels == IDLE).sum() <= int(np.ceil((labelled == IDLE).sum() / 3))


def test_left_hand_sample_is_the_mirrored_graph():
    rec = _recording("subject_1/task_1_k_cooking/take_0", [[LIFT] * 3, [HOLD] * 3])
    ds = Dataset("t", (rec,), "1" * 64)
    samples = Samples(np.array([0, 0]), np.array([0, 1]), np.array([LIFT, HOLD]))
    inputs, labels, _ = make_batch(ds.scene_graphs, samples, experiment("no-temporal", "quick", keep_one_in=1))
    classes = inputs.nodes.argmax(1).view(2, 3)
    names = [[vocab.OBJECTS[c] for c in row] for row in classes.tolist()]
    assert names[0] == ["RightHand", "LeftHand", "bowl"]
    assert names[1] == ["LeftHand", "RightHand", "bowl"]  # the hands swap
    edges = inputs.edges.view(2, 2, 16)  # two edges per graph: node 0 -> bowl, bowl -> node 0
    left_of, right_of, contact = (
        vocab.RELATION_ID["left of"],
        vocab.RELATION_ID["right of"],
        vocab.RELATION_ID["contact"],
    )
    assert edges[0, 0, left_of] == 1 and edges[0, 0, right_of] == 0
    assert edges[1, 0, left_of] == 0 and edges[1, 0, right_of] == 1  # left/right of swap
    assert edges[0, 0, contact] == edges[1, 0, contact] == 1  # nothing else changes
    assert labels.tolist() == [LIFT, HOLD]  # the target of the mirrored graph is the left hand's action


def test_prediction_rows_come_from_graph_and_mirrored_graph(tiny):
    config = experiment("reference", "quick", latent_size=16)
    torch.manual_seed(0)
    model = build_model(config).eval()
    keys = tiny.fold(2).test[:3]
    preds = predict(model, tiny, keys, config, progress=False)
    graphs = tiny.scene_graphs
    for key in keys:
        i = tiny.index(key)
        frames = np.arange(graphs.recording_starts[i], graphs.recording_starts[i + 1])
        assert preds[key].shape == (len(frames), 2, 14) and preds[key].dtype == np.float32
        for hand in (0, 1):
            batch = graphs.batch(frames, window=10, mirror=hand == 1)
            with torch.no_grad():
                expect = torch.softmax(model(GraphInputs.from_batch(batch))[-1], -1).numpy()
            expect[batch.n_edge == 0] = 0.0  # an edgeless graph gets no prediction: all zeros
            np.testing.assert_allclose(preds[key][:, hand], expect, rtol=1e-5, atol=1e-6)
    assert not np.allclose(preds[keys[0]][:, 0], preds[keys[0]][:, 1])


def test_edgeless_graph_scores_zero():
    rec = _recording("subject_1/task_1_k_cooking/take_0", [[LIFT] * 3, [HOLD] * 3])
    ds = Dataset("t", (rec,), "1" * 64)
    config = experiment("no-temporal", "quick", latent_size=8)
    preds = predict(build_model(config), ds, ds.keys, config, progress=False)[rec.key]
    assert np.all(preds[2] == 0)  # frame 2 has no relation
    np.testing.assert_allclose(preds[:2].sum(-1), 1.0, rtol=1e-5)


def test_train_reads_no_test_recording_and_keeps_best_state(tiny, monkeypatch):
    fold = tiny.fold(3)
    config = experiment("reference", "quick", **TINY)
    result = train_reading_recordings(train, monkeypatch, tiny, fold, config, seed=5, progress=False)
    vals = [h["val_loss"] for h in result.history]
    assert result.best_val_loss == min(vals)
    assert result.best_iteration == result.history[int(np.argmin(vals))]["iteration"]
    batches, _ = validation_set(tiny, fold.validation, config, np.random.default_rng([5, 2]))
    assert training_module.validation_loss(result.model, batches) == pytest.approx(result.best_val_loss, rel=1e-6)
    assert set(result.history[0]) == {"iteration", "loss", "val_loss", "samples_per_s"}


def test_training_is_deterministic_given_the_seed(tiny):
    config = experiment("no-temporal", "quick", **TINY)
    a = train(tiny, tiny.fold(1), config, seed=3, progress=False).model.state_dict()
    b = train(tiny, tiny.fold(1), config, seed=3, progress=False).model.state_dict()
    c = train(tiny, tiny.fold(1), config, seed=4, progress=False).model.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_early_stopping_patience(tiny):
    config = experiment("no-temporal", "quick", **{**TINY, "max_iterations": 200, "eval_every": 1, "patience": 1})
    result = train(tiny, tiny.fold(1), config, seed=0, progress=False)
    assert result.stopped_early and result.iterations < 200
    assert result.history[-1]["val_loss"] >= result.best_val_loss


def test_validation_set_is_fixed_and_capped(tiny):
    config = experiment("reference", "quick", val_samples=20)
    keys = tiny.fold(1).validation
    a, n = validation_set(tiny, keys, config, np.random.default_rng(7))
    b, _ = validation_set(tiny, keys, config, np.random.default_rng(7))
    assert n == 20 and sum(len(y) for _, y in a) == 20
    assert all(torch.equal(ya, yb) for (_, ya), (_, yb) in zip(a, b))
    assert all((y >= 0).all() for _, y in a)


def test_large_validation_sets_are_rebuilt_per_check_with_the_same_loss(tiny, monkeypatch):
    config = experiment("reference", "quick", latent_size=8, predict_batch=16)
    keys = tiny.fold(1).validation
    kept, n = validation_set(tiny, keys, config, np.random.default_rng(7))
    monkeypatch.setattr(training_module, "PREPARED_VALIDATION_EDGES", 0)
    lazy, n_lazy = validation_set(tiny, keys, config, np.random.default_rng(7))
    assert kept.prepared and not lazy.prepared and n == n_lazy and len(kept) == len(lazy) > 2
    torch.manual_seed(0)
    model = build_model(config)
    loss = training_module.validation_loss(model, kept)
    assert training_module.validation_loss(model, lazy) == loss
    assert training_module.validation_loss(model, lazy[:2]) == training_module.validation_loss(model, kept[:2])


def test_checkpoint_round_trip_and_refusals(tiny, tmp_path):
    config = experiment("contact", "quick", latent_size=8)
    torch.manual_seed(0)
    model = build_model(config)
    meta = {
        "config": config.to_dict(),
        "dataset": {"id": tiny.id, "content_hash": tiny.content_hash},
        "fold": 2,
        "seed": 7,
    }
    save_checkpoint(tmp_path, model, meta)
    state = torch.load(tmp_path / "weights.pt", weights_only=True)  # plain tensors, no pickled code
    assert set(state) == set(model.state_dict())
    loaded, got = load_checkpoint(tmp_path, dataset=tiny, preset="quick", model_name="contact", fold=2)
    assert got["seed"] == 7 and got["config"] == config.to_dict()
    assert all(torch.equal(loaded.state_dict()[k], v) for k, v in model.state_dict().items())

    other = Dataset(tiny.id, tiny.recordings, "f" * 64)
    with pytest.raises(CheckpointError, match="dataset content hash"):
        load_checkpoint(tmp_path, dataset=other)
    with pytest.raises(CheckpointError, match="preset is 'quick', expected 'paper'"):
        load_checkpoint(tmp_path, preset="paper")
    with pytest.raises(CheckpointError, match="fold"):
        load_checkpoint(tmp_path, fold=3)
    (tmp_path / "weights.pt").write_bytes((tmp_path / "weights.pt").read_bytes()[:-10])
    with pytest.raises(CheckpointError, match="does not match"):
        load_checkpoint(tmp_path)
    (tmp_path / "checkpoint.json").write_text(json.dumps({"format": "something else"}))
    with pytest.raises(CheckpointError, match="not a"):
        load_checkpoint(tmp_path)
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path / "nowhere")


def test_edge_groups():
    assert [g.tolist() for g in edge_groups(np.array([3, 4, 2, 6, 1]), 7)] == [[0, 1], [2], [3, 4]]
    assert [g.tolist() for g in edge_groups(np.array([9, 1]), 5)] == [[0], [1]]  # a larger graph goes alone
    assert [g.tolist() for g in edge_groups(np.array([3, 4]), None)] == [[0, 1]]
    assert [g.tolist() for g in edge_groups(np.array([3, 4]), 7)] == [[0, 1]]


def test_pieces_add_up_to_the_batch_gradient(tiny):
    """A batch run as pieces (``max_batch_edges``) gives the whole batch's loss and gradient (float64: exact up to
    summation order), and the same samples in the same order."""
    config = experiment("reference", "quick", latent_size=16, num_steps=3, max_batch_edges=None)
    pool = hand_samples(tiny, tiny.fold(1).train).take(slice(0, 96))
    inputs, labels, _ = make_batch(tiny.scene_graphs, pool, config)
    limit = len(inputs.edge_code) // 4
    pieces = make_pieces(tiny.scene_graphs, pool, replace(config, train=replace(config.train, max_batch_edges=limit)))
    assert len(pieces) >= 4 and torch.equal(torch.cat([lab for _, lab in pieces]), labels)
    assert all(len(g.edge_code) <= limit for g, _ in pieces)
    assert len(make_pieces(tiny.scene_graphs, pool, config)) == 1

    def grads(parts):
        torch.manual_seed(3)
        model = build_model(config).double()
        n = sum(len(lab) for _, lab in parts)
        total = 0.0
        for g, lab in parts:
            g.node_types, g.edge_codes = g.node_types.double(), g.edge_codes.double()
            loss = training_loss(model(g), lab) * (len(lab) / n)
            loss.backward()
            total += float(loss.detach())
        return total, {k: p.grad for k, p in model.named_parameters()}

    whole_loss, whole = grads([(inputs, labels)])
    split_loss, split = grads(pieces)
    assert split_loss == pytest.approx(whole_loss, rel=1e-12)
    for k, grad in whole.items():
        torch.testing.assert_close(split[k], grad, rtol=1e-9, atol=1e-12)


def test_training_in_pieces_follows_the_whole_batch_curve(tiny):
    """``train`` with ``max_batch_edges`` takes the same steps as without (float32: equal up to rounding)."""
    config = experiment("reference", "quick", **{**TINY, "max_iterations": 6, "eval_every": 2})
    whole = train(tiny, tiny.fold(2), config, seed=1, progress=False)
    split = train(
        tiny,
        tiny.fold(2),
        replace(config, train=replace(config.train, max_batch_edges=300)),
        seed=1,
        progress=False,
    )
    for a, b in zip(whole.history, split.history, strict=True):
        assert b["loss"] == pytest.approx(a["loss"], rel=1e-4) and b["val_loss"] == pytest.approx(
            a["val_loss"], rel=1e-4
        )


def test_one_step_symbolic_models_run_whole_batches():
    """Pieces bound per-edge tensors; a 1-step model on symbolic nodes has none (it works per triple), so it runs
    whole batches, and every other model the configured limit."""
    assert piece_edges(experiment("reference", "quick", num_steps=1)) is None
    assert piece_edges(experiment("no-temporal", "quick", num_steps=1)) is None
    assert piece_edges(experiment("centroids", "quick", num_steps=1, max_batch_edges=900)) == 900
    assert piece_edges(experiment("sizes", "quick", num_steps=1, max_batch_edges=900)) == 900
    assert piece_edges(experiment("reference", "quick", num_steps=2, max_batch_edges=900)) == 900
    assert piece_edges(experiment("reference", "paper")) == 16_000


@pytest.mark.parametrize("steps", [1, 4])
def test_float64_loss_curve_in_pieces_equals_the_straightforward_whole_batch(tiny, steps):
    """The training step as the trainer runs it (split-weight pass, batch in pieces, gradients added, Adam) follows
    the straightforward implementation (literal concatenations, one pass per batch) within 1e-9 in float64, over
    12 Adam steps on real 10-frame windows."""
    config = experiment("reference", "quick", latent_size=16, num_steps=steps, max_batch_edges=300)
    whole_config = replace(config, train=replace(config.train, max_batch_edges=None))
    pool = hand_samples(tiny, tiny.fold(1).train)
    rng = np.random.default_rng(5)
    chunks = [pool.take(rng.permutation(len(pool))[:48]) for _ in range(12)]

    def curve(cfg, naive):
        torch.manual_seed(4)
        model = build_model(cfg).double()
        opt = torch.optim.Adam(model.parameters(), lr=1e-3)
        losses = []
        for chunk in chunks:
            parts = make_pieces(tiny.scene_graphs, chunk, cfg)
            n, total = sum(len(lab) for _, lab in parts), 0.0
            opt.zero_grad()
            for g, lab in parts:
                g.node_types, g.edge_codes = g.node_types.double(), g.edge_codes.double()
                loss = training_loss(model(g, naive=naive), lab) * (len(lab) / n)
                loss.backward()
                total += float(loss.detach())
            opt.step()
            losses.append(total)
        return np.array(losses), len(parts)

    (fast, pieces), (straight, one) = curve(config, False), curve(whole_config, True)
    assert one == 1 and (pieces == 1 if steps == 1 else pieces >= 3)  # a 1-step symbolic model runs whole batches
    assert np.abs(fast - straight).max() < 1e-9
    assert fast[-3:].mean() < fast[:3].mean()  # it trains
