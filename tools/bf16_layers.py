"""Which layers of the reduced-precision (bfloat16) pass lose top-1 agreement with float32 (issue #30 item 4).

    python tools/bf16_layers.py                       # the shipped path, all in float32, then each site in turn
    python tools/bf16_layers.py "" "node_lin,sums"    # chosen variants: the sites kept in float32, comma-separated
    python tools/bf16_layers.py --subset 16 "round_edge,edge_lin,edge_ln,node_lin,node_ln,recv,sums,glob_terms"

The frames and the model are ``bench-inference --preset paper``'s: the untrained paper-size reference (seed 0),
both hands of every frame of the agreement recording of fold 1 of ``bimacs-sim-v2`` (600 frames asked: whole
recordings, spread as bench-inference spreads them), batched as ``predict`` batches them. The pass is
:func:`baselines.graph_network.split_weights.run` rewritten with a dtype per *site*; a variant names the sites that
run in float32, every other one runs in bfloat16 (``""``: the shipped reduced path, whose agreement equals
bench-inference's; all sites: float32, agreement 1):

- ``edge_lin``: the per-edge products (the edge's own term and the edge MLP's Linear), ``edge_ln``: its LayerNorm;
- ``node_lin``: the per-node products (node terms, received-sum term, the node MLP's Linear), ``node_ln``: its
  LayerNorm;
- ``recv``: the sums of the edges each node receives; ``sums``: the graph sums (Σ e′, Σ v′) into the global;
- ``glob_terms``: the per-node addition of the global's terms.

``round_edge`` / ``round_edge_w`` / ``round_edge_mlp`` (with the sites in float32) multiply in float32 by the
per-edge weights rounded to bfloat16 (both, the edge's own term's, the edge MLP's): what rounding the weights alone
costs. Printed per variant: the agreement, the largest and the root-mean-square logit difference from float32.
One torch thread.
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np
import torch
from torch.nn import functional as F

SITES = ("edge_lin", "edge_ln", "node_lin", "node_ln", "recv", "sums", "glob_terms")
ROUNDED = {"round_edge": ("edge_w", "edge_mlp"), "round_edge_w": ("edge_w",), "round_edge_mlp": ("edge_mlp",)}
BF, F32 = torch.bfloat16, torch.float32


def agreement_passes(subset: int | None):
    """The agreement recording's samples with edges as prepared forward passes, and the model."""
    import bimanual_bench
    from baselines.bench_inference import DEFAULT_AGREEMENT_FRAMES
    from baselines.graph_network.graph_tables import scene_graphs
    from baselines.graph_network.training import LEFT, batch_passes, build_model, hand_samples
    from baselines.registry import experiment

    ds = bimanual_bench.load_dataset("bimacs-sim-v2", progress=False)
    config = experiment("reference", "paper")
    torch.manual_seed(0)
    model = build_model(config).eval()
    keys = list(ds.fold(1).test)
    spread = keys[:: max(1, len(keys) // 8)]
    chosen, total = [], 0
    for key in spread + [k for k in keys if k not in spread]:
        if total >= DEFAULT_AGREEMENT_FRAMES:
            break
        chosen.append(key)
        total += ds[key].num_frames
    graphs = scene_graphs(ds, config)
    samples = hand_samples(ds, chosen)
    passes = []
    for start in range(0, len(samples), config.train.predict_batch):
        part = samples.take(slice(start, start + config.train.predict_batch))
        b = graphs.batch(
            part.frames, window=10, mirror=part.hands == LEFT, features="all", mirroring=config.model.mirroring
        )
        for inputs, _ in batch_passes(b, np.flatnonzero(b.n_edge > 0), config):
            passes.append(inputs.prepare(config.model.num_steps, training=False))
    print(f"recordings {chosen}: {len(samples)} samples, {len(passes)} passes", flush=True)
    return model, passes[:subset] if subset else passes


class SitePass:
    """:func:`fast.run` with a dtype per site (float32 for the sites named, bfloat16 for the others)."""

    def __init__(self, model) -> None:
        from baselines.graph_network.split_weights import split_weights

        with torch.no_grad():
            self.w32 = split_weights(model).to(F32)
            self.wbf = self.w32.to(BF)
            self.rounded = copy.deepcopy(self.w32)
            self.rounded.edge_w = self.wbf.edge_w.float()
            self.rounded.edge_mlp = self.wbf.edge_mlp.to(F32)
        self.round: tuple[str, ...] = ()

    def pick(self, name: str, d: torch.dtype):
        if d == F32 and name in self.round:
            return getattr(self.rounded, name)
        return getattr(self.w32 if d == F32 else self.wbf, name)

    @torch.no_grad()
    def __call__(self, g, keep: tuple[str, ...]) -> torch.Tensor:
        self.round = next((ROUNDED[k] for k in keep if k in ROUNDED), ())
        w, pick = self.w32, self.pick
        n = w.latent_size

        def dt(site):
            return F32 if site in keep else BF

        per_node = (lambda x: x) if g.identity_types else (lambda x: g.op("node_of_type") @ x)
        of_graph, graph_sum = g.op("node_of_graph"), g.op("graph_nodes")
        edge_inputs, receive = g.op("edge_inputs"), g.op("receive")

        def rest(name, x, lin, ln):
            d = dt(lin)
            m = pick(name, d)
            x = x.to(d).relu_()
            for wt, b in m.linears:
                x = torch.addmm(b, x, wt).relu_()
            return F.layer_norm(x.to(dt(ln)), (n,), *pick(name, dt(ln)).norm)

        e0 = w.encoder["edge"](g.edge_codes)
        v0 = w.encoder["node"](g.node_types)
        u0 = w.encoder["global"](g.edge_codes.new_zeros((1, w.global_size)))
        ge_1, gv_1, gu_1, ge_c, gv_c, gu_c = torch.mm(u0, w.glob_w).split(n, 1)
        code_1, code_c = torch.addmm(w.code_b, e0, w.code_w).split(n, 1)
        code_1, code_c = code_1 + ge_1, code_c + ge_c
        recv_1, send_1, own_1, recv_c, own_c, send_c = torch.mm(v0, w.type_w).split(n, 1)
        own_1, own_c = own_1 + (gv_1 + w.own_b), own_c + (gv_c + w.own_b)
        glob_1, glob_c = gu_1 + w.glob_b, gu_c + w.glob_b
        de, dn, dsum = dt("edge_lin"), dt("node_lin"), dt("sums")
        tr = g.triples  # symbolic nodes (the reference's "all" features)
        e = rest("edge_mlp", code_1[tr[:, 0]] + recv_1[tr[:, 1]] + send_1[tr[:, 2]], "edge_lin", "edge_ln")
        received = g.op("receive_triple") @ e.to(dt("recv"))
        key_c = code_c[tr[:, 0]].to(de)
        pre_v = torch.addmm(per_node(own_1).to(dn), received.to(dn), pick("recv_w", dn))
        v = rest("node_mlp", pre_v, "node_lin", "node_ln")
        sums = (graph_sum @ torch.cat([received.to(dsum), v.to(dsum)], 1)).float()
        u = w.global_mlp.rest(torch.addmm(glob_1, sums, w.sum_w))
        node_c32 = per_node(torch.cat([recv_c, own_c, send_c], 1))
        for step in range(1, w.num_steps):
            nodes = torch.addmm(node_c32.to(dn), v.to(dn), pick("node_w", dn))
            glob = torch.mm(u, w.graph_w)
            dg = F32 if "glob_terms" in keep else nodes.dtype
            recv_own = nodes[:, : 2 * n].to(dg) + (of_graph @ glob[:, : 2 * n]).to(dg)
            ew = pick("edge_w", de)
            table = [recv_own[:, :n].to(de), nodes[:, 2 * n :].to(de)]
            if step == 1:
                pre = edge_inputs @ torch.cat([*table, torch.addmm(key_c, e.to(de), ew)])
            else:
                pre = (edge_inputs @ torch.cat([*table, key_c])).addmm_(e.to(de), ew)
            e = rest("edge_mlp", pre, "edge_lin", "edge_ln")
            received = receive @ e.to(dt("recv"))
            pre_v = torch.addmm(recv_own[:, n:].to(dn), received.to(dn), pick("recv_w", dn))
            v = rest("node_mlp", pre_v, "node_lin", "node_ln")
            sums = (graph_sum @ torch.cat([received.to(dsum), v.to(dsum)], 1)).float()
            u = w.global_mlp.rest(torch.addmm(glob[:, 2 * n :] + glob_c, sums, w.sum_w))
        return torch.addmm(w.out_b, w.readout(u), w.out_w)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("variants", nargs="*", help='sites kept in float32, comma-separated ("" for none)')
    p.add_argument("--subset", type=int, default=None, help="only the first N forward passes (of 62)")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    variants = [tuple(v.split(",")) if v else () for v in args.variants] or [(), SITES, *((s,) for s in SITES)]
    model, passes = agreement_passes(args.subset)
    run = SitePass(model)
    t0 = time.perf_counter()
    ref = torch.cat([run(g, SITES) for g in passes])
    top2 = ref.topk(2, 1).values
    margin = (top2[:, 0] - top2[:, 1]).numpy()
    print(
        f"float32: {time.perf_counter() - t0:.1f} s, {len(ref)} samples; top-1 logit margin median "
        f"{np.median(margin):.2e}, 5th percentile {np.percentile(margin, 5):.2e}",
        flush=True,
    )
    for keep in variants:
        t0 = time.perf_counter()
        low = torch.cat([run(g, keep) for g in passes])
        agree = float((low.argmax(1) == ref.argmax(1)).float().mean())
        diff, rms = float((low - ref).abs().max()), float((low - ref).pow(2).mean().sqrt())
        print(
            f"float32 at {','.join(keep) or 'none':40s} agreement {agree:.4f}  max|dlogit| {diff:.2e} rms {rms:.2e}"
            f"  {time.perf_counter() - t0:.1f} s",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
