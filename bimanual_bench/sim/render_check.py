"""The acceptance check of stage 2 on rendered simulator recordings: extracted boxes against the true ones.

For each recording (a clip of ``frames`` frames from its middle) the simulator renders RGB-D frames and the stage-1
stand-ins (:mod:`.render`), :func:`bimanual_bench.perception.pipeline.extract_recording` runs stages 2–3 on them,
and every frame's extracted boxes are matched to the true (noise-free) boxes the frames were drawn from: by class,
one to one, maximising the 3D IoU (an instance's class is its frame's ``class_name``). Figures, per class:

- ``IoU``: median 3D IoU over the frames where the true object is in view, a frame without a matching extracted box
  counting 0 (missed); ``IoU matched``: the median over matched frames only; ``found``: the share matched;
- ``rel agree``: relation bits (:func:`~bimanual_bench.perception.relations.compute_relation_bits`, ``kit`` mode)
  from the extracted boxes and past boxes against those from the true boxes (past boxes 333 ms back), over every
  (ordered pair, relation) entry of the matched objects of a frame; each entry counts for both objects' classes;
  ``rel agree (set)`` the same over the entries set in either.

The gate: median IoU (misses as 0) ≥ 0.7 over all objects but the thin ones (hammer, saw) and the hands, and
relation agreement ≥ 90 %. The paper's failure shows in the rows: thin objects (their box is often the abdomen
behind them, the larger depth cluster) and the green bottle (no depth, so never found), listed apart from the
clear bottle.

``python -m bimanual_bench.sim.render_check [--per-task 2] [--frames 40] [--seed N]`` prints the table.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from .. import vocab
from ..perception.pipeline import extract_recording
from ..perception.relations import compute_relation_bits
from ..recording import Recording
from .render import RenderParams, SimScene, render_recording, sim_scene
from .world import THIN_OBJECTS

IOU_GATE = 0.7
RELATION_GATE = 0.9
HANDS = frozenset({"RightHand", "LeftHand"})


def iou_3d(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3D IoU of axis-aligned boxes ``[..., 6]`` ``(x0, x1, y0, y1, z0, z1)`` (broadcasting)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    lo = np.maximum(a[..., 0::2], b[..., 0::2])
    hi = np.minimum(a[..., 1::2], b[..., 1::2])
    inter = np.prod(np.clip(hi - lo, 0, None), axis=-1)
    va = np.prod(a[..., 1::2] - a[..., 0::2], axis=-1)
    vb = np.prod(b[..., 1::2] - b[..., 0::2], axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(inter > 0, inter / (va + vb - inter), 0.0)


def class_label(scene: SimScene, e: int) -> str:
    """The row an entity counts in: its class, the bottle split into green and clear."""
    name = scene.class_names[e]
    if name == "bottle":
        return "bottle (green)" if scene.green_bottle else "bottle (clear)"
    return name


@dataclass
class Tally:
    """Per-class accumulators."""

    ious: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    rel_total: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    rel_agree: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    set_total: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    set_agree: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    rel_all: list[int] = field(default_factory=lambda: [0, 0, 0, 0])  # agree, total, set agree, set total
    recordings: int = 0
    frames: int = 0


def compare(scene: SimScene, frames: Sequence[int], rec: Recording, tally: Tally) -> None:
    """Match ``rec`` (extracted from the clip ``frames`` of ``scene``) to the true boxes and add to ``tally``."""
    from .render import Renderer

    renderer = Renderer(scene)
    lag = scene.past_lag()
    t0 = frames[0]
    nrel = len(vocab.RELATIONS)
    tally.recordings += 1
    for n, t in enumerate(frames):
        tally.frames += 1
        true = scene.true_boxes(t)
        true_past = scene.true_boxes(max(t0, t - lag))
        in_view = [e for e in range(len(true)) if renderer.box_2d(true[e]) is not None]
        s = rec.frame_slice(n)
        ext_cls, ext_box, ext_past = rec.class_ids[s], rec.boxes[s], rec.past_boxes[s]
        pairs: list[tuple[int, int]] = []
        for cid in sorted({int(scene.traj.class_ids[e]) for e in in_view}):
            es = [e for e in in_view if scene.traj.class_ids[e] == cid]
            ks = np.flatnonzero(ext_cls == cid)
            if len(ks):
                m = iou_3d(true[es][:, None], ext_box[ks][None])
                rows, cols = linear_sum_assignment(-m)
                pairs += [(es[r], int(ks[c])) for r, c in zip(rows, cols) if m[r, c] > 0]
        matched = {e: k for e, k in pairs}
        for e in in_view:
            tally.ious[class_label(scene, e)].append(
                float(iou_3d(true[e], ext_box[matched[e]])) if e in matched else 0.0
            )
        if len(pairs) < 2:
            continue
        es = [e for e, _ in pairs]
        ks = [k for _, k in pairs]
        bt = compute_relation_bits(true[es][None], true_past[es][None], mode="kit")[0]
        bx = compute_relation_bits(ext_box[ks][None], ext_past[ks][None], mode="kit")[0]
        bits = (1 << np.arange(nrel)).astype(np.uint16)
        at = (bt[..., None] & bits) > 0  # [m, m, R]
        ax = (bx[..., None] & bits) > 0
        off = ~np.eye(len(es), dtype=bool)
        agree = (at == ax) & off[..., None]
        either = (at | ax) & off[..., None]
        labels = [class_label(scene, e) for e in es]
        for i, li in enumerate(labels):
            for lab, row_agree, row_either in ((li, agree[i], either[i]), (li, agree[:, i], either[:, i])):
                tally.rel_total[lab] += int(off[i].sum()) * nrel
                tally.rel_agree[lab] += int(row_agree.sum())
                tally.set_total[lab] += int(row_either.sum())
                tally.set_agree[lab] += int((row_agree & row_either).sum())
        tally.rel_all[0] += int(agree.sum())
        tally.rel_all[1] += int(off.sum()) * nrel
        tally.rel_all[2] += int((agree & either).sum())
        tally.rel_all[3] += int(either.sum())


def default_keys(per_task: int = 1, subjects: Sequence[int] = (2, 3, 4, 5, 6, 1)) -> list[str]:
    """``per_task`` recordings of each task, from different subjects (take 0 … )."""
    keys = []
    for ti, task in enumerate(vocab.TASKS):
        for k in range(per_task):
            s = subjects[(ti + k) % len(subjects)]
            keys.append(f"subject_{s}/{task}/take_{k % 10}")
    return keys


def clip(scene: SimScene, frames: int) -> range:
    """``frames`` frames from the middle of a recording."""
    n = min(frames, scene.num_frames)
    start = max(0, (scene.num_frames - n) // 2)
    return range(start, start + n)


def run_check(
    keys: Sequence[str],
    *,
    frames: int = 40,
    seed: int = 1,
    params: RenderParams | None = None,
    root: str | None = None,
    progress: bool = False,
) -> dict:
    """Render, extract and compare ``keys`` (clips of ``frames`` frames); returns :func:`summarise`'s dict."""
    tally = Tally()
    with tempfile.TemporaryDirectory(prefix="render-check-") as tmp:
        base = root or tmp
        for key in keys:
            scene = sim_scene(key, seed=seed, params=params)
            span = clip(scene, frames)
            path = render_recording(base, key, seed=seed, frames=span, params=params, scene=scene)
            rec = extract_recording(path, progress=progress, with_labels=False)
            compare(scene, list(span), rec, tally)
    return summarise(tally)


def summarise(tally: Tally) -> dict:
    """Per-class rows and the gate figures of a :class:`Tally`."""
    rows = {}
    for lab in sorted(tally.ious, key=lambda x: (x in HANDS, x)):
        v = np.array(tally.ious[lab])
        hit = v > 0
        rows[lab] = {
            "n": int(len(v)),
            "iou": float(np.median(v)),
            "iou_matched": float(np.median(v[hit])) if hit.any() else float("nan"),
            "found": float(hit.mean()),
            "rel_agree": tally.rel_agree[lab] / tally.rel_total[lab] if tally.rel_total[lab] else float("nan"),
            "rel_agree_set": tally.set_agree[lab] / tally.set_total[lab] if tally.set_total[lab] else float("nan"),
        }
    gated = [x for lab, vals in tally.ious.items() for x in vals if lab not in HANDS and lab not in THIN_OBJECTS]
    a, n, sa, sn = tally.rel_all
    out = {
        "recordings": tally.recordings,
        "frames": tally.frames,
        "classes": rows,
        "iou_gated": float(np.median(gated)) if gated else float("nan"),
        "relation_agreement": a / n if n else float("nan"),
        "relation_agreement_set": sa / sn if sn else float("nan"),
    }
    out["passed"] = bool(out["iou_gated"] >= IOU_GATE and out["relation_agreement"] >= RELATION_GATE)
    return out


def format_report(report: dict) -> str:
    from tabulate import tabulate

    body = [
        [lab, r["n"], f"{r['iou']:.3f}", f"{r['iou_matched']:.3f}", f"{100 * r['found']:.1f}",
         f"{100 * r['rel_agree']:.1f}", f"{100 * r['rel_agree_set']:.1f}",
         "thin" if lab in THIN_OBJECTS else ("hand" if lab in HANDS else "")]
        for lab, r in report["classes"].items()
    ]  # fmt: skip
    headers = ["class", "frames", "IoU", "IoU matched", "found %", "rel agree %", "rel agree (set) %", "note"]
    lines = [
        f"{report['recordings']} rendered recordings, {report['frames']} frames",
        tabulate(body, headers=headers, disable_numparse=True, stralign="right"),
        "",
        f"median IoU, objects but thin ones and hands (misses count 0): {report['iou_gated']:.3f} (gate >= {IOU_GATE})",
        f"relation agreement over (pair, relation) entries: {100 * report['relation_agreement']:.2f} % "
        f"(gate >= {100 * RELATION_GATE:g} %); over entries set in either: "
        f"{100 * report['relation_agreement_set']:.2f} %",
        f"passed: {'yes' if report['passed'] else 'NO'}",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bimanual_bench.sim.render_check", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    parser.add_argument("--per-task", type=int, default=2, help="recordings per task (default: %(default)s)")
    parser.add_argument("--frames", type=int, default=40, help="frames per recording (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=1, help="simulator seed (default: %(default)s)")
    parser.add_argument("--keys", nargs="+", default=None, help="these recordings instead")
    parser.add_argument("--keep", default=None, help="render into this folder and keep it")
    args = parser.parse_args(argv)
    keys = args.keys or default_keys(args.per_task)
    start = time.perf_counter()
    report = run_check(keys, frames=args.frames, seed=args.seed, root=args.keep)
    print(format_report(report))
    print(f"({time.perf_counter() - start:.1f} s)")
    return 0 if report["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
