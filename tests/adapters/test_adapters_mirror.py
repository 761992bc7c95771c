"""The adapters' left-hand views are the graphs' mirror images (issue #33): the torch samples, the torch agent's
both-hands batch and the PyG conversions carry the reflected centroids (x negated) of a box feature mode."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bimanual_bench import vocab
from bimanual_bench.env import BimanualActionsEnv, mirror_observation
from bimanual_bench.samples import LEFT, RIGHT
from bimanual_bench.torch import HandSamples, TorchAgent, graph_tensors

WINDOW = 3
C = len(vocab.OBJECTS)


@pytest.fixture(scope="module")
def samples(sim_mini):
    return HandSamples(sim_mini, fold=1, split="validation", window=WINDOW, features="centroids", subsample=False)


def _both_hands_of(samples: HandSamples, n: int = 64):
    """``n`` frames that have a labelled sample for both hands: their right-hand and left-hand samples."""
    s = samples.samples
    both = np.intersect1d(s.frames[s.hands == RIGHT], s.frames[s.hands == LEFT])[:n]
    assert len(both) > 10
    right = s.take(np.flatnonzero((s.hands == RIGHT) & np.isin(s.frames, both)))
    left = s.take(np.flatnonzero((s.hands == LEFT) & np.isin(s.frames, both)))
    assert np.array_equal(right.frames, left.frames)
    return right, left


def test_hand_samples_left_hands_carry_reflected_centroids(sim_mini, samples):
    right, left = _both_hands_of(samples)
    r, lft = samples.collate(right), samples.collate(left)
    want = sim_mini.scene_graphs.batch(left.frames, window=WINDOW, features="centroids", mirror=True)
    assert torch.equal(lft.nodes, torch.from_numpy(want.node_features())) and lft.mirrored.all()
    # same nodes as the right hands' graphs, x of the centroid negated, y and z kept
    assert (r.nodes[:, C] != 0).any()
    assert torch.equal(lft.nodes[:, C], -r.nodes[:, C]) and torch.equal(lft.nodes[:, C + 1 :], r.nodes[:, C + 1 :])
    legacy = HandSamples(
        sim_mini,
        fold=1,
        split="validation",
        window=WINDOW,
        features="centroids",
        subsample=False,
        mirroring="lateral-bits",
    )
    assert torch.equal(legacy.collate(left).nodes[:, C:], r.nodes[:, C:])  # v1: boxes unchanged
    with pytest.raises(ValueError, match="unknown mirroring"):
        HandSamples(sim_mini, fold=1, split="validation", mirroring="flip")


class _Recorder(torch.nn.Module):
    """Returns zero logits and keeps the inputs it was given."""

    def __init__(self) -> None:
        super().__init__()
        self.seen = []

    def forward(self, inputs):
        self.seen.append(inputs)
        return torch.zeros(inputs.num_graphs, vocab.NUM_ACTIONS)


def _observations(sim_mini, n: int = 20):
    env = BimanualActionsEnv(sim_mini, fold=1, split="test", window=WINDOW, include_boxes=True)
    key = env.keys[0]
    obs, _ = env.reset(options={"recording": key})
    seen = [obs]
    for _ in range(n - 1):
        obs, *_ = env.step(np.zeros((2, vocab.NUM_ACTIONS), np.float32))
        seen.append(obs)
    frames = sim_mini.scene_graphs.frame_index(sim_mini.index(key), np.arange(n))
    return seen, frames


def test_torch_agent_scores_the_left_hand_on_the_mirror_image(sim_mini):
    observations, frames = _observations(sim_mini)
    model = _Recorder()
    TorchAgent(model, window=WINDOW, features="centroids").act_batch(observations, [{}] * len(observations))
    want = sim_mini.scene_graphs.batch(
        np.repeat(frames, 2), window=WINDOW, features="centroids", mirror=np.arange(2 * len(frames)) % 2 == 1
    )
    got = model.seen[0]
    # the observations carry boxes in metres (float32), so their centroids match the graphs' to rounding
    torch.testing.assert_close(got.nodes, graph_tensors(want).nodes, rtol=1e-6, atol=1e-7)
    assert torch.equal(got.edges, graph_tensors(want).edges)
    even = torch.from_numpy(want.node_graph() % 2 == 0)  # graph 2t: frame t's right hand, 2t + 1: its left hand
    assert (got.nodes[even, C] != 0).any()
    assert torch.equal(got.nodes[~even, C], -got.nodes[even, C])
    assert torch.equal(got.nodes[~even, C + 1 :], got.nodes[even, C + 1 :])


def test_pyg_conversions_carry_the_mirror_image(sim_mini, samples):
    pytest.importorskip("torch_geometric")
    from bimanual_bench.pyg import to_data, to_pyg

    observations, frames = _observations(sim_mini, n=8)
    mirrored = sim_mini.scene_graphs.batch(frames, window=WINDOW, features="centroids", mirror=True)
    pb = to_pyg(mirrored)
    assert torch.equal(pb.x, torch.from_numpy(mirrored.node_features()))
    for i, obs in enumerate(observations):  # online: one observation's mirror image, encoded as training graphs
        d = to_data(mirror_observation(obs), features="centroids", include_boxes=True, mirrored=True)
        torch.testing.assert_close(d.x, pb.get_example(i).x, rtol=1e-6, atol=1e-7)  # metres in float32: rounding
        assert torch.equal(d.edge_attr, pb.get_example(i).edge_attr)
        plain = to_data(obs, features="centroids", include_boxes=True)
        assert torch.equal(d.x[:, C], -plain.x[:, C]) and torch.equal(d.x[:, C + 1 :], plain.x[:, C + 1 :])
    # a HandSamples batch converted: the left hands' x is the mirrored graphs'
    _, left = _both_hands_of(samples, n=16)
    data = to_pyg(samples.collate(left))
    want = sim_mini.scene_graphs.batch(left.frames, window=WINDOW, features="centroids", mirror=True)
    assert torch.equal(data.x, torch.from_numpy(want.node_features())) and bool(data.mirrored.all())
