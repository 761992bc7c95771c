"""The reference beside its PyTorch Geometric peer (``benchmarks/pyg_peer.py``), side by side in one process.

    python tools/peer_speed.py [--steps 1,4,10] [--latent 64,128,256] [--threads 1] [--batch 64] [--rounds 3]

For every size: the training step (forward of every step, the mean cross-entropy over the step outputs, backward,
fused Adam) of both models from the same weights on the same batch of ``--batch`` training samples of fold 1 of
``bimacs-sim-mini-v2`` (drawn from the training recordings and filtered as the trainer does; the reference in its
pieces, the peer on the whole batch as a PyG user would run it; inputs built beforehand, as the loader thread
does), and the online latency of both hands of one frame (``GraphNetworkAgent`` against ``TorchAgent`` with
``to_input=to_pyg``, the frames of ``bench-inference``). The two alternate round by round (A B A B ...) and the
medians are compared, so load on a shared machine hits both alike. Prints a Markdown table.

Commit d318d6a is not a third column: its forward and backward code (``baselines/graph_network/split_weights.py`` and
``model.py``) is byte-identical to this tree's (``git diff d318d6a HEAD -- baselines/graph_network/split_weights.py
baselines/graph_network/model.py`` is empty).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def step_ref(model, opt, b) -> int:
    """One training step of the reference on its pieces; the samples it trained on."""
    from baselines.graph_network.model import training_loss

    opt.zero_grad(set_to_none=True)
    n = sum(len(y) for _, y in b[0])
    for inputs, y in b[0]:
        (training_loss(model(inputs), y) * (len(y) / n)).backward()
    opt.step()
    return n


def step_peer(model, opt, b) -> int:
    """One training step of the peer on the whole PyG batch."""
    from baselines.graph_network.model import training_loss

    opt.zero_grad(set_to_none=True)
    training_loss(model(b[1], steps_out="all"), b[2]).backward()
    opt.step()
    return len(b[2])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", default="1,4,10")
    p.add_argument("--latent", default="64,128,256")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--batch", type=int, default=64, help="training samples drawn per step (before the filters)")
    p.add_argument("--rounds", type=int, default=3, help="timed training steps of each model per size")
    p.add_argument("--frames", type=int, default=12, help="online frames timed per size")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)

    import bimanual_bench
    from baselines.bench_inference import machine, online_observations, time_agents
    from baselines.graph_network.agent import GraphNetworkAgent
    from baselines.graph_network.training import _filtered, build_model, hand_samples, make_pieces
    from baselines.registry import experiment
    from benchmarks.pyg_peer import PygAgent, PygEncodeProcessDecode
    from bimanual_bench.pyg import to_pyg
    from bimanual_bench.torch import TorchAgent

    ds = bimanual_bench.load_dataset("bimacs-sim-mini-v2", progress=False)
    pool = hand_samples(ds, list(ds.fold(1).train))
    observations = online_observations(ds, 1, args.frames, 10)
    print(f"{machine()}; bimacs-sim-mini-v2 fold 1; batches of {args.batch} drawn samples, {args.rounds} rounds\n")
    print(
        "| latent | steps | train ref samples/s | train PyG samples/s | ref / PyG | online ref ms | online PyG ms "
        "| ref / PyG |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for latent in map(int, args.latent.split(",")):
        for steps in map(int, args.steps.split(",")):
            cfg = experiment("reference", "quick", num_steps=steps, latent_size=latent)
            rng = np.random.default_rng(0)
            batches = []
            for _ in range(args.rounds + 1):
                chunk = pool.take(rng.permutation(len(pool))[: args.batch])
                pieces = [(i.prepare(steps, training=True), y) for i, y in make_pieces(ds.scene_graphs, chunk, cfg)]
                batch, keep, kept = _filtered(ds.scene_graphs, chunk, cfg)
                data = to_pyg(batch.select(keep))
                batches.append((pieces, data, torch.from_numpy(kept.labels[keep].astype(np.int64))))
            torch.manual_seed(0)
            ref = build_model(cfg)
            peer = PygEncodeProcessDecode.from_reference(ref)
            opts = {m: torch.optim.Adam(m.parameters(), lr=1e-3, fused=True) for m in (ref, peer)}

            step_ref(ref, opts[ref], batches[0]), step_peer(peer, opts[peer], batches[0])
            rates = {"ref": [], "peer": []}
            for b in batches[1:]:
                for name, f, m in (("ref", step_ref, ref), ("peer", step_peer, peer)):
                    t0 = time.perf_counter()
                    n = f(m, opts[m], b)
                    rates[name].append(n / (time.perf_counter() - t0))
            agents = {
                "ref": GraphNetworkAgent(ref.eval(), cfg),
                "peer": TorchAgent(PygAgent(peer), window=10, to_input=to_pyg, mirroring=cfg.model.mirroring),
            }
            times, _ = time_agents(agents, observations)
            tr = {k: float(np.median(v)) for k, v in rates.items()}
            on = {k: float(np.median(v)) for k, v in times.items()}
            print(
                f"| {latent} | {steps} | {tr['ref']:.0f} | {tr['peer']:.0f} | {tr['ref'] / tr['peer']:.2f}x "
                f"| {on['ref']:.2f} | {on['peer']:.2f} | {on['peer'] / on['ref']:.2f}x |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
