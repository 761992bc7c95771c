"""The acceptance check of stage 2 on rendered simulator recordings: extracted boxes against the true ones.

For each recording (a clip of ``frames`` frames from its middle) the simulator renders depth frames and the stage-1
stand-ins (:mod:`.render`), :func:`bimanual_bench.perception.pipeline.extract_recording` runs stages 2–3 on them,
and every frame's extracted (tracked, smoothed) boxes are matched to the reference boxes: by class, one to one,
maximising the 3D IoU (an instance's class is its frame's ``class_name``).

The reference (:func:`reference_boxes`) is what stage 2 is specified to measure of the true (noise-free) solids
the frames were drawn from: a hand's whole box, and for an object the bounding box of its part outside the table
crop box, since pipeline.md zeroes the object-cloud points inside that box (half-extents (350, 20, 350) mm about
the cam-norm offsets, whose top lies 10 mm above the table top): an object standing on the table loses its bottom
10 mm by design, which for a 22 mm knife is alone an IoU of 0.55 against the whole solid. The IoU is the standard
axis-aligned one (:func:`iou_3d`). Figures, per class:

- ``IoU``: median 3D IoU over the frames where the object is in view (at least ``min_visible_px`` unoccluded
  pixels, the stand-in detector's own rule: an object hidden under another is nobody's to find), a frame without
  a matching extracted box counting 0 (missed); ``IoU matched``: the median over matched frames only; ``found``:
  the share matched; ``IoU solid``: the median IoU against the whole true solid instead;
- ``alone``: the share of those frames in which no other solid (a hand, an object, the torso; for hands also the
  table) comes within the clustering tolerance (25 mm) of the object's true box, and the median IoU over those
  frames (``IoU alone``) and the others (``IoU contact``): touching solids are one Euclidean cluster, so an
  object in contact is boxed together with whatever touches it inside its 2D box (the pipeline as specified);
- ``rel agree``: relation bits (:func:`~bimanual_bench.perception.relations.compute_relation_bits`, ``kit`` mode)
  from the extracted boxes and past boxes against those from the true boxes (past boxes 333 ms back), over every
  (ordered pair, relation) entry of the matched objects of a frame; each entry counts for both objects' classes;
  ``rel agree (set)`` the same over the entries set in either.

The gate: over the objects with nothing within the clustering tolerance (25 mm; the ``alone`` frames), all but the
thin ones (hammer, saw) and the hands, median IoU (misses as 0) ≥ 0.7; and relation agreement ≥ 90 %. The median
over all those objects, touching ones included, is reported but not gated: about half of the object-frames have a
hand or another object within 25 mm, which stage 2 as specified clusters together with the object (median IoU
about 0.33 there, 0.62 overall even with a noise-free sensor and detector), so no stage 2 true to the
specification reaches 0.7 on them. The paper's failures show in the rows: thin objects and the green bottle (no
depth, so never found), listed apart from the clear bottle.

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
from ..perception.cloud import TableCrop
from ..perception.clustering import CLUSTER_TOLERANCE_MM
from ..perception.pipeline import extract_recording
from ..perception.relations import compute_relation_bits
from ..recording import Recording
from .noise import box_gaps
from .render import Frame, RenderParams, SimScene, render_recording, sim_scene, table_box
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


def outside_box(boxes: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The bounding box of the part of each box ``[..., 6]`` outside the box ``lower..upper`` (corners ``[3]``).

    That part is the union of the slabs of the box beyond each of the other box's six faces; NaN where nothing is
    left (the box lies inside). A box that misses ``lower..upper`` comes back unchanged.
    """
    b = np.asarray(boxes, dtype=np.float64)
    lo_b, hi_b = b[..., 0::2], b[..., 1::2]
    out_lo = np.full(lo_b.shape, np.inf)
    out_hi = np.full(hi_b.shape, -np.inf)
    for axis in range(3):
        for side in (0, 1):  # the slab below the lower face, then above the upper face
            if side == 0:
                ok = lo_b[..., axis] < lower[axis]
                p_lo, p_hi = lo_b.copy(), hi_b.copy()
                p_hi[..., axis] = np.minimum(hi_b[..., axis], lower[axis])
            else:
                ok = hi_b[..., axis] > upper[axis]
                p_lo, p_hi = lo_b.copy(), hi_b.copy()
                p_lo[..., axis] = np.maximum(lo_b[..., axis], upper[axis])
            out_lo = np.where(ok[..., None], np.minimum(out_lo, p_lo), out_lo)
            out_hi = np.where(ok[..., None], np.maximum(out_hi, p_hi), out_hi)
    out = np.empty(b.shape)
    out[..., 0::2], out[..., 1::2] = out_lo, out_hi
    out[~np.isfinite(out).all(axis=-1)] = np.nan
    return out


def reference_boxes(scene: SimScene, boxes: np.ndarray) -> np.ndarray:
    """What stage 2 is specified to measure of the true boxes ``[E, 6]`` (hands first): the hands' whole boxes
    (their clouds are not cropped), and of every object the part outside the table crop box (pipeline.md: the
    object clouds lose the points inside it, e.g. the bottom 10 mm of anything standing on the table)."""
    crop = TableCrop.from_cam_norm(scene.cam_entry)
    out = np.array(boxes, dtype=np.float64, copy=True)
    hands = np.isin(scene.traj.class_ids, [vocab.OBJECT_ID[h] for h in HANDS])
    out[~hands] = outside_box(out[~hands], crop.lower, crop.upper)
    return out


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
    ious_solid: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    alone: dict[str, list[bool]] = field(default_factory=lambda: defaultdict(list))
    rel_total: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    rel_agree: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    set_total: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    set_agree: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    rel_all: list[int] = field(default_factory=lambda: [0, 0, 0, 0])  # agree, total, set agree, set total
    recordings: int = 0
    frames: int = 0


def match(true: np.ndarray, true_cls: np.ndarray, boxes: np.ndarray, cls: np.ndarray) -> np.ndarray:
    """For each true box ``[E, 6]``, the index of its observed box (same class, one to one, maximal IoU), or -1."""
    out = np.full(len(true), -1, dtype=np.int64)
    for c in np.unique(true_cls):
        es = np.flatnonzero(true_cls == c)
        ks = np.flatnonzero(cls == c)
        if len(ks) == 0:
            continue
        m = iou_3d(true[es][:, None], boxes[ks][None])
        rows, cols = linear_sum_assignment(-m)
        for r, k in zip(rows, cols):
            if m[r, k] > 0:
                out[es[r]] = ks[k]
    return out


def compare(
    scene: SimScene,
    frames: Sequence[int],
    rec: Recording,
    tally: Tally,
    visible: Sequence[np.ndarray] | None = None,
    min_visible_px: int = RenderParams().min_visible_px,
) -> None:
    """Match ``rec`` (extracted from the clip ``frames`` of ``scene``) to the reference boxes and add to ``tally``.

    ``visible[n]`` holds the unoccluded pixels of each entity in the clip's frame ``n`` (:func:`run_check` counts
    them while rendering); an entity counts as in view when it has at least ``min_visible_px`` (the stand-in
    detector's rule: what the camera cannot see is nobody's to find). Without ``visible``, every entity whose box
    projects into the image counts.
    """
    from .render import Renderer

    renderer = Renderer(scene)
    lag = scene.past_lag()
    t0 = frames[0]
    nrel = vocab.NUM_RELATIONS
    tally.recordings += 1
    # Besides the entities, what a cluster can merge with: the torso, and for hands (uncropped cloud) the table.
    solids = np.stack([scene.body.torso, table_box(scene)])
    is_hand = np.isin(scene.traj.class_ids, [vocab.OBJECT_ID[h] for h in HANDS])
    for n, t in enumerate(frames):
        tally.frames += 1
        true = scene.true_boxes(t)
        ref = reference_boxes(scene, true)
        true_past = scene.true_boxes(max(t0, t - lag))
        in_view = [
            e
            for e in range(len(true))
            if renderer.box_2d(true[e]) is not None and (visible is None or visible[n][e] >= min_visible_px)
        ]
        gaps = box_gaps(np.concatenate([true, solids]))[: len(true)]
        gaps[~is_hand, -1] = np.inf  # the table is cropped out of object clouds
        alone = gaps.min(axis=1) > CLUSTER_TOLERANCE_MM
        s = rec.frame_slice(n)
        ext_cls, ext_box, ext_past = rec.class_ids[s], rec.boxes[s], rec.past_boxes[s]
        view = np.array(in_view, dtype=np.int64)
        found_k = match(ref[view], scene.traj.class_ids[view], ext_box, ext_cls) if len(view) else view
        pairs = [(int(e), int(k)) for e, k in zip(view, found_k) if k >= 0]
        pairs.sort(key=lambda ek: (int(scene.traj.class_ids[ek[0]]), ek[0]))  # class by class: kit relations are
        # order-dependent (pipeline.md: rules run over i < j), so the pairs keep the order the check always used
        matched = dict(pairs)
        for e in in_view:
            lab = class_label(scene, e)
            found = e in matched
            tally.ious[lab].append(float(iou_3d(ref[e], ext_box[matched[e]])) if found else 0.0)
            tally.ious_solid[lab].append(float(iou_3d(true[e], ext_box[matched[e]])) if found else 0.0)
            tally.alone[lab].append(bool(alone[e]))
        if len(pairs) < 2:
            continue
        es = [e for e, _ in pairs]
        ks = [k for _, k in pairs]
        bt = compute_relation_bits(true[es][None], true_past[es][None], mode="kit")[0]
        bx = compute_relation_bits(ext_box[ks][None], ext_past[ks][None], mode="kit")[0]
        bits = np.array(vocab.EDGE_BIT[:nrel], dtype=np.uint16)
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
    """Render, extract and compare ``keys`` (clips of ``frames`` frames); returns :func:`summarise`'s dict.

    The frames go to a temporary folder without their RGB stream (stages 2–3 do not read it), or to ``root`` with
    it (kept, for ``bimanual-bench show``).
    """
    tally = Tally()
    with tempfile.TemporaryDirectory(prefix="render-check-") as tmp:
        base = root or tmp
        for key in keys:
            scene = sim_scene(key, seed=seed, params=params)
            span = clip(scene, frames)
            visible: list[np.ndarray] = []
            E = len(scene.class_names)

            def count(t: int, frame: Frame, visible: list = visible, E: int = E) -> None:
                visible.append(np.bincount(frame.ids[frame.ids >= 0], minlength=E))

            path = render_recording(
                base, key, seed=seed, frames=span, params=params, scene=scene, on_frame=count, rgb=root is not None
            )
            rec = extract_recording(path, progress=progress, with_labels=False)
            compare(scene, list(span), rec, tally, visible, (params or RenderParams()).min_visible_px)
    return summarise(tally)


def _median(values: Sequence[float]) -> float:
    return float(np.median(values)) if len(values) else float("nan")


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
            "iou_solid": float(np.median(tally.ious_solid[lab])),
            "alone": float(np.mean(tally.alone[lab])),
            "iou_alone": _median([x for x, a in zip(v, tally.alone[lab]) if a]),
            "iou_contact": _median([x for x, a in zip(v, tally.alone[lab]) if not a]),
            "rel_agree": tally.rel_agree[lab] / tally.rel_total[lab] if tally.rel_total[lab] else float("nan"),
            "rel_agree_set": tally.set_agree[lab] / tally.set_total[lab] if tally.set_total[lab] else float("nan"),
        }
    gated = [x for lab, vals in tally.ious.items() for x in vals if lab not in HANDS and lab not in THIN_OBJECTS]
    gated_labels = [lab for lab in tally.ious if lab not in HANDS and lab not in THIN_OBJECTS]
    solid = [x for lab in gated_labels for x in tally.ious_solid[lab]]
    split = [(x, a) for lab in gated_labels for x, a in zip(tally.ious[lab], tally.alone[lab])]
    a, n, sa, sn = tally.rel_all
    out = {
        "recordings": tally.recordings,
        "frames": tally.frames,
        "classes": rows,
        "iou_gated": float(np.median(gated)) if gated else float("nan"),
        "iou_gated_solid": _median(solid),
        "iou_gated_alone": _median([x for x, a in split if a]),
        "iou_gated_contact": _median([x for x, a in split if not a]),
        "alone_share": float(np.mean([a for _, a in split])) if split else float("nan"),
        "relation_agreement": a / n if n else float("nan"),
        "relation_agreement_set": sa / sn if sn else float("nan"),
    }
    # the gate is on objects alone (see the module docstring); iou_gated, over all of them, is reported only
    out["passed"] = bool(out["iou_gated_alone"] >= IOU_GATE and out["relation_agreement"] >= RELATION_GATE)
    return out


def format_report(report: dict) -> str:
    """The per-class table and the gate lines of a :func:`summarise` dict."""
    from tabulate import tabulate

    def pct(x: float) -> str:
        return "-" if np.isnan(x) else f"{100 * x:.1f}"

    def f3(x: float) -> str:
        return "-" if np.isnan(x) else f"{x:.3f}"

    body = [
        [lab, r["n"], f3(r["iou"]), f3(r["iou_matched"]), pct(r["found"]), f3(r["iou_solid"]), pct(r["alone"]),
         f3(r["iou_alone"]), f3(r["iou_contact"]), pct(r["rel_agree"]), pct(r["rel_agree_set"]),
         "thin" if lab in THIN_OBJECTS else ("hand" if lab in HANDS else "")]
        for lab, r in report["classes"].items()
    ]  # fmt: skip
    headers = ["class", "frames", "IoU", "IoU matched", "found %", "IoU solid", "alone %", "IoU alone",
               "IoU contact", "rel agree %", "rel agree (set) %", "note"]  # fmt: skip
    lines = [
        f"{report['recordings']} rendered recordings, {report['frames']} frames",
        tabulate(body, headers=headers, disable_numparse=True, stralign="right"),
        "",
        f"median IoU, objects but thin ones and hands with nothing within {CLUSTER_TOLERANCE_MM:g} mm "
        f"({pct(report['alone_share'])} % of the frames; misses count 0): {f3(report['iou_gated_alone'])} "
        f"(gate >= {IOU_GATE})",
        f"  all of those objects: {f3(report['iou_gated'])} (reported, not gated: touching solids are one cluster); "
        f"within {CLUSTER_TOLERANCE_MM:g} mm of another solid: {f3(report['iou_gated_contact'])}; "
        f"against the whole solids: {f3(report['iou_gated_solid'])}",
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
