"""The reference network written plainly with PyTorch Geometric: the peer a researcher would pick (issue #30).

The paper's encode-process-decode graph network (:class:`baselines.graph_network.model.EncodeProcessDecode`) as a
PyG user writes it from ``torch_geometric.nn.MetaLayer``'s documentation: an edge, a node and a global model, each
an MLP on the concatenation of its inputs, ``torch_geometric.utils.scatter`` with ``reduce="sum"`` for the
aggregations, the core MetaLayer applied ``num_steps`` times to ``[latent₀, latent]`` concatenations (the graph_nets
demo's design, which the paper used). Nothing of the reference's speed work is in it: no split weights, no
per-pattern or per-triple evaluation, no incidence products, no batches in pieces.

Layouts follow the reference exactly, so that :meth:`PygEncodeProcessDecode.load_reference` can load its weights
and the outputs agree to rounding (``tests/baselines/test_pyg_peer.py``: within 1e-9 at float64):

- input: a PyG ``Batch`` of :func:`bimanual_bench.pyg.to_pyg` (``x`` the node class one-hot, ``edge_attr`` the
  16-wide edge multi-hot, ``edge_index`` senders over receivers, ``batch``); the input global is zeros (14 wide);
- edge model: ``φᵉ([e, v_receiver, v_sender, u])``, node model ``φᵛ([Σ e′ received, v, u])``, global model
  ``φᵘ([Σ e′, Σ v′, u])``; every attribute is ``[latent₀, latent]`` (2N wide) in the core;
- the decoder's global MLP and the output layer after every step (the decoder's edge and node MLPs exist, as in
  the reference, but their outputs are unused, so they are not evaluated: that would only slow the peer down).
"""

from __future__ import annotations

import torch
from torch import nn
from torch_geometric.nn import MetaLayer
from torch_geometric.utils import scatter


def _mlp(in_size: int, n: int, layers: int = 2) -> nn.Sequential:
    """``layers`` × (Linear → ReLU), then LayerNorm: the reference's MLP, module for module."""
    mods: list[nn.Module] = []
    for i in range(layers):
        mods += [nn.Linear(in_size if i == 0 else n, n), nn.ReLU()]
    return nn.Sequential(*mods, nn.LayerNorm(n, eps=1e-5))


class EdgeModel(nn.Module):
    def __init__(self, n: int, layers: int) -> None:
        super().__init__()
        self.mlp = _mlp(8 * n, n, layers)

    def forward(self, src, dst, edge_attr, u, batch):
        # src, dst: [E, 2N] sender and receiver; edge_attr: [E, 2N]; u: [B, 2N]; batch: [E]
        return self.mlp(torch.cat([edge_attr, dst, src, u[batch]], 1))


class NodeModel(nn.Module):
    def __init__(self, n: int, layers: int) -> None:
        super().__init__()
        self.mlp = _mlp(5 * n, n, layers)

    def forward(self, x, edge_index, edge_attr, u, batch):
        received = scatter(edge_attr, edge_index[1], dim=0, dim_size=x.size(0), reduce="sum")
        return self.mlp(torch.cat([received, x, u[batch]], 1))


class GlobalModel(nn.Module):
    def __init__(self, n: int, layers: int) -> None:
        super().__init__()
        self.mlp = _mlp(4 * n, n, layers)

    def forward(self, x, edge_index, edge_attr, u, batch):
        b = u.size(0)
        edges = scatter(edge_attr, batch[edge_index[0]], dim=0, dim_size=b, reduce="sum")
        nodes = scatter(x, batch, dim=0, dim_size=b, reduce="sum")
        return self.mlp(torch.cat([edges, nodes, u], 1))


class PygEncodeProcessDecode(nn.Module):
    """Encode (independent MLPs), process (one shared ``MetaLayer`` ``num_steps`` times), decode the global."""

    def __init__(self, node_size: int, edge_size: int, global_size: int, num_actions: int, sizes: tuple[int, int, int]):
        """The reference's sizes, as :meth:`from_reference` reads them off a reference model (no defaults here: the
        reference holds them); ``sizes``: latent size, layers per MLP, processing steps."""
        latent_size, num_layers, num_steps = sizes
        super().__init__()
        n = latent_size
        self.num_steps, self.global_size = num_steps, global_size
        self.encoder = nn.ModuleDict(
            {
                "edge": _mlp(edge_size, n, num_layers),
                "node": _mlp(node_size, n, num_layers),
                "global": _mlp(global_size, n, num_layers),
            }
        )
        self.core = MetaLayer(EdgeModel(n, num_layers), NodeModel(n, num_layers), GlobalModel(n, num_layers))
        self.decoder = nn.ModuleDict(
            {"edge": _mlp(n, n, num_layers), "node": _mlp(n, n, num_layers), "global": _mlp(n, n, num_layers)}
        )
        self.output = nn.Linear(n, num_actions)

    def forward(self, data, *, steps_out: str = "last") -> torch.Tensor:
        """Logits of the last step ``[B, actions]`` (``steps_out="all"``: of every step, ``[steps, B, actions]``)."""
        x, edge_index, edge_attr, batch = data.x, data.edge_index, data.edge_attr, data.batch
        u = x.new_zeros((data.num_graphs, self.global_size))
        e0, v0, u0 = self.encoder["edge"](edge_attr), self.encoder["node"](x), self.encoder["global"](u)
        e, v, u = e0, v0, u0
        outputs = []
        for _ in range(self.num_steps):
            v, e, u = self.core(torch.cat([v0, v], 1), edge_index, torch.cat([e0, e], 1), torch.cat([u0, u], 1), batch)
            outputs.append(self.output(self.decoder["global"](u)))
        return torch.stack(outputs) if steps_out == "all" else outputs[-1]

    @classmethod
    def from_reference(cls, model) -> PygEncodeProcessDecode:
        """A peer of the reference ``EncodeProcessDecode`` ``model`` (its sizes), holding a copy of its weights."""
        enc = model.encoder["node"][0]
        layers = sum(isinstance(m, nn.Linear) for m in model.encoder["node"])
        sizes = (enc.in_features, model.encoder["edge"][0].in_features, model.global_size, model.output.out_features)
        peer = cls(*sizes, (model.latent_size, layers, model.num_steps))
        peer.to(next(model.parameters()).dtype)  # before loading: a float32 copy would round float64 weights
        peer.load_reference(model.state_dict())
        return peer

    def load_reference(self, state: dict[str, torch.Tensor]) -> None:
        """Load a reference ``EncodeProcessDecode``'s ``state_dict`` (its core's ``core.edge`` is our
        ``core.edge_model.mlp``, and so on; every other name is the same)."""
        renamed = {}
        for name, value in state.items():
            for part in ("edge", "node", "global"):
                name = name.replace(f"core.{part}.", f"core.{part}_model.mlp.")
            renamed[name] = value
        self.load_state_dict(renamed)


class PygAgent(nn.Module):
    """The peer's last-step logits of a PyG batch: the module :class:`bimanual_bench.evaluation.TorchAgent` runs
    (with ``to_input=bimanual_bench.pyg.to_pyg``) for online inference."""

    def __init__(self, peer: PygEncodeProcessDecode) -> None:
        super().__init__()
        self.peer = peer

    def forward(self, data) -> torch.Tensor:
        return self.peer(data)
