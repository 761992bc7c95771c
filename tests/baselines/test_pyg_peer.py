"""The PyTorch Geometric peer (benchmarks/pyg_peer.py) computes the reference network: same weights, same outputs.

Real windows of ``bimacs-sim-mini-v2`` (fold 1's test recordings, both hands, 10-frame windows), in float64: every
step's logits of the peer equal the reference's split-weight pass and its literal transcription within 1e-9.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

import bimanual_bench
from baselines.graph_network import EncodeProcessDecode, GraphInputs
from bimanual_bench.samples import LEFT, hand_samples

pytest.importorskip("torch_geometric")
from benchmarks.pyg_peer import PygAgent, PygEncodeProcessDecode  # noqa: E402
from bimanual_bench.pyg import to_pyg  # noqa: E402
from bimanual_bench.torch import TorchAgent  # noqa: E402


@pytest.fixture(scope="module")
def windows():
    """A batch of 48 real window graphs with edges (right and left hands) of fold 1's test recordings."""
    ds = bimanual_bench.load_dataset("bimacs-sim-mini-v2", progress=False)
    samples = hand_samples(ds, list(ds.fold(1).test))
    rng = np.random.default_rng(0)
    part = samples.take(np.sort(rng.choice(len(samples), 64, replace=False)))
    batch = ds.scene_graphs.batch(part.frames, window=10, mirror=part.hands == LEFT)
    batch = batch.select(batch.n_edge > 0)
    assert batch.num_graphs >= 48 and batch.mirrored.any() and not batch.mirrored.all()
    return batch


def _models(latent: int, steps: int, dtype=torch.float64):
    torch.manual_seed(3)
    ref = EncodeProcessDecode(16, latent_size=latent, num_steps=steps).to(dtype)
    with torch.no_grad():  # biases and LayerNorm scale/shift off their initial 0/1, so that loading them counts
        for p in ref.parameters():
            if p.dim() == 1:
                p.add_(0.1 * torch.randn_like(p))
    return ref, PygEncodeProcessDecode.from_reference(ref)


@pytest.mark.parametrize(("latent", "steps"), [(32, 1), (32, 4), (64, 3)])
def test_peer_equals_reference_at_float64_on_real_windows(windows, latent, steps):
    ref, peer = _models(latent, steps)
    g = GraphInputs.from_batch(windows)
    g.node_types, g.edge_codes = g.node_types.double(), g.edge_codes.double()
    data = to_pyg(windows)
    data.x, data.edge_attr = data.x.double(), data.edge_attr.double()
    with torch.no_grad():
        fast, naive = ref(g), ref(g, naive=True)
        out = peer(data, steps_out="all")
    assert out.shape == (steps, windows.num_graphs, 14) and out.dtype == torch.float64
    assert float((out - fast).abs().max()) < 1e-9
    assert float((out - naive).abs().max()) < 1e-9
    # not trivially equal: the logits differ between graphs, and a perturbed weight changes the peer
    assert float(out[-1].std(0).max()) > 1e-3
    with torch.no_grad():
        peer.core.edge_model.mlp[0].weight[0, 0] += 1.0
        assert float((peer(data) - fast[-1]).abs().max()) > 1e-6


def test_peer_gradients_equal_reference_at_float64(windows):
    ref, peer = _models(16, 3)
    g = GraphInputs.from_batch(windows)
    g.node_types, g.edge_codes = g.node_types.double(), g.edge_codes.double()
    data = to_pyg(windows)
    data.x, data.edge_attr = data.x.double(), data.edge_attr.double()
    y = torch.from_numpy(np.arange(windows.num_graphs) % 14)
    from baselines.graph_network import training_loss

    training_loss(ref(g), y).backward()
    training_loss(peer(data, steps_out="all"), y).backward()
    grads = dict(peer.named_parameters())
    checked = 0
    for name, p in ref.named_parameters():
        for part in ("edge", "node", "global"):
            name = name.replace(f"core.{part}.", f"core.{part}_model.mlp.")
        if p.grad is not None:
            torch.testing.assert_close(grads[name].grad, p.grad, rtol=1e-9, atol=1e-11)
            checked += 1
    assert checked >= 30


def test_peer_online_agent_scores_as_the_reference(windows):
    """Both hands of one frame through bimanual_bench's TorchAgent with to_pyg: the reference's softmax."""
    from baselines.graph_network.agent import GraphNetworkAgent
    from baselines.graph_network.training import build_model
    from baselines.registry import experiment
    from bimanual_bench.env import BimanualActionsEnv

    ds = bimanual_bench.load_dataset("bimacs-sim-mini-v2", progress=False)
    config = experiment("reference", "quick")
    torch.manual_seed(1)
    ref = build_model(config).eval()
    peer = PygEncodeProcessDecode.from_reference(ref).eval()
    env = BimanualActionsEnv(ds, fold=1, split="test", window=10)
    obs, _ = env.reset(options={"recording": env.unwrapped.keys[0]})
    for _ in range(30):
        obs, *_ = env.step(np.zeros((2, 14), np.float32))
    assert len(obs.edge_links)
    want = GraphNetworkAgent(ref, config).act(obs, {})
    got = TorchAgent(PygAgent(peer), window=10, to_input=to_pyg, mirroring=config.model.mirroring).act(obs, {})
    assert got.shape == (2, 14)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-5)
