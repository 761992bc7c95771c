"""bimanual_bench.torch.TorchAgent: an nn.Module over batches of graphs as an agent, both hands mirrored."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from bimanual_bench import evaluate
from bimanual_bench.errors import BimanualBenchError
from bimanual_bench.torch import GraphTensors, TorchAgent, graph_tensors

FOLD = 2


class MeanPool(nn.Module):
    """Logits from the graph's mean node features and mean edge features (so hand classes and edges matter)."""

    def __init__(self, width: int = 16) -> None:
        super().__init__()
        torch.manual_seed(0)
        self.out = nn.Linear(width + 16, 14)

    def forward(self, g: GraphTensors) -> torch.Tensor:
        b = g.num_graphs
        nodes = torch.zeros(b, g.nodes.shape[1]).index_add_(0, g.node_graph, g.nodes)
        edge_graph = torch.repeat_interleave(torch.arange(b), g.n_edge)
        edges = torch.zeros(b, 16).index_add_(0, edge_graph, g.edges)
        nodes = nodes / g.n_node.clamp(min=1)[:, None]
        edges = edges / g.n_edge.clamp(min=1)[:, None]
        return self.out(torch.cat([nodes, edges], 1))


def _expected(dataset, key, model, window):
    """Softmax of the model on the dataset's own windows of ``key``: right hand, then the mirrored left hand."""
    graphs = dataset.scene_graphs
    frames = graphs.frame_index(dataset.index(key), np.arange(dataset[key].num_frames))
    with torch.no_grad():
        hands = [model(graph_tensors(graphs.batch(frames, window=window, mirror=m))) for m in (False, True)]
    return torch.softmax(torch.stack(hands, 1), -1).numpy()


def test_batched_and_online_give_the_graph_batch_scores(tiny):
    model = MeanPool()
    agent = TorchAgent(model, window=3)
    batched = evaluate(agent, tiny, folds=[FOLD], batched=True, progress=False)
    key = tiny.fold(FOLD).test[0]
    online = evaluate(agent, tiny, folds=[FOLD], recordings=[key], progress=False)
    np.testing.assert_allclose(online.predictions[key], batched.predictions[key], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(batched.predictions[key], _expected(tiny, key, model, 3), rtol=1e-5, atol=1e-6)
    assert not np.allclose(batched.predictions[key][:, 0], batched.predictions[key][:, 1])  # the left hand's view


def test_chunks_do_not_change_scores(tiny):
    key = tiny.fold(FOLD).test[0]
    runs = [
        evaluate(
            TorchAgent(MeanPool(), window=2, chunk=c),
            tiny,
            folds=[FOLD],
            recordings=[key],
            batched=True,
            progress=False,
        ).predictions[key]
        for c in (1, 256)
    ]
    np.testing.assert_allclose(runs[0], runs[1], rtol=1e-5, atol=1e-6)


def test_wrong_logit_shape_is_named(tiny):
    class Bad(nn.Module):
        def forward(self, g):
            return torch.zeros(g.num_graphs, 13)

    with pytest.raises(BimanualBenchError, match=r"logits of shape \(2, 13\), expected \[2, 14\]"):
        evaluate(TorchAgent(Bad(), window=1), tiny, folds=[FOLD], progress=False)


def test_settings_are_checked():
    with pytest.raises(ValueError, match="feature mode"):
        TorchAgent(MeanPool(), features="edges")
    with pytest.raises(ValueError, match="context"):
        TorchAgent(MeanPool(), context=("floor",))
    agent = TorchAgent(MeanPool(19), features="centroids", context=("table",))
    assert agent.include_boxes and agent.num_classes == 18 and agent.context == ("table",)


def test_a_pyg_model_through_to_pyg(tiny):
    pytest.importorskip("torch_geometric")
    from torch_geometric.nn import global_mean_pool

    from bimanual_bench.pyg import to_pyg

    class Pool(nn.Module):
        def __init__(self):
            super().__init__()
            torch.manual_seed(0)
            self.out = nn.Linear(16, 14)

        def forward(self, data):
            return self.out(global_mean_pool(data.x, data.batch, size=data.num_graphs))

    key = tiny.fold(FOLD).test[0]
    result = evaluate(
        TorchAgent(Pool(), window=2, to_input=to_pyg), tiny, folds=[FOLD], recordings=[key], progress=False
    )
    assert result.predictions[key].shape == (tiny[key].num_frames, 2, 14)


def test_one_default_window_everywhere(tiny):
    """The environment, an agent without a window, the graphs and the torch adapters agree: the current frame only."""
    import inspect

    from bimanual_bench.agents import AgentSettings, check_agent
    from bimanual_bench.env import BimanualActionsEnv
    from bimanual_bench.graphs import WINDOW, SceneGraphs, scene_graph
    from bimanual_bench.torch import HandSamples

    for fn in (SceneGraphs.batch, scene_graph, BimanualActionsEnv.__init__, HandSamples.__init__, TorchAgent.__init__):
        assert inspect.signature(fn).parameters["window"].default == WINDOW == 1, fn.__qualname__

    class Plain:
        def act(self, observation, info):
            return np.zeros((2, 14), np.float32)

    assert check_agent(Plain()).window == AgentSettings().window == 1
    assert TorchAgent(MeanPool()).window == 1
    key = tiny.keys[0]
    assert scene_graph(tiny[key], 2).node_age.max() == 0  # one frame: every node is of the current frame
    assert scene_graph(tiny[key], 2, window=10).node_age.max() == 2
