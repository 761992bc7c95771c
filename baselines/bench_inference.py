"""``bimanual-bench-baselines bench-inference``: the graph network's online-inference figures, re-measurable anywhere.

One call scores both hands of one frame (the right hand's windowed scene graph and its mirror image, one batch of two
graphs), exactly as :func:`bimanual_bench.evaluate`'s online runner calls an agent and times it. Three agents score
the same test frames of a fold, interleaved frame by frame so that machine load hits them alike:

- ``fast``: the split-weight pass (:mod:`baselines.graph_network.split_weights`) in float32, the exact path;
- ``reduced``: the same pass in bfloat16 (bfloat16 matrix units where the CPU has them);
- ``straightforward``: the literal model (concatenate, then ``Linear``) with the same weights.

It reports their median and p95 per-frame latency, the ratio straightforward / fast (of the medians), the largest
score difference between fast and straightforward, and the top-1 agreement of the reduced path with float32 on the
fold's test frames (batched prediction of both hands of every frame; edgeless graphs, scored all-zero by both, are
left out). Agreement is only meaningful for a trained model: pass ``--checkpoint`` (a pair folder of ``reproduce``,
e.g. ``runs/paper/models/reference/fold_1``); without it the model is a seeded, untrained one of ``--preset`` and the
agreement is reported with a warning (its latencies are valid: they do not depend on the weights).

On a CPU without bfloat16 matrix units (no ``avx512_bf16``/``amx_bf16``: :func:`bfloat16_native`) bfloat16 is
emulated and far slower than float32 (the paper preset's agreement pass alone took more than 15 minutes on a 2-core
AMD EPYC), so the reduced-precision figures are skipped there unless ``--reduced`` asks for them: the table says so,
and ``--json`` gives ``"reduced_ms": null`` (and the other bfloat16 figures null) with ``"bfloat16_native": false``.

The measurement is bounded by ``--max-seconds`` (default :data:`DEFAULT_MAX_SECONDS`; loading the dataset and the
model is not counted): when the budget runs out, fewer frames are timed (at least :data:`MIN_FRAMES`) and only the
recordings expected to fit enter the agreement (none, and the agreement is null, when not even one does), and the
output says so (``"budget_reached": true``). A progress bar on stderr follows both passes (``--quiet`` hides it).

On a machine whose cores are busy with other work, ``--threads 1`` is faster than two threads (measured on a shared
2-core VM: 29 ms instead of 96 ms per frame for the fast path).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
import warnings

import numpy as np

from bimanual_bench.registry import DEFAULT_DATASET

DEFAULT_FRAMES = 40
DEFAULT_AGREEMENT_FRAMES = 600
DEFAULT_MAX_SECONDS = 120.0
"""The default bound of the measurement (``--max-seconds``): timing and agreement stop early to keep within it."""
MIN_FRAMES = 3
"""Frames timed however small the budget (a median and a p95 need some)."""
AGENTS = ("fast", "reduced", "straightforward")


def bfloat16_native() -> bool:
    """Whether this CPU has bfloat16 matrix units (``avx512_bf16`` or ``amx_bf16``); else bfloat16 is emulated."""
    from .graph_network.split_weights import bfloat16_native as detect

    return detect()


def _deadline_passed(deadline: float | None) -> bool:
    return deadline is not None and time.perf_counter() >= deadline


def online_observations(dataset, fold: int, frames: int, window: int, *, stride: int = 7) -> list:
    """``frames`` observations (with edges) of fold ``fold``'s test recordings, as the evaluation runner's environment
    produces them: every ``stride``-th frame from the first full window on, of recordings spread over the list."""
    from bimanual_bench.env import BimanualActionsEnv

    env = BimanualActionsEnv(dataset, fold=fold, split="test", window=window)
    keys = list(env.unwrapped.keys)
    spread = keys[:: max(1, len(keys) // 8)]
    per_recording = -(-frames // len(spread))
    out: list = []
    zeros = np.zeros((2, 14), np.float32)
    for key in spread + [k for k in keys if k not in spread]:
        if len(out) >= frames:
            break
        obs, _ = env.reset(options={"recording": key})
        n = dataset[key].num_frames
        first, taken = min(window, n) - 1, 0
        for t in range(n):
            if t >= first and (t - first) % stride == 0 and len(obs.edge_links):
                out.append(obs)
                taken += 1
                if taken >= per_recording or len(out) >= frames:
                    break
            if t + 1 < n:
                obs, *_ = env.step(zeros)
    return out


def time_agents(
    agents: dict,
    observations: list,
    *,
    warmup: int = 2,
    deadline: float | None = None,
    min_frames: int = MIN_FRAMES,
    progress: bool = False,
) -> tuple[dict[str, np.ndarray], dict]:
    """Per-frame ``act`` latencies (ms) of every agent on every observation, and their scores.

    The agents take turns on each frame, in an order rotated from frame to frame. Past ``deadline`` (a
    ``time.perf_counter()`` value) no further frame is started once ``min_frames`` are timed, so fewer frames may come
    back than were given.
    """
    from tqdm import tqdm

    names = list(agents)
    for obs in observations[:warmup]:
        for name in names:
            agents[name].act(obs, {})
    times: dict[str, list[float]] = {name: [] for name in names}
    scores: dict[str, list[np.ndarray]] = {name: [] for name in names}
    for i, obs in enumerate(tqdm(observations, desc="timing", unit="frame", disable=not progress, leave=False)):
        if i >= min_frames and _deadline_passed(deadline):
            break
        for name in names[i % len(names) :] + names[: i % len(names)]:
            t0 = time.perf_counter()
            s = agents[name].act(obs, {})
            times[name].append((time.perf_counter() - t0) * 1000.0)
            scores[name].append(s)
    return {k: np.asarray(v) for k, v in times.items()}, {k: np.stack(v) for k, v in scores.items()}


def precision_agreement(
    model,
    dataset,
    fold: int,
    config,
    frames: int,
    precision: str = "bfloat16",
    *,
    deadline: float | None = None,
    seconds_per_frame: float | None = None,
    progress: bool = False,
) -> dict:
    """Top-1 agreement of ``precision`` with float32 over both hands of test frames of ``fold`` (batched).

    ``frames`` > 0 takes whole test recordings, spread over the fold's list, until at least that many frames; 0
    takes every test frame of the fold. Also the batched frames/s of both precisions. With a ``deadline`` (a
    ``time.perf_counter()`` value) a recording is only started when it is expected to end in time, at
    ``seconds_per_frame`` (both precisions; e.g. the online latencies, which batching only beats) or else at the pace
    of the recordings done so far; ``budget_reached`` says whether any was left out (the agreement is NaN when none
    fitted).
    """
    from tqdm import tqdm

    from .graph_network.training import predict

    keys = list(dataset.fold(fold).test)
    if frames > 0:
        spread = keys[:: max(1, len(keys) // 8)]
        chosen, total = [], 0
        for key in spread + [k for k in keys if k not in spread]:
            if total >= frames:
                break
            chosen.append(key)
            total += dataset[key].num_frames
        keys = chosen
    out: dict = {"recordings_requested": len(keys), "budget_reached": False}
    parts: dict[str, list[np.ndarray]] = {"float32": [], precision: []}
    seconds = {"float32": 0.0, precision: 0.0}
    done = 0
    for key in tqdm(keys, desc=f"agreement {precision}", unit="recording", disable=not progress, leave=False):
        if deadline is not None:
            frames_done = sum(len(x) for x in parts["float32"])
            seen_pace = (seconds["float32"] + seconds[precision]) / frames_done if frames_done else 0.0
            pace = max(seen_pace, seconds_per_frame or 0.0)
            if time.perf_counter() + pace * dataset[key].num_frames > deadline:
                out["budget_reached"] = True
                break
        for p in ("float32", precision):
            t0 = time.perf_counter()
            parts[p].extend(predict(model, dataset, [key], config, progress=False, precision=p).values())
            seconds[p] += time.perf_counter() - t0
        done += 1
    out["recordings"] = done
    empty = np.zeros((0, 2, 14), np.float32)
    scores = {p: np.concatenate(v) if v else empty for p, v in parts.items()}
    for p in ("float32", precision):
        out[f"{p}_batched_frames_per_s"] = len(scores[p]) / seconds[p] if seconds[p] else float("nan")
    ref, low = scores["float32"].reshape(-1, 14), scores[precision].reshape(-1, 14)
    scored = ref.sum(axis=1) > 0  # edgeless graphs score all-zero in both
    out["frames"] = len(scores["float32"])
    out["samples"] = int(scored.sum())
    out["agreement"] = float((ref[scored].argmax(1) == low[scored].argmax(1)).mean()) if scored.any() else float("nan")
    out["max_abs_score_diff"] = float(np.abs(ref - low).max()) if len(ref) else 0.0
    return out


def machine() -> str:
    """CPU model, core count and torch version, for reports."""
    import os

    import torch

    cpu = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(line.split(":", 1)[1].strip() for line in fh if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{cpu}, {os.cpu_count()} cores, torch {torch.__version__} ({torch.get_num_threads()} threads)"


def _skip_reason(native: bool, asked: bool) -> str | None:
    """Why the bfloat16 figures are not measured (None: they are)."""
    if native or asked:
        return None
    return (
        "this CPU has no bfloat16 matrix units (no avx512_bf16/amx_bf16): bfloat16 would be emulated, far slower "
        "than float32; pass --reduced to measure it anyway"
    )


def _model(args, dataset):
    """``(model, config, fold, source)``: the checkpoint of ``--checkpoint`` (its fold), else a seeded untrained
    reference of ``--preset`` (default paper)."""
    import torch

    from bimanual_bench.errors import BimanualBenchError

    from .experiment import ExperimentConfig
    from .graph_network import load_checkpoint
    from .graph_network.training import build_model
    from .registry import experiment

    if args.checkpoint:
        model, meta = load_checkpoint(args.checkpoint, dataset=dataset, preset=args.preset)
        config = ExperimentConfig.from_dict(meta["config"])
        fold = meta["fold"] if args.fold is None else args.fold
        if fold != meta["fold"]:
            raise BimanualBenchError(
                f"the checkpoint was trained for fold {meta['fold']}: its test subject is that one"
            )
        source = f"checkpoint {args.checkpoint}"
    else:
        config = experiment("reference", args.preset or "paper")
        torch.manual_seed(args.seed)
        model = build_model(config)
        fold = args.fold or 1
        source = f"untrained (seed {args.seed})"
    if config.model.features != "all":
        raise BimanualBenchError(f"the online agent runs models on all relations, not {config.model.features!r}")
    return model.eval(), config, fold, source


def run(args) -> int:
    """The ``bench-inference`` command."""
    import torch

    import bimanual_bench
    from bimanual_bench.errors import BimanualBenchError

    from .graph_network.agent import GraphNetworkAgent

    max_seconds = getattr(args, "max_seconds", DEFAULT_MAX_SECONDS)
    if not max_seconds > 0:
        raise BimanualBenchError(f"--max-seconds must be positive, got {max_seconds}")
    progress = not getattr(args, "quiet", False)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    dataset = bimanual_bench.load_dataset(args.dataset, root=args.root, progress=False)
    model, config, fold, source = _model(args, dataset)
    native = bfloat16_native()
    skipped = _skip_reason(native, getattr(args, "reduced", False))
    agents = {"fast": GraphNetworkAgent(model, config, precision="float32")}
    if not skipped:
        agents["reduced"] = GraphNetworkAgent(model, config, precision="bfloat16")
    agents["straightforward"] = GraphNetworkAgent(model, config, straightforward=True)
    observations = online_observations(dataset, fold, args.frames, config.model.window)
    if not observations:
        raise BimanualBenchError(f"fold {fold}: no test frame with edges to time")
    start = time.perf_counter()
    deadline = start + max_seconds
    # the timing pass gets half the budget when the agreement pass follows, all of it otherwise
    timing_deadline = start + (max_seconds if skipped else max_seconds / 2)
    times, scores = time_agents(agents, observations, deadline=timing_deadline, progress=progress)
    timed = len(times["fast"])
    med = {k: float(np.median(v)) for k, v in times.items()}
    p95 = {k: float(np.percentile(v, 95)) for k, v in times.items()}
    agree = None
    if not skipped:
        agree = precision_agreement(
            model,
            dataset,
            fold,
            config,
            args.agreement_frames,
            deadline=deadline,
            seconds_per_frame=(med["fast"] + med["reduced"]) / 1000.0,
            progress=progress,
        )
        if not agree["recordings"]:
            agree["agreement"] = None  # JSON null (NaN is not JSON)
    result = _result(med, p95, scores, agree, observations, timed, config, dataset, fold, source, native, skipped,
                     max_seconds, start, trained=bool(args.checkpoint))  # fmt: skip
    if not args.checkpoint and agree and agree["agreement"] is not None:
        warnings.warn(
            "agreement measured on an untrained model says little about a trained one: pass --checkpoint DIR",
            stacklevel=1,
        )
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        print()
        return 0
    _print_result(result, med, p95, trained=bool(args.checkpoint))
    return 0


def _result(med, p95, scores, agree, observations, timed, config, dataset, fold, source, native, skipped, max_seconds,
            start, *, trained: bool) -> dict:  # fmt: skip
    """The figures of one measurement (``--json``'s document)."""
    budget_reached = timed < len(observations) or bool(agree and agree["budget_reached"])
    m = config.model
    result = {
        "fast_ms": med["fast"],
        "reduced_ms": med.get("reduced"),
        "straightforward_ms": med["straightforward"],
        "ratio": med["straightforward"] / med["fast"],
        "reduced_ratio": med["straightforward"] / med["reduced"] if "reduced" in med else None,
        "agreement": agree["agreement"] if agree else None,
        "trained": trained,
        "fast_p95_ms": p95["fast"],
        "reduced_p95_ms": p95.get("reduced"),
        "straightforward_p95_ms": p95["straightforward"],
        "max_abs_score_diff": float(np.abs(scores["fast"] - scores["straightforward"]).max()),
        "frames": timed,
        "frames_requested": len(observations),
        "edges_per_frame": float(np.mean([len(o.edge_links) for o in observations[:timed]])),
        "nodes_per_frame": float(np.mean([len(o.nodes) for o in observations[:timed]])),
        "agreement_detail": agree,
        "bfloat16_native": native,
        "reduced_skipped": skipped,
        "max_seconds": max_seconds,
        "budget_reached": budget_reached,
        "seconds": time.perf_counter() - start,
        "model": {
            "source": source,
            "preset": config.preset,
            "latent_size": m.latent_size,
            "num_steps": m.num_steps,
            "num_layers": m.num_layers,
            "window": m.window,
        },
        "dataset": dataset.id,
        "fold": fold,
        "machine": machine(),
    }
    return result


def _print_result(result: dict, med: dict, p95: dict, *, trained: bool) -> None:
    """The text report of :func:`run` (``--json`` prints ``result`` itself)."""
    m, agree, skipped = result["model"], result["agreement_detail"], result["reduced_skipped"]
    print(
        f"bench-inference: {m['source']}, preset {m['preset']} ({m['num_layers']} x {m['latent_size']}, "
        f"{m['num_steps']} steps, window {m['window']})"
    )
    print(
        f"{result['dataset']} fold {result['fold']} test: {result['frames']} frames, both hands per call "
        f"(~{result['nodes_per_frame']:.0f} nodes, {result['edges_per_frame']:.0f} edges per window graph)"
    )
    print(f"machine: {result['machine']}; bfloat16 matrix units: {'yes' if result['bfloat16_native'] else 'no'}\n")
    print(f"  {'path':34s} {'median ms':>10s} {'p95 ms':>10s}")
    for name, label in zip(AGENTS, ("fast (float32, exact)", "reduced (bfloat16)", "straightforward (float32)")):
        if name in med:
            print(f"  {label:34s} {med[name]:10.2f} {p95[name]:10.2f}")
        else:
            print(f"  {label:34s} {'skipped':>10s}")
    reduced_ratio = f" (bfloat16: {result['reduced_ratio']:.2f}x)" if "reduced" in med else ""
    print(
        f"\n  ratio straightforward / fast: {result['ratio']:.2f}x{reduced_ratio}; "
        f"max |score difference| fast vs straightforward {result['max_abs_score_diff']:.1e}"
    )
    if skipped:
        print(f"  bfloat16 figures skipped: {skipped}")
    elif agree["agreement"] is None:
        print("  top-1 agreement bfloat16 vs float32: not measured, no test recording fitted in the budget")
    else:
        print(
            f"  top-1 agreement bfloat16 vs float32: {100 * agree['agreement']:.2f} % of {agree['samples']} samples "
            f"({agree['frames']} frames of {agree['recordings']} test recordings)"
            + ("" if trained else " [untrained model]")
        )
        print(
            f"  batched frames/s: float32 {agree['float32_batched_frames_per_s']:.0f}, "
            f"bfloat16 {agree['bfloat16_batched_frames_per_s']:.0f}"
        )
    if result["budget_reached"]:
        parts = [f"{result['frames']} of {result['frames_requested']} frames timed"]
        if agree:
            parts.append(f"{agree['recordings']} of {agree['recordings_requested']} agreement recordings")
        budget = f"--max-seconds {result['max_seconds']:g}"
        print(f"  budget of {budget} reached: {', '.join(parts)} (raise it to measure more)")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``bench-inference`` subcommand to a ``bimanual-bench-baselines`` parser."""
    p = subparsers.add_parser(
        "bench-inference",
        help="time online inference (fast, bfloat16 where native, straightforward) and the bfloat16 agreement",
        description=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--preset", default=None, help="model size without --checkpoint (default: paper); with it, a check")
    p.add_argument("--checkpoint", default=None, help="a reproduce pair folder (weights.pt + checkpoint.json)")
    p.add_argument("--dataset", default=DEFAULT_DATASET, help="dataset id (default: %(default)s)")
    p.add_argument("--root", default=None, help="KIT folder (only for the real dataset)")
    p.add_argument("--fold", type=int, default=None, help="test subject's fold (default: the checkpoint's, or 1)")
    p.add_argument("--frames", type=int, default=DEFAULT_FRAMES, help=f"frames timed (default {DEFAULT_FRAMES})")
    p.add_argument(
        "--agreement-frames",
        type=int,
        default=DEFAULT_AGREEMENT_FRAMES,
        help=f"test frames for the agreement, whole recordings (default {DEFAULT_AGREEMENT_FRAMES}; 0: the whole fold)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the untrained model (without --checkpoint)")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)")
    p.add_argument(
        "--reduced",
        action="store_true",
        help="measure the bfloat16 figures even on a CPU without bfloat16 matrix units (emulated there: slow)",
    )
    p.add_argument(
        "--max-seconds",
        type=float,
        default=DEFAULT_MAX_SECONDS,
        help=f"bound of the measurement, loading not counted (default {DEFAULT_MAX_SECONDS:g}): fewer frames and "
        "recordings are measured when it runs out, and the output says so",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.set_defaults(func=run)
    return p
