"""The graph network's forward pass with the core's first-layer weights split by input (training and inference).

The core MLPs' first layers act on concatenations (``[latent₀, latent]`` of the edge, its receiver and sender and the
global for the edge update, and so on). A linear map of a concatenation is the sum of linear maps of its parts, so
:func:`run` multiplies each part by its block of the weight matrix where that is cheapest:

- node terms (receiver, sender, own) once per node, gathered per edge; global terms once per graph;
- the ``latent₀`` terms once per pass instead of once per step, with the biases and the constant input global's
  terms folded in; the edge's is one row per distinct bit pattern (or *(pattern, receiver type, sender type)*
  triple, with symbolic nodes);
- with symbolic nodes the whole first step is evaluated once per triple (the input global is a constant), and so is
  the second step's edge term ``e₁ W``;
- the per-edge sum of gathered terms is one ``embedding_bag`` (``[E, 2V + K] @ [receiver; sender; constant]``).

:func:`split_weights` cuts and stacks the blocks (differentiably: training runs this pass too); :class:`Inference`
keeps them, contiguous and in the compute dtype (float32, or bfloat16 for the reduced-precision path), for repeated
inference. The parameters are those of the literal model (``forward(..., naive=True)``); the tests check that both
agree. The decoder's edge and node MLPs are never evaluated: their outputs are unused.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import cache
from pathlib import Path

import torch
from torch import nn
from torch.nn import functional as F

PRECISIONS = ("float32", "bfloat16", "auto")


@cache
def bfloat16_native() -> bool:
    """Whether this CPU multiplies bfloat16 matrices natively (AMX or AVX512-BF16, read from /proc/cpuinfo)."""
    try:
        flags = set(Path("/proc/cpuinfo").read_text().split())
    except OSError:
        return False
    return bool(flags & {"amx_bf16", "avx512_bf16"})


def resolve_precision(precision: str) -> torch.dtype:
    """The compute dtype of a precision name; ``auto`` is bfloat16 where :func:`bfloat16_native`, else float32."""
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; expected one of {list(PRECISIONS)}")
    if precision == "auto":
        precision = "bfloat16" if bfloat16_native() else "float32"
    return torch.bfloat16 if precision == "bfloat16" else torch.float32


def _copy(x: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """A contiguous copy of ``x`` in ``dtype``, detached (never a parameter's own storage)."""
    return x.detach().to(dtype, memory_format=torch.contiguous_format, copy=True)


@dataclass
class _Mlp:
    """An MLP's Linears (weights transposed: ``x @ W`` runs as one ``addmm``) and its final LayerNorm."""

    linears: list[tuple[torch.Tensor, torch.Tensor]]  # (Wᵀ [in, out], b)
    norm: tuple[torch.Tensor, torch.Tensor, float]  # (scale, shift, eps)

    @classmethod
    def of(cls, seq: nn.Sequential, *, skip_first: bool = False) -> _Mlp:
        linears = [(m.weight.t(), m.bias) for m in seq if isinstance(m, nn.Linear)]
        ln = seq[-1]
        return cls(linears[1:] if skip_first else linears, (ln.weight, ln.bias, ln.eps))

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        for w, b in self.linears:
            x = torch.addmm(b, x, w).relu_()
        return F.layer_norm(x, (x.shape[1],), *self.norm)

    def rest(self, x: torch.Tensor) -> torch.Tensor:
        """The MLP (built with ``skip_first``) applied to its first Linear's output ``x`` (modified in place)."""
        return self(x.relu_())

    def to(self, dtype: torch.dtype) -> _Mlp:
        scale, shift, eps = self.norm
        return _Mlp(
            [(_copy(w, dtype), _copy(b, dtype)) for w, b in self.linears],
            (_copy(scale, dtype), _copy(shift, dtype), eps),
        )


@dataclass
class Weights:
    """An ``EncodeProcessDecode``'s parameters cut and stacked for :func:`run`; weight matrices are transposed."""

    latent_size: int
    num_steps: int
    global_size: int
    encoder: dict[str, _Mlp]
    code_w: torch.Tensor  # [N, 2N]: edge latent₀ → (step-1 term, later steps' term)
    code_b: torch.Tensor  # [2N]: the edge core's bias, twice
    type_w: torch.Tensor  # [N, 6N]: node latent₀ → step 1 (receiver, sender, own), later (receiver, own, sender)
    glob_w: torch.Tensor  # [N, 6N]: global latent₀ → step 1 (edge, node, global), later (edge, node, global)
    own_b: torch.Tensor  # [N]: the node core's bias
    glob_b: torch.Tensor  # [N]: the global core's bias
    edge_w: torch.Tensor  # [N, N]: the edge's own latent
    node_w: torch.Tensor  # [N, 3N]: node latent → (receiver, own, sender) terms
    graph_w: torch.Tensor  # [N, 3N]: global latent → (edge, node, global) terms
    recv_w: torch.Tensor  # [N, N]: the sum of the edges a node receives
    sum_w: torch.Tensor  # [2N, N]: the graph's (Σ e′, Σ v′) → global
    edge_mlp: _Mlp  # the core MLPs after their first Linear
    node_mlp: _Mlp
    global_mlp: _Mlp
    readout: _Mlp  # the decoder's global MLP
    out_w: torch.Tensor  # [N, actions]
    out_b: torch.Tensor

    PER_ELEMENT = ("edge_w", "node_w", "recv_w", "edge_mlp", "node_mlp")
    """What multiplies per-edge and per-node rows; the rest acts on a few rows (per type, pattern or graph)."""

    def to(self, dtype: torch.dtype) -> Weights:
        """A detached, contiguous copy for inference: the per-edge and per-node weights in ``dtype``,
        the rest in at least float32 (a bfloat16 product of a few rows is slower than a float32 one)."""
        few = torch.promote_types(dtype, torch.float32)

        def cast(name, x):
            target = dtype if name in self.PER_ELEMENT else few
            if isinstance(x, dict):
                return {k: v.to(target) for k, v in x.items()}
            if isinstance(x, _Mlp):
                return x.to(target)
            return _copy(x, target) if torch.is_tensor(x) else x

        return Weights(**{f.name: cast(f.name, getattr(self, f.name)) for f in fields(self)})


def split_weights(model) -> Weights:
    """Cut an ``EncodeProcessDecode``'s core first layers into per-input blocks (autograd flows through)."""
    n = model.latent_size
    we, wv, wu = model.core["edge"][0].weight, model.core["node"][0].weight, model.core["global"][0].weight
    # column blocks by the input they multiply (0: the latent₀ half, 1: the latent half of the concatenation)
    E0, E1, R0, R1, S0, S1, U0, U1 = (we[:, i * n : (i + 1) * n] for i in range(8))  # [e, v_r, v_s, u]
    A, V0, V1, NU0, NU1 = (wv[:, i * n : (i + 1) * n] for i in range(5))  # [Σ e′ received, v, u]
    GE, GV, GU0, GU1 = (wu[:, i * n : (i + 1) * n] for i in range(4))  # [Σ e′, Σ v′, u]
    be = model.core["edge"][0].bias
    # at step 1 latent = latent₀: both halves of a concatenation hold the same input and their blocks add up
    return Weights(
        latent_size=n,
        num_steps=model.num_steps,
        global_size=model.global_size,
        encoder={k: _Mlp.of(model.encoder[k]) for k in ("edge", "node", "global")},
        code_w=torch.cat([E0 + E1, E0]).t(),
        code_b=torch.cat([be, be]),
        type_w=torch.cat([R0 + R1, S0 + S1, V0 + V1, R0, V0, S0]).t(),
        glob_w=torch.cat([U0 + U1, NU0 + NU1, GU0 + GU1, U0, NU0, GU0]).t(),
        own_b=model.core["node"][0].bias,
        glob_b=model.core["global"][0].bias,
        edge_w=E1.t(),
        node_w=torch.cat([R1, V1, S1]).t(),
        graph_w=torch.cat([U1, NU1, GU1]).t(),
        recv_w=A.t(),
        sum_w=torch.cat([GE, GV], 1).t(),
        edge_mlp=_Mlp.of(model.core["edge"], skip_first=True),
        node_mlp=_Mlp.of(model.core["node"], skip_first=True),
        global_mlp=_Mlp.of(model.core["global"], skip_first=True),
        readout=_Mlp.of(model.decoder["global"]),
        out_w=model.output.weight.t(),
        out_b=model.output.bias,
    )


def graph_sums(graph_sum, received: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """``graph_sum @ [received, v]`` (``[B, 2N]``) as two sums of ``[V, N]`` rows, then joined: each column's sum is
    the same (the same rows in the same order), without the ``[V, 2N]`` concatenation, which cost the 1-step model
    more than the sums (``embedding_bag`` is also several times faster on rows of ``N`` than of ``2N``)."""
    return torch.cat([graph_sum @ received, graph_sum @ v], 1)


def run(w: Weights, g, *, steps_out: str = "all") -> torch.Tensor:
    """Logits ``[steps, B, actions]`` of every step (``steps_out="last"``: ``[1, B, actions]``) of ``w`` on ``g``.

    ``g`` is a :class:`~baselines.graph_network.model.GraphInputs`. Per-edge and per-node work runs in the dtype of
    ``w``'s per-element weights, the rest (and the logits) in that of its other weights (see :meth:`Weights.to`).
    """
    n, dtype, few = w.latent_size, w.edge_w.dtype, w.out_w.dtype
    symbolic = g.triples is not None
    per_node = (lambda x: x) if g.identity_types else (lambda x: g.op("node_of_type") @ x)
    of_graph, graph_sum = g.op("node_of_graph"), g.op("graph_nodes")
    # the per-edge incidences, built only where used: a 1-step model on symbolic nodes needs neither (its edge
    # update is per triple), and building them was a tenth of its forward pass
    per_edge = not symbolic or w.num_steps > 1
    edge_inputs, receive = (g.op("edge_inputs"), g.op("receive")) if per_edge else (None, None)

    # encoder: per distinct edge pattern, per node type, one global row (the input global is the constant zeros)
    e0 = w.encoder["edge"](g.edge_codes.to(few))  # [C, N]
    v0 = w.encoder["node"](g.node_types.to(few))  # [T, N]
    u0 = w.encoder["global"](g.edge_codes.new_zeros((1, w.global_size), dtype=few))  # [1, N]
    # latent₀ terms: the global's are one row for every graph, folded into the edge pattern's and node type's
    ge_1, gv_1, gu_1, ge_c, gv_c, gu_c = torch.mm(u0, w.glob_w).split(n, 1)
    code_1, code_c = torch.addmm(w.code_b, e0, w.code_w).split(n, 1)
    code_1, code_c = code_1 + ge_1, code_c + ge_c
    recv_1, send_1, own_1, recv_c, own_c, send_c = torch.mm(v0, w.type_w).split(n, 1)
    own_1, own_c = own_1 + (gv_1 + w.own_b), own_c + (gv_c + w.own_b)
    glob_1, glob_c = gu_1 + w.glob_b, gu_c + w.glob_b

    # step 1
    if symbolic:  # every input of the first edge update is a function of the edge's triple
        tr = g.triples
        e = w.edge_mlp.rest((code_1[tr[:, 0]] + recv_1[tr[:, 1]] + send_1[tr[:, 2]]).to(dtype))  # [K, N]
        received = g.op("receive_triple") @ e
        key_c = code_c[tr[:, 0]].to(dtype)  # the later steps' per-key constant: one row per triple
    else:
        e = w.edge_mlp.rest(edge_inputs @ torch.cat([per_node(recv_1), per_node(send_1), code_1]).to(dtype))
        received = receive @ e  # [V, N]
        key_c = code_c.to(dtype)  # one row per edge pattern
    v = w.node_mlp.rest(torch.addmm(per_node(own_1).to(dtype), received, w.recv_w))
    u = w.global_mlp.rest(torch.addmm(glob_1, graph_sums(graph_sum, received, v).to(few), w.sum_w))
    outputs = [u] if steps_out == "all" or w.num_steps == 1 else []

    # steps 2..: the latent₀ terms are constants; the node and global latents' terms are per node and per graph
    if w.num_steps > 1:  # a 1-step model has no later step: its [V, 3N] gather was the largest of its pass
        node_c = per_node(torch.cat([recv_c, own_c, send_c], 1)).to(dtype)  # [V, 3N]
    for step in range(1, w.num_steps):
        nodes = torch.addmm(node_c, v, w.node_w)  # [V, 3N]: receiver, own and sender terms
        glob = torch.mm(u, w.graph_w)  # [B, 3N]: the global's terms in the edge, node and global updates
        recv_own = nodes[:, : 2 * n] + (of_graph @ glob[:, : 2 * n]).to(dtype)
        if symbolic and step == 1:  # e is still one row per triple, and so is its own term
            pre = edge_inputs @ torch.cat([recv_own[:, :n], nodes[:, 2 * n :], torch.addmm(key_c, e, w.edge_w)])
        else:
            pre = (edge_inputs @ torch.cat([recv_own[:, :n], nodes[:, 2 * n :], key_c])).addmm_(e, w.edge_w)
        e = w.edge_mlp.rest(pre)
        received = receive @ e
        v = w.node_mlp.rest(torch.addmm(recv_own[:, n:], received, w.recv_w))
        sums = graph_sums(graph_sum, received, v).to(few)  # [B, 2N]: the graph's Σ e′ and Σ v′
        u = w.global_mlp.rest(torch.addmm(glob[:, 2 * n :] + glob_c, sums, w.sum_w))
        if steps_out == "all" or step == w.num_steps - 1:
            outputs.append(u)
    logits = torch.addmm(w.out_b, w.readout(torch.cat(outputs)), w.out_w)
    return logits.reshape(len(outputs), -1, logits.shape[1])


class Inference:
    """An ``EncodeProcessDecode``'s split weights prepared once (contiguous, in ``dtype``), for repeated inference.

    A snapshot: built from the parameters as they are at construction (an optimizer step changes parameters in
    place, and fused Adam does not even bump their version counters, so no cache could tell).
    """

    def __init__(self, model, dtype: torch.dtype | None = None) -> None:
        with torch.no_grad():
            w = split_weights(model)
            self.weights = w.to(w.edge_w.dtype if dtype is None else dtype)

    @torch.no_grad()
    def __call__(self, g, *, steps_out: str = "last") -> torch.Tensor:
        """Logits ``[steps, B, actions]`` (by default of the last step only: ``[1, B, actions]``)."""
        return run(self.weights, g, steps_out=steps_out)
