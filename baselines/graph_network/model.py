"""The paper's classifier: an encode-process-decode graph network (Battaglia et al. 2018; Dreher et al. 2020).

Everything follows the Graph Nets library's ``EncodeProcessDecode`` demo with the paper's settings:

- every update function is an MLP ``Linear → ReLU → … → Linear → ReLU → LayerNorm`` (``num_layers`` linear layers
  of ``latent_size`` units; LayerNorm with eps 1e-5 and a learnable scale and shift);
- the encoder maps edges (16 → N), nodes (16, or 19 with centroids → N) and the global (14 → N) independently;
- the core is a full graph network block with **sum** aggregation whose weights are shared across the processing
  steps. It reads the concatenation ``[latent₀, latent]`` (2N wide) of every attribute and updates, in this order,
  edges ``e′ = φᵉ([e, v_receiver, v_sender, u])``, nodes ``v′ = φᵛ([Σ e′ received, v, u])`` and the global
  ``u′ = φᵘ([Σ e′, Σ v′, u])``;
- after every step the decoder (independent MLPs N → N) and a linear output layer turn the global into 14 logits.

What the module computes differently from a literal transcription, without changing any result:

- The core's first linear layers act on concatenations. A linear map of a concatenation is the sum of linear maps
  of its parts, so the forward pass (:mod:`.split_weights`) multiplies each part by its block of the weight matrix
  where it is cheapest: node and global terms once per node or graph and gathered per edge, the ``latent₀`` terms
  once per pass instead of once per step. The parameters are exactly those of one ``Linear(8N, N)`` (``naive=True`` runs
  the literal concatenation, the straightforward implementation; the tests check both agree).
- The input global is a constant (zeros, 14 wide: the paper's ``u`` is the action one-hot of the *target* graph and
  is not an input); the decoder's edge and node MLPs exist (they are part of the model and its parameter count)
  but are not evaluated, since their outputs are never used (the paper's grey attributes). Encoded edges are
  computed once per distinct relation bit pattern in the batch and gathered.
- :meth:`EncodeProcessDecode.inference` prepares the split weights once for repeated inference, optionally in
  bfloat16 (the reduced-precision path).

Initialisation as Sonnet's: weights truncated normal with std ``1/√fan_in`` cut at ±2σ, zero biases.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from bimanual_bench import vocab
from bimanual_bench.graphs import BOX_FEATURE_MODES, NUM_NODE_CLASSES, GraphBatch, edge_multi_hot
from bimanual_bench.vocab import NUM_ACTIONS

from .split_weights import Inference, run, split_weights

EDGE_FEATURES = vocab.NUM_EDGE_FEATURES
GLOBAL_FEATURES = NUM_ACTIONS
NODE_CLASSES = NUM_NODE_CLASSES


def mlp(in_size: int, latent_size: int, num_layers: int = 2) -> nn.Sequential:
    """The MLP factory: ``num_layers`` × (Linear → ReLU), then LayerNorm, all ``latent_size`` wide."""
    layers: list[nn.Module] = []
    for i in range(num_layers):
        layers += [nn.Linear(in_size if i == 0 else latent_size, latent_size), nn.ReLU()]
    layers.append(nn.LayerNorm(latent_size, eps=1e-5))
    return nn.Sequential(*layers)


def init_truncated_normal_(module: nn.Module) -> None:
    """Sonnet's default initialisation on every Linear: N(0, 1/fan_in) truncated at 2σ, zero biases."""
    for m in module.modules():
        if isinstance(m, nn.Linear):
            std = 1.0 / math.sqrt(m.in_features)
            nn.init.trunc_normal_(m.weight, mean=0.0, std=std, a=-2 * std, b=2 * std)
            nn.init.zeros_(m.bias)
        elif isinstance(m, nn.LayerNorm):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)


_LOOKUP_LIMIT = 1 << 22


def _dense_ids(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(distinct keys, index of each key among them)`` for non-negative int64 keys."""
    if len(keys) and keys.max() < _LOOKUP_LIMIT:
        present = np.zeros(int(keys.max()) + 1, dtype=bool)
        present[keys] = True
        distinct = np.flatnonzero(present)
        lookup = np.zeros(len(present), dtype=np.int64)
        lookup[distinct] = np.arange(len(distinct))
        return distinct, lookup[keys]
    distinct, inverse = np.unique(keys, return_inverse=True)
    return distinct, inverse.reshape(-1)


@dataclass
class GraphInputs:
    """One batch of graphs as torch tensors (built from a :class:`bimanual_bench.graphs.GraphBatch`).

    Inputs are stored once per distinct value and gathered: edges as distinct bit patterns ``edge_codes`` with an
    index ``edge_code`` per edge, nodes as distinct feature rows ``node_types`` with ``node_type`` per node. When the
    node features are symbolic (class one-hots: every mode but centroids) the distinct *(edge pattern, receiver
    type, sender type)* triples are listed too: the first processing step's edge update depends on nothing else
    (the input global is a constant), so the model evaluates it once per triple.
    """

    node_types: torch.Tensor  # float [T, node_size]
    node_type: torch.Tensor  # int64 [V]
    edge_codes: torch.Tensor  # float [C, 16]
    edge_code: torch.Tensor  # int64 [E]
    senders: torch.Tensor  # int64 [E]
    receivers: torch.Tensor  # int64 [E]
    node_graph: torch.Tensor  # int64 [V]
    edge_graph: torch.Tensor  # int64 [E]
    num_graphs: int
    triples: torch.Tensor | None = None  # int64 [K, 3]: (edge code, receiver type, sender type)
    edge_triple: torch.Tensor | None = None  # int64 [E]
    identity_types: bool = False  # node_type is arange(V): every node is its own type
    _ops: dict = field(default_factory=dict, repr=False)

    def op(self, name: str) -> Incidence:
        """The sparse gathers and sums of this batch, built once: ``name`` says which (see the code)."""
        if name not in self._ops:
            v, b = len(self.node_type), self.num_graphs
            make = {
                "receive": lambda: Incidence.segment_sum(self.receivers, v),  # [V, E] sum of edges into a node
                "graph_nodes": lambda: Incidence.segment_sum(self.node_graph, b),  # [B, V]
                "node_of_graph": lambda: Incidence.gather(self.node_graph, b),  # [V, B]
                "node_of_type": lambda: Incidence.gather(self.node_type, len(self.node_types)),  # [V, T]
                "receive_triple": lambda: Incidence(self.receivers, self.edge_triple, (v, len(self.triples))),
                "edge_inputs": self._edge_inputs,
            }
            self._ops[name] = make[name]()
        return self._ops[name]

    def _edge_inputs(self) -> Incidence:
        """``[E, 2V + K]``: row ``i`` adds rows receiver(i), V + sender(i) and 2V + key(i) of a stacked table.

        The key is the edge's triple (symbolic nodes) or its bit pattern (centroids): what its constant terms
        depend on.
        """
        symbolic = self.triples is not None
        key, k = (self.edge_triple, len(self.triples)) if symbolic else (self.edge_code, len(self.edge_codes))
        v, e = len(self.node_type), len(self.receivers)
        cols = torch.stack([self.receivers, self.senders + v, key + 2 * v], 1).reshape(-1)
        rows = torch.arange(e, device=cols.device)[:, None].expand(e, 3).reshape(-1)
        inc = Incidence(rows, cols, (e, 2 * v + k))
        inc._bags[False] = (cols, torch.arange(0, 3 * e + 1, 3, device=cols.device))  # already sorted by row
        return inc

    def prepare(self, num_steps: int, *, training: bool) -> GraphInputs:
        """Sort now the entries of the sparse products a forward (and, if ``training``, backward) pass will use.

        Optional (they are built on first use otherwise); lets a data-loading thread do the sorting work.
        """
        names = {"graph_nodes"} | (set() if self.identity_types else {"node_of_type"})
        names |= {"receive_triple"} if self.triples is not None else {"edge_inputs", "receive"}
        if num_steps > 1:
            names |= {"node_of_graph", "edge_inputs", "receive"}
        for name in sorted(names):
            inc = self.op(name)
            for transpose in (False, True) if training else (False,):
                if not inc.is_gather(transpose):
                    inc.bags(transpose)
        return self

    @classmethod
    def from_batch(
        cls, batch: GraphBatch, device: str | torch.device = "cpu", *, keep: np.ndarray | None = None
    ) -> GraphInputs:
        """Convert a :class:`~bimanual_bench.graphs.GraphBatch` (the benchmark's public batch type; from observations:
        ``GraphBatch.from_instances``), optionally only the graphs where ``keep`` (``batch.select(keep)``).

        Symbolic node types are one-hots of the batch's ``num_classes`` (the paper's 16 when it has none).
        """
        if keep is not None and not np.all(keep):
            batch = batch.select(np.asarray(keep, dtype=bool))
        symbolic = getattr(batch, "feature_mode", "all") not in BOX_FEATURE_MODES
        # symbolic nodes are their class one-hot, so the class id is the node's type
        nodes = np.asarray(batch.node_class, dtype=np.int64) if symbolic else batch.node_features()
        bits = np.asarray(batch.edge_bits, dtype=np.int64)
        senders, receivers = np.asarray(batch.senders), np.asarray(batch.receivers)
        n_node, n_edge = np.asarray(batch.n_node), np.asarray(batch.n_edge)
        num_graphs = len(n_node)
        codes, edge_code = _dense_ids(bits)
        code_features = edge_multi_hot(codes.astype(np.uint16))
        triples = edge_triple = None
        if symbolic:
            types, node_type = _dense_ids(nodes)
            node_types = np.zeros((len(types), int(getattr(batch, "num_classes", NODE_CLASSES))), dtype=np.float32)
            node_types[np.arange(len(types)), types] = 1.0
            t = len(types)
            keys = (edge_code * t + node_type[receivers]) * t + node_type[senders]
            distinct, edge_triple = _dense_ids(keys)
            triples = np.stack([distinct // (t * t), (distinct // t) % t, distinct % t], axis=1)
        else:
            node_types, node_type = nodes, np.arange(len(nodes))

        def tensor(a, dtype=torch.int64):
            return torch.from_numpy(np.ascontiguousarray(a)).to(device=device, dtype=dtype)

        graph_ids = np.arange(num_graphs)
        return cls(
            node_types=tensor(node_types, torch.float32),
            node_type=tensor(node_type),
            edge_codes=tensor(code_features, torch.float32),
            edge_code=tensor(edge_code),
            senders=tensor(senders),
            receivers=tensor(receivers),
            node_graph=tensor(np.repeat(graph_ids, n_node)),
            edge_graph=tensor(np.repeat(graph_ids, n_edge)),
            num_graphs=num_graphs,
            triples=None if triples is None else tensor(triples),
            edge_triple=None if edge_triple is None else tensor(edge_triple),
            identity_types=not symbolic,
        )

    @property
    def nodes(self) -> torch.Tensor:
        """Dense node features ``[V, node_size]``."""
        return self.node_types[self.node_type]

    @property
    def edges(self) -> torch.Tensor:
        """Dense edge features ``[E, 16]``."""
        return self.edge_codes[self.edge_code]

    @property
    def num_nodes(self) -> int:
        return len(self.node_type)


class Incidence:
    """The 0/1 matrix ``A [shape]`` with a one at ``(rows[i], cols[i])`` for every ``i`` (duplicates add up).

    ``A @ x`` and its gradient ``Aᵀ @ g`` are sums of gathered rows: ``embedding_bag`` over the row-sorted
    (column-sorted) entries, in any dtype (on CPU faster than CSR products or ``index_add_``). Two special cases:
    ``cols = arange`` is a *segment sum* (``Aᵀ @ g`` is the gather ``g[rows]``), ``rows = arange`` is a *gather*
    (``A @ x`` is ``x[cols]``). The sorted entries are built on first use.
    """

    def __init__(self, rows: torch.Tensor | None, cols: torch.Tensor | None, shape: tuple[int, int]) -> None:
        self.rows, self.cols, self.shape = rows, cols, shape
        self._bags: dict[bool, tuple[torch.Tensor, torch.Tensor]] = {}

    @classmethod
    def segment_sum(cls, index: torch.Tensor, size: int) -> Incidence:
        return cls(index, None, (size, len(index)))

    @classmethod
    def gather(cls, index: torch.Tensor, size: int) -> Incidence:
        return cls(None, index, (len(index), size))

    def is_gather(self, transpose: bool) -> bool:
        return (self.cols if transpose else self.rows) is None

    def bags(self, transpose: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """``(entries' columns sorted by row, row offsets [rows + 1])`` of ``A`` (of ``Aᵀ`` if ``transpose``)."""
        if transpose not in self._bags:
            rows, cols, (nrows, _) = self.rows, self.cols, self.shape
            if transpose:
                rows, cols, nrows = cols, rows, self.shape[1]
            if rows.device.type != "cpu":
                order = torch.argsort(rows, stable=True)
                index = order if cols is None else cols[order]
                offsets = torch.zeros(nrows + 1, dtype=torch.int64, device=rows.device)
                torch.cumsum(torch.bincount(rows, minlength=nrows), 0, out=offsets[1:])
            else:  # numpy: much less overhead on the small arrays of online inference
                r = rows.numpy()
                if len(r) < 2 or bool(np.all(r[1:] >= r[:-1])):
                    order = None
                elif nrows <= 1 << 16:  # a stable sort of 16-bit keys is numpy's radix sort: twice as fast
                    order = np.argsort(r.astype(np.uint16), kind="stable")
                else:
                    order = np.argsort(r, kind="stable")
                c = np.arange(len(r)) if cols is None else cols.numpy()
                index = torch.from_numpy(c if order is None else c[order])
                offsets = np.zeros(nrows + 1, dtype=np.int64)
                np.cumsum(np.bincount(r, minlength=nrows), out=offsets[1:])
                offsets = torch.from_numpy(offsets)
            self._bags[transpose] = (index, offsets)
        return self._bags[transpose]

    def product(self, x: torch.Tensor, transpose: bool = False) -> torch.Tensor:
        """``A @ x`` (``Aᵀ @ x`` if ``transpose``), without autograd."""
        if self.is_gather(transpose):
            return x.index_select(0, self.rows if transpose else self.cols)
        index, offsets = self.bags(transpose)
        return F.embedding_bag(index, x, offsets, mode="sum", include_last_offset=True)

    def __matmul__(self, x: torch.Tensor) -> torch.Tensor:
        if x.requires_grad and torch.is_grad_enabled():
            return _IncidenceProduct.apply(x, self)
        return self.product(x)


class _IncidenceProduct(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, inc: Incidence):
        ctx.inc = inc
        return inc.product(x)

    @staticmethod
    def backward(ctx, grad):
        return ctx.inc.product(grad.contiguous(), transpose=True), None


def _segment_sum(values: torch.Tensor, index: torch.Tensor, size: int) -> torch.Tensor:
    out = values.new_zeros((size, values.shape[1]))
    return out.index_add_(0, index, values)


class EncodeProcessDecode(nn.Module):
    """The encode-process-decode graph network; ``forward`` returns the logits of every step ``[steps, B, 14]``."""

    def __init__(
        self,
        node_size: int = 16,
        *,
        latent_size: int = 256,
        num_layers: int = 2,
        num_steps: int = 10,
        edge_size: int = EDGE_FEATURES,
        global_size: int = GLOBAL_FEATURES,
        num_actions: int = NUM_ACTIONS,
    ) -> None:
        super().__init__()
        n, layers = latent_size, num_layers
        self.latent_size, self.num_steps, self.global_size = n, num_steps, global_size
        self.encoder = nn.ModuleDict(
            {
                "edge": mlp(edge_size, n, layers),
                "node": mlp(node_size, n, layers),
                "global": mlp(global_size, n, layers),
            }
        )
        self.core = nn.ModuleDict(
            {"edge": mlp(8 * n, n, layers), "node": mlp(5 * n, n, layers), "global": mlp(4 * n, n, layers)}
        )
        self.decoder = nn.ModuleDict(
            {"edge": mlp(n, n, layers), "node": mlp(n, n, layers), "global": mlp(n, n, layers)}
        )
        self.output = nn.Linear(n, num_actions)
        init_truncated_normal_(self)

    def forward(
        self, g: GraphInputs, *, steps_out: str = "all", naive: bool = False, dtype: torch.dtype | None = None
    ) -> torch.Tensor:
        """Logits ``[steps, B, 14]`` of every processing step (``steps_out="last"``: ``[1, B, 14]``, the last).

        The split-weight pass of :mod:`.split_weights`; ``naive=True`` runs the literal transcription instead. ``dtype``
        (without autograd only) runs the per-edge and per-node work in another dtype: bfloat16 is the
        reduced-precision path (float32 logits). For repeated inference use :meth:`inference`.
        """
        if naive:
            return self._forward_naive(g)
        w = split_weights(self)
        if dtype is not None and dtype != w.edge_w.dtype:
            if torch.is_grad_enabled():
                raise ValueError("a forward in another dtype is for inference: call it under torch.no_grad()")
            w = w.to(dtype)
        return run(w, g, steps_out=steps_out)

    def inference(self, dtype: torch.dtype | None = None) -> Inference:
        """The model as it is now, for inference: the split weights prepared once, in ``dtype`` (default: the
        parameters'). It does not follow later changes of the parameters: take a new one after training."""
        return Inference(self, dtype)

    def _forward_naive(self, g: GraphInputs) -> torch.Tensor:
        """The literal transcription (concatenations, decoder on every attribute); for tests and reading."""
        e0 = self.encoder["edge"](g.edges)
        v0 = self.encoder["node"](g.nodes)
        u0 = self.encoder["global"](g.nodes.new_zeros((g.num_graphs, self.global_size)))
        e, v, u = e0, v0, u0
        outputs = []
        for _ in range(self.num_steps):
            e_in, v_in, u_in = torch.cat([e0, e], 1), torch.cat([v0, v], 1), torch.cat([u0, u], 1)
            e = self.core["edge"](torch.cat([e_in, v_in[g.receivers], v_in[g.senders], u_in[g.edge_graph]], 1))
            v = self.core["node"](torch.cat([_segment_sum(e, g.receivers, len(v_in)), v_in, u_in[g.node_graph]], 1))
            agg_e = _segment_sum(e, g.edge_graph, g.num_graphs)
            agg_v = _segment_sum(v, g.node_graph, g.num_graphs)
            u = self.core["global"](torch.cat([agg_e, agg_v, u_in], 1))
            self.decoder["edge"](e), self.decoder["node"](v)  # computed and unused, as in the original
            outputs.append(self.output(self.decoder["global"](u)))
        return torch.stack(outputs)


def step_losses(logits: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Softmax cross-entropy of every step's logits ``[steps, B, 14]`` against the actions ``[B]``: ``[steps]``."""
    steps, b, k = logits.shape
    ce = F.cross_entropy(logits.reshape(steps * b, k), targets.repeat(steps), reduction="none")
    return ce.reshape(steps, b).mean(dim=1)


def training_loss(logits: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """The training loss: the mean over the step outputs of the softmax cross-entropy."""
    return step_losses(logits, targets).mean()


def adam_losses(model: EncodeProcessDecode, batches, *, naive: bool, lr: float = 1e-3) -> np.ndarray:
    """The :func:`training_loss` of each of ``batches`` (``(inputs, labels)``) over plain Adam steps (learning rate
    ``lr``) of ``model``: the loss curve the fused and the straightforward (``naive``) forward passes must share."""
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    losses = []
    for g, y in batches:
        loss = training_loss(model(g, naive=naive), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    return np.array(losses)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
