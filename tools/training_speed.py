"""Training-step throughput of this tree against another checkout (e.g. commit 94fc506), side by side in one run.

    git worktree add /tmp/before 94fc506
    python tools/training_speed.py --baseline /tmp/before [--rounds 4] [--threads 1] [--json speed.json]

For each size (``quick``: latent 64, ``paper``: latent 256, both 2-layer MLPs) and each number of processing steps
(1, 4, 10 by default) it measures, in a fresh process per tree, the reference model's training step as the trainer
runs it: real batches of fold 1 of ``bimacs-sim-v1`` (512 samples drawn from the training recordings, filtered as the
paper does, built beforehand as the loader thread does), forward of every step, the mean cross-entropy over the step
outputs, backward (in pieces where that tree's configuration splits batches) and fused Adam; one warm-up step, then
``--rounds`` timed steps, the same batches and seed for both trees. The two trees alternate per configuration, so
both see the same machine. Printed: samples/s of each, their ratio, and each tree's k-step cost relative to its own
1-step cost (a k-step step at ``1.3·k`` or less of the 1-step one is the target of the speed issue).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent

CHILD = r"""
import json, sys, time
import numpy as np, torch
torch.set_num_threads(int(sys.argv[4]))
from bimanual_bench.data import load_dataset
from bimanual_bench.splits import make_fold
from baselines.registry import experiment
from baselines.graph_network.model import training_loss
from baselines.graph_network.training import build_model, hand_samples, make_pieces

preset, steps, rounds = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
ds = load_dataset("bimacs-sim-v1", progress=False)
fold = make_fold(ds.keys, 1)
cfg = experiment("reference", preset, num_steps=steps)
pool = hand_samples(ds, fold.train)
rng = np.random.default_rng(0)
batches = []
for _ in range(rounds + 1):
    chunk = pool.take(rng.permutation(len(pool))[:512])
    batches.append([(i.prepare(steps, training=True), y) for i, y in make_pieces(ds.scene_graphs, chunk, cfg)])
torch.manual_seed(0)
model = build_model(cfg)
opt = torch.optim.Adam(model.parameters(), lr=1e-3, fused=True)

def step(pieces):
    opt.zero_grad(set_to_none=True)
    n = sum(len(y) for _, y in pieces)
    for inputs, y in pieces:
        (training_loss(model(inputs), y) * (len(y) / n)).backward()
    opt.step()
    return n

step(batches[0])
t0, n = time.perf_counter(), 0
for b in batches[1:]:
    n += step(b)
dt = time.perf_counter() - t0
print(json.dumps({"samples_per_s": n / dt, "seconds_per_step": dt / rounds, "samples": n / rounds,
                  "pieces": len(batches[1]), "latent": cfg.model.latent_size}))
"""


def measure(tree: Path, preset: str, steps: int, rounds: int, threads: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_WAIT_POLICY": "PASSIVE"}
    out = subprocess.run(
        [sys.executable, "-c", CHILD, preset, str(steps), str(rounds), str(threads)],
        env=env,
        cwd=tree,
        capture_output=True,
        text=True,
        check=False,
    )
    if out.returncode != 0:
        raise SystemExit(f"{tree} ({preset}, {steps} steps) failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--baseline", required=True, type=Path, help="the other checkout (e.g. a worktree of 94fc506)")
    p.add_argument("--sizes", default="quick,paper", help="presets whose sizes to measure (default: quick,paper)")
    p.add_argument("--steps", default="1,4,10", help="processing steps (default: 1,4,10)")
    p.add_argument("--rounds", type=int, default=4, help="timed training steps per configuration (default: 4)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default: 1)")
    p.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = p.parse_args(argv)
    sys.path.insert(0, str(HERE))
    from baselines.study import cpu_name

    trees = {"before": args.baseline.resolve(), "now": HERE}
    rows = []
    for preset in args.sizes.split(","):
        for steps in (int(s) for s in args.steps.split(",")):
            r = {"size": preset, "steps": steps}
            for name, tree in trees.items():
                r[name] = measure(tree, preset, steps, args.rounds, args.threads)
            r["ratio"] = r["now"]["samples_per_s"] / r["before"]["samples_per_s"]
            rows.append(r)
            print(
                f"{preset} (latent {r['now']['latent']}), {steps} steps: before {r['before']['samples_per_s']:.1f} "
                f"samples/s, now {r['now']['samples_per_s']:.1f} ({r['ratio']:.2f}x)",
                flush=True,
            )
    for r in rows:
        one = next(o for o in rows if o["size"] == r["size"] and o["steps"] == 1)
        for name in trees:
            r[f"{name}_cost_vs_1_step"] = r[name]["seconds_per_step"] / one[name]["seconds_per_step"]
    print(f"\n{cpu_name()}, {args.threads} torch thread(s), {args.rounds} timed steps of 512 drawn samples each\n")
    print("| size | steps | before samples/s | now samples/s | now / before | before: k / 1 | now: k / 1 |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['size']} (latent {r['now']['latent']}) | {r['steps']} | {r['before']['samples_per_s']:.1f} | "
            f"{r['now']['samples_per_s']:.1f} | {r['ratio']:.2f}x | {r['before_cost_vs_1_step']:.1f} | "
            f"{r['now_cost_vs_1_step']:.1f} |"
        )
    if args.json:
        args.json.write_text(json.dumps({"cpu": cpu_name(), "threads": args.threads, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
