#!/usr/bin/env python3
"""How a simulated dataset's quick run compares with the paper: the acceptance check of ``bimacs-sim-v2`` (#24).

    python tools/sim_acceptance.py RUN_DIR [--out FILE.md]

``RUN_DIR`` is a ``reproduce`` run folder, or a ``reproduce --seeds K`` folder of ``seed_<s>/`` run folders (every
figure is then the mean over the seeds, with the std). From each seed's ``predictions/<model>.npz`` the official
scorer computes, per model of the paper's Table II: top-1 / top-3 macro F1 over the 6 folds and over folds 3–6 alone
(the folds the fit never saw), beside the paper's numbers and the tolerances (±0.03 top-1, ±0.04 top-3; folds 3–6
±0.04 top-1); the window's gain (reference − no-temporal, top-1); and Table I's agreement (the reference's per-class
F1 against the paper's: Pearson r ≥ 0.95, mean absolute difference ≤ 0.06). Prints a Markdown table, or writes it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bimanual_bench import load_dataset  # noqa: E402
from bimanual_bench.predictions import load_predictions  # noqa: E402
from bimanual_bench.recording import parse_key  # noqa: E402
from bimanual_bench.scoring import score  # noqa: E402
from bimanual_bench.scoring.report import PAPER_TABLE_II, table_i_agreement  # noqa: E402

TOL_TOP1, TOL_TOP3, TOL_CHECK = 0.03, 0.04, 0.04
CHECK_FOLDS = (3, 4, 5, 6)


def seed_folders(run: Path) -> list[Path]:
    folders = sorted(p for p in run.glob("seed_*") if (p / "run.json").is_file())
    return folders or [run]


def _mean_std(values: list[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=np.float64)
    return float(a.mean()), float(a.std(ddof=1)) if len(a) > 1 else 0.0


def _fmt(mean: float, std: float, n: int) -> str:
    return f"{mean:.3f} ± {std:.3f}" if n > 1 else f"{mean:.3f}"


def check(run: Path) -> str:
    folders = seed_folders(run)
    record = json.loads((folders[0] / "run.json").read_text())
    dataset = load_dataset(record["dataset"]["id"], progress=False)
    figures: dict[str, dict[str, list[float]]] = {}
    agreement: list[dict] = []
    for folder in folders:
        for model in PAPER_TABLE_II:
            path = folder / "predictions" / f"{model}.npz"
            if not path.is_file():
                continue
            preds = load_predictions(path)
            report = score(preds, dataset)
            full = report.summary()
            check_preds = {k: v for k, v in preds.items() if parse_key(k)[0] in CHECK_FOLDS}
            part = score(check_preds, dataset, folds=CHECK_FOLDS).summary()
            f = figures.setdefault(model, {"top1": [], "top3": [], "check": []})
            f["top1"].append(full["top1_macro_f1"])
            f["top3"].append(full["top3_macro_f1"])
            f["check"].append(part["top1_macro_f1"])
            if model == "reference":
                agreement.append(table_i_agreement(report))
    n = len(folders)
    rows = [
        "| model | top-1 (6 folds) | paper | within ±0.03 | top-3 | paper | within ±0.04 | top-1 folds 3–6 | "
        "within ±0.04 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for model, f in figures.items():
        _, p1, p3 = PAPER_TABLE_II[model]
        (m1, s1), (m3, s3), (mc, sc) = _mean_std(f["top1"]), _mean_std(f["top3"]), _mean_std(f["check"])
        rows.append(
            f"| {model} | {_fmt(m1, s1, n)} | {p1:.2f} | {'yes' if abs(m1 - p1) <= TOL_TOP1 else 'NO'} "
            f"({m1 - p1:+.3f}) | {_fmt(m3, s3, n)} | {p3:.2f} | {'yes' if abs(m3 - p3) <= TOL_TOP3 else 'NO'} "
            f"({m3 - p3:+.3f}) | {_fmt(mc, sc, n)} | {'yes' if abs(mc - p1) <= TOL_CHECK else 'NO'} ({mc - p1:+.3f}) |"
        )
    lines = [
        f"`{record['dataset']['id']}`, preset {record['preset']}, {n} seed(s) ({', '.join(f.name for f in folders)})",
        "",
    ]
    lines += rows
    if "reference" in figures and "no-temporal" in figures:
        gains = np.subtract(figures["reference"]["top1"], figures["no-temporal"]["top1"])
        g, gs = _mean_std(list(gains))
        lines += ["", f"Window's gain (reference − no-temporal, top-1, per seed: "
                  f"{' / '.join(f'{x:+.3f}' for x in gains)}): {_fmt(g, gs, n)} "
                  f"({'≥' if g >= 0.015 else '<'} +0.015)."]  # fmt: skip
    if agreement:
        r, rs = _mean_std([a["top1_pearson"] for a in agreement])
        mad, ms = _mean_std([a["top1_mad"] for a in agreement])
        r3, _ = _mean_std([a["top3_pearson"] for a in agreement])
        lines += [f"Table I, the reference's per-class F1 against the paper's ({agreement[0]['top1_classes']} "
                  f"classes): Pearson r {_fmt(r, rs, n)} top-1 ({'≥' if r >= 0.95 else '<'} 0.95; top-3 {r3:.3f}), "
                  f"mean absolute difference {_fmt(mad, ms, n)} ({'≤' if mad <= 0.06 else '>'} 0.06)."]  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    text = check(args.run)
    if args.out:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
