"""The graph network: structure, parameter count, initialisation, exactness of the fast forward, loss, learning."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from baselines.graph_network import (
    EncodeProcessDecode,
    GraphInputs,
    count_parameters,
    mlp,
    step_losses,
    training_loss,
)
from baselines.graph_network.training import build_model
from baselines.registry import experiment


def _inputs(tiny, features="all", window=10, n=24, mirror=None, dtype=torch.float32):
    graphs = tiny.scene_graphs
    frames = np.linspace(0, graphs.num_frames - 1, n).astype(int)
    mirror = np.arange(n) % 2 == 1 if mirror is None else mirror
    batch = graphs.batch(frames, window=window, mirror=mirror, features=features)
    g = GraphInputs.from_batch(batch, keep=batch.n_edge > 0)
    g.node_types, g.edge_codes = g.node_types.to(dtype), g.edge_codes.to(dtype)
    return g, batch


def test_mlp_is_linear_relu_linear_relu_layernorm():
    m = mlp(16, 256, 2)
    assert [type(x) for x in m] == [nn.Linear, nn.ReLU, nn.Linear, nn.ReLU, nn.LayerNorm]
    assert m[0].in_features == 16 and m[0].out_features == 256 and m[2].in_features == 256
    assert m[4].eps == 1e-5 and m[4].elementwise_affine


def test_paper_model_parameter_count_by_hand():
    model = build_model(experiment("reference", "paper"))
    n = 256

    def mlp_params(fan_in):  # Linear(fan_in, N) + Linear(N, N) + LayerNorm(N) (scale and shift)
        return (fan_in * n + n) + (n * n + n) + 2 * n

    encoder = mlp_params(16) + mlp_params(16) + mlp_params(14)  # edges, nodes, global
    core = mlp_params(4 * 2 * n) + mlp_params(n + 2 * n + 2 * n) + mlp_params(n + n + 2 * n)  # edge, node, global
    decoder = 3 * mlp_params(n)
    output = n * 14 + 14
    # by hand: an MLP has 256 * fan_in + (256 + 256 * 256 + 256 + 2 * 256) = 256 * fan_in + 66560 parameters
    assert encoder == 3 * 66560 + 256 * (16 + 16 + 14) == 211_456
    assert core == 3 * 66560 + 256 * (2048 + 1280 + 1024) == 1_313_792
    assert decoder == 3 * (66560 + 256 * 256) == 396_288
    expected = encoder + core + decoder + output
    assert expected == 211_456 + 1_313_792 + 396_288 + 3_598 == 1_925_134
    assert count_parameters(model) == expected
    assert model.core["edge"][0].weight.shape == (256, 2048)
    assert model.core["node"][0].weight.shape == (256, 1280)
    assert model.core["global"][0].weight.shape == (256, 1024)
    centroids = build_model(experiment("centroids", "paper"))
    assert count_parameters(centroids) == expected + 3 * n  # three more node inputs


def test_paper_model_output_shapes(tiny):
    g, batch = _inputs(tiny, n=6)
    model = build_model(experiment("reference", "paper"))
    with torch.no_grad():
        out = model(g)
        last = model(g, steps_out="last")
    assert out.shape == (10, g.num_graphs, 14)
    assert last.shape == (1, g.num_graphs, 14)
    torch.testing.assert_close(last[0], out[-1])


def test_initialisation_truncated_normal_zero_bias():
    torch.manual_seed(0)
    model = EncodeProcessDecode(16, latent_size=256, num_steps=1)
    for m in model.modules():
        if isinstance(m, nn.Linear):
            std = 1 / np.sqrt(m.in_features)
            w = m.weight.detach()
            assert float(w.abs().max()) <= 2 * std + 1e-7
            assert torch.all(m.bias == 0)
            if w.numel() > 10000:  # truncation at 2 sigma shrinks the std to ~0.88 sigma
                assert 0.8 * std < float(w.std()) < 0.95 * std
        if isinstance(m, nn.LayerNorm):
            assert torch.all(m.weight == 1) and torch.all(m.bias == 0)


@pytest.mark.parametrize("features,window", [("all", 10), ("contact", 10), ("centroids", 10), ("all", 1)])
@pytest.mark.parametrize("steps", [1, 3])
def test_fast_forward_equals_literal_concatenation(tiny, features, window, steps):
    g, batch = _inputs(tiny, features, window, dtype=torch.float64)
    torch.manual_seed(1)
    model = EncodeProcessDecode(batch.node_feature_size, latent_size=12, num_steps=steps).double()
    y = torch.arange(g.num_graphs) % 14
    fast = model(g)
    training_loss(fast, y).backward()
    grads = {k: p.grad.clone() for k, p in model.named_parameters() if p.grad is not None}
    model.zero_grad()
    slow = model(g, naive=True)
    training_loss(slow, y).backward()
    torch.testing.assert_close(fast, slow, rtol=1e-10, atol=1e-10)
    for k, p in model.named_parameters():
        if p.grad is not None:
            torch.testing.assert_close(grads[k], p.grad, rtol=1e-9, atol=1e-10)
    assert (g.triples is None) == (features == "centroids")


def test_inputs_keep_subset_matches_rebuilt_batch(tiny):
    graphs = tiny.scene_graphs
    frames = np.arange(0, 30)
    keep = frames % 3 != 0
    full = GraphInputs.from_batch(graphs.batch(frames, window=4), keep=keep)
    sub = GraphInputs.from_batch(graphs.batch(frames[keep], window=4))
    torch.testing.assert_close(full.nodes, sub.nodes)
    torch.testing.assert_close(full.edges, sub.edges)
    assert torch.equal(full.senders, sub.senders) and torch.equal(full.receivers, sub.receivers)
    assert full.num_graphs == sub.num_graphs == int(keep.sum())


def test_loss_is_mean_over_steps_of_cross_entropy():
    torch.manual_seed(0)
    logits = torch.randn(4, 7, 14)
    y = torch.randint(0, 14, (7,))
    per_step = step_losses(logits, y)
    manual = torch.stack([-torch.log_softmax(logits[t], -1)[torch.arange(7), y].mean() for t in range(4)])
    torch.testing.assert_close(per_step, manual)
    torch.testing.assert_close(training_loss(logits, y), manual.mean())
    # every step's output carries gradient into the loss
    logits.requires_grad_(True)
    training_loss(logits, y).backward()
    assert all(float(logits.grad[t].abs().sum()) > 0 for t in range(4))


def test_tiny_model_overfits_one_batch(tiny):
    g, _ = _inputs(tiny, n=48)
    y = torch.from_numpy(np.random.default_rng(0).integers(0, 14, g.num_graphs))
    torch.manual_seed(0)
    model = EncodeProcessDecode(16, latent_size=32, num_steps=2)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    for _ in range(150):
        loss = training_loss(model(g), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        accuracy = float((model(g, steps_out="last")[-1].argmax(-1) == y).float().mean())
    assert accuracy >= 0.95, accuracy
