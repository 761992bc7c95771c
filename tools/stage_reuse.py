"""What reusing the noise-free stages saves when corrupted sets are generated one after another (as a worker does).

    python tools/stage_reuse.py [--dataset bimacs-sim-v2]

Generates three corrupted sets serially, each twice in alternating order: once with the memo of noise-free stages
emptied (every recording's script, scene and motion simulated again: the old path) and once with it as the set
before left it (filled: every set generated serially fills it); prints the CPU seconds of each, their ratio, and
whether both give the same content hash.
"""

from __future__ import annotations

import argparse
import time

from bimanual_bench import data
from bimanual_bench.sim import generate as gen

CELLS = (("occlusion-drift", 2), ("lost-hands", 4), ("contact-merge", 3))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--dataset", default="bimacs-sim-v2")
    args = p.parse_args()
    data.load_corrupted(args.dataset, "depth-jitter", 1, progress=False, processes=1)  # every set fills the memo
    seconds: dict[str, list[float]] = {"emptied": [], "filled": []}
    same = True
    for corruption, severity in CELLS:
        hashes = set()
        for mode in ("emptied", "filled") if severity % 2 else ("filled", "emptied"):
            data._CORRUPTED.clear()
            if mode == "emptied":
                gen.clear_staged()
            t = time.process_time()
            ds = data.load_corrupted(args.dataset, corruption, severity, progress=False, processes=1)
            seconds[mode].append(time.process_time() - t)
            hashes.add(ds.content_hash)
        same &= len(hashes) == 1
    data._CORRUPTED.clear()
    gen.clear_staged()
    for mode, values in seconds.items():
        print(f"memo {mode}: " + ", ".join(f"{s:.1f}" for s in values) + " s CPU")
    ratio = sum(seconds["filled"]) / sum(seconds["emptied"])
    print(f"filled / emptied: {ratio:.2f}; the same content hash both ways: {same}")


if __name__ == "__main__":
    main()
