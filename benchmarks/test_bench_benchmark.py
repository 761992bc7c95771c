"""Issue 4's targets, each measured beside a straightforward way and reported as a ratio in ``extra_info``.

- (a) loading ``bimacs-sim-v1`` from a warm cache (target ≤ 2 s) vs. reading the same recordings from a KIT tree
  with the JSON reader (a few recordings, extrapolated per frame to the whole dataset);
- (b) environment steps/s, raw (target ≥ 20 000) and with ``window=10`` (≥ 5 000), vs. building every
  observation from scratch with ``scene_graph(recording, t)``;
- (c) scoring every frame of ``bimacs-sim-v1`` with ``scoring.score`` (≤ 1 s) vs. scikit-learn's
  ``precision_recall_fscore_support`` on the same frames (the framewise figures), its segmental table checked
  against (and timed beside) a sequence-by-sequence loop of the one-sequence functions.

Run: ``python -m pytest benchmarks/test_bench_benchmark.py --benchmark-enable``. That builds the full
``bimacs-sim-v1`` once (in ``$BIMANUAL_BENCH_CACHE`` when set, else a temporary folder) and asserts the targets.
Figures are the best of the rounds (the median beside them) in wall-clock and CPU time; the targets are asserted
on the best CPU time, which other processes on a shared machine disturb far less than the wall clock.
Without ``--benchmark-enable`` (the repository's default) every benchmark runs once, as a test of the fast path
against the straightforward one, on a small synthetic dataset, and asserts no timing.
"""

from __future__ import annotations

import dataclasses
import os
import statistics
import time

import numpy as np
import pytest
from bench_inputs import synthetic_recording
from gymnasium import spaces

from bimanual_bench import cache, kit, registry, sim, vocab
from bimanual_bench.data import load_dataset
from bimanual_bench.env import BimanualActionsEnv
from bimanual_bench.graphs import scene_graph
from bimanual_bench.scoring import score, segment_counts, segments

DATASET = "bimacs-sim-v1"
TARGET_LOAD_S = 2.0
TARGET_STEPS_RAW = 20_000
TARGET_STEPS_WINDOW = 5_000
TARGET_SCORE_S = 1.0


def _full(config) -> bool:
    """True when pytest-benchmark measures (``--benchmark-enable``), False when it only runs each benchmark once."""
    return not (config.getoption("benchmark_disable") and not config.getoption("benchmark_enable"))


class Timer:
    """Wraps a function and records the wall and CPU time of every call (whether pytest-benchmark is on or off).

    On a shared machine wall-clock time also measures the other processes; the process's CPU time measures only
    the work done, so the targets are asserted on the fastest call's CPU time and both figures are reported.
    """

    def __init__(self, func):
        self.func, self.times, self.cpu_times = func, [], []

    def __call__(self, *args, **kwargs):
        c0, t0 = time.process_time(), time.perf_counter()
        out = self.func(*args, **kwargs)
        self.times.append(time.perf_counter() - t0)
        self.cpu_times.append(time.process_time() - c0)
        return out

    @property
    def median(self) -> float:
        return statistics.median(self.times)

    @property
    def best(self) -> float:
        """The fastest call's wall time: the figure least disturbed by other processes (as ``timeit`` advises)."""
        return min(self.times)

    @property
    def best_cpu(self) -> float:
        return min(self.cpu_times)


def _synthetic(frames: int, takes: tuple[int, ...], tasks: tuple[str, ...]) -> list:
    """Synthetic recordings (7 objects per frame) for every subject, task and take given."""
    out = []
    for s in range(1, 7):
        for task in tasks:
            for take in takes:
                rec = synthetic_recording(frames, seed=len(out))
                labels = rec.labels.copy()
                labels[:, -1] = labels[:, -2]  # writable as KIT key frames
                key = f"subject_{s}/{task}/take_{take}"
                out.append(dataclasses.replace(rec, key=key, labels=labels, metadata=kit.default_metadata(frames, 30)))
    return out


@pytest.fixture(scope="session")
def full(request) -> bool:
    return _full(request.config)


@pytest.fixture(autouse=True)
def _load_average(benchmark):
    """Record the machine's 1-minute load average beside each figure (wall-clock times suffer on a busy machine)."""
    yield
    benchmark.extra_info["load_avg_1min"] = round(os.getloadavg()[0], 2)


@pytest.fixture(scope="module")
def dataset(full, tmp_path_factory):
    """``bimacs-sim-v1`` with a warm cache: the simulator's for full runs, a small synthetic stand-in by default.

    Full runs use ``$BIMANUAL_BENCH_CACHE`` when set (so a second run finds it warm), else a temporary folder; a
    simulator that is not importable is replaced by synthetic recordings of the same size (540, about 221k frames).
    Module-scoped: its patches (the cache folder, the stand-in generator, the registry's pins dropped) end with this
    module, so a test module run after it in the same process (pytest-xdist) sees the real registry and cache.
    """
    with pytest.MonkeyPatch.context() as mp:
        if not (full and os.environ.get(cache.CACHE_ENV)):
            mp.setenv(cache.CACHE_ENV, str(tmp_path_factory.mktemp("bench-cache")))
        source = "simulator"
        if not full or not hasattr(sim, "GENERATOR_VERSION"):
            recordings = (
                _synthetic(409, tuple(range(10)), vocab.TASKS)
                if full
                else _synthetic(150, (0, 7), ("task_1_k_cooking", "task_8_w_hammering"))
            )
            mp.setattr(sim, "generate_dataset", lambda name, **kw: list(recordings))
            mp.setattr(sim, "GENERATOR_VERSION", "bench-synthetic", raising=False)
            for i in registry.SIM_DATASETS:  # synthetic recordings do not hash to the registry's pins
                mp.setitem(registry.SPECS, i, dataclasses.replace(registry.SPECS[i], content_hash=None))
            source = "synthetic"
        ds = load_dataset(DATASET, progress=False)  # generated and cached unless the cache already holds it
        yield ds, cache.cache_dir() / f"{DATASET}.npz", source  # the patches hold while this module uses it


# --- (a) loading from a warm cache vs. the JSON reader ---------------------------------------------------------------


def test_bench_load_warm_cache(benchmark, dataset, full, tmp_path):
    ds, path, source = dataset
    assert path.is_file()
    timed = Timer(load_dataset)
    loaded = benchmark.pedantic(timed, args=(DATASET,), kwargs={"progress": False}, rounds=5 if full else 1)
    assert loaded.content_hash == ds.content_hash and len(loaded) == len(ds)
    assert loaded.source == str(path)  # read from the cache, not rebuilt

    # the straightforward way: the same recordings as KIT JSON, parsed by the reader
    sample = [ds.recordings[i] for i in np.linspace(0, len(ds) - 1, 4 if full else 2).astype(int)]
    root = tmp_path / "kit"
    for rec in sample:
        kit.write_recording(root, rec)
    t0 = time.perf_counter()
    parsed = kit.read_dataset(root, progress=False)
    json_s = time.perf_counter() - t0
    by_key = {r.key: r for r in sample}
    assert all(
        dataclasses.replace(r, label_keyframes=by_key[r.key].label_keyframes).equals(by_key[r.key]) for r in parsed
    )
    frames = int(ds.num_frames.sum())
    per_frame = json_s / sum(r.num_frames for r in sample)
    cache_s = timed.best
    cpu_s = timed.best_cpu
    benchmark.extra_info.update(
        data=source,
        recordings=len(ds),
        frames=frames,
        nodes=int(sum(len(r.class_ids) for r in ds)),
        cache_file_mb=round(path.stat().st_size / 2**20, 1),
        cache_load_s=round(cache_s, 3),
        cache_load_median_s=round(timed.median, 3),
        cache_load_cpu_s=round(cpu_s, 3),
        json_read_ms_per_frame=round(per_frame * 1000, 4),
        json_read_extrapolated_s=round(per_frame * frames, 1),
        ratio_json_over_cache=round(per_frame * frames / cache_s, 1),
        target_s=TARGET_LOAD_S,
    )
    if full:
        assert cpu_s <= TARGET_LOAD_S, f"warm-cache load took {cpu_s:.2f} s of CPU (target {TARGET_LOAD_S} s)"


# --- (b) environment steps/s vs. observations built from scratch -----------------------------------------------------


def _run_steps(env, n: int) -> int:
    action = np.zeros((2, 14), np.float32)
    action[:, 0] = 1.0
    steps = 0
    while steps < n:
        env.reset()
        terminated = False
        while not terminated and steps < n:
            _, _, terminated, _, _ = env.step(action)
            steps += 1
    return steps


def _scratch_steps(ds, keys, window: int, n: int) -> list:
    """The straightforward environment: every observation rebuilt with ``scene_graph(recording, t)``."""
    out, steps = [], 0
    for key in keys:
        rec = ds[key]
        for t in range(rec.num_frames):
            g = scene_graph(rec, t, window=window)
            links = np.stack([g.senders, g.receivers], axis=1)
            out.append(spaces.GraphInstance(g.node_features(), g.edge_features(), links))
            steps += 1
            if steps == n:
                return out
    return out


@pytest.mark.parametrize("window", [1, 10], ids=["raw", "window10"])
def test_bench_env_steps(benchmark, dataset, full, window):
    ds = dataset[0]

    def make():
        return BimanualActionsEnv(ds, fold=1, split="train", window=window)

    n = (40_000 if window == 1 else 20_000) if full else 1_000
    timed = Timer(lambda: _run_steps(make(), n))
    assert benchmark.pedantic(timed, rounds=3 if full else 1) == n
    steps_per_s = n / timed.best
    cpu_steps_per_s = n / timed.best_cpu

    env = make()
    keys = env.unwrapped.keys
    n_scratch = 300 if full else 30
    t0 = time.perf_counter()
    scratch = _scratch_steps(ds, keys, window, n_scratch)
    scratch_per_s = len(scratch) / (time.perf_counter() - t0)
    # the same observations both ways
    obs, _ = env.reset(options={"recording": keys[0]})
    for expected in scratch[:20]:
        assert np.array_equal(obs.nodes, expected.nodes) and np.array_equal(obs.edges, expected.edges)
        assert np.array_equal(obs.edge_links, expected.edge_links)
        obs, _, _, _, _ = env.step(np.zeros((2, 14), np.float32))

    target = TARGET_STEPS_RAW if window == 1 else TARGET_STEPS_WINDOW
    benchmark.extra_info.update(
        split="train",
        window=window,
        steps=n,
        steps_per_s=round(steps_per_s),
        steps_per_s_median=round(n / timed.median),
        cpu_steps_per_s=round(cpu_steps_per_s),
        scratch_steps_per_s=round(scratch_per_s, 1),
        ratio_env_over_scratch=round(steps_per_s / scratch_per_s, 1),
        target_steps_per_s=target,
    )
    if full:
        assert cpu_steps_per_s >= target, f"{cpu_steps_per_s:.0f} steps per CPU second (target {target})"


# --- (c) the official scorer vs. scikit-learn ------------------------------------------------------------------------


def _predictions(ds, seed: int = 0) -> dict:
    """Noisy scores for every frame: the label's score is raised, so top-1 is right about 80 % of the time."""
    rng = np.random.default_rng(seed)
    out = {}
    for rec in ds:
        labels = np.clip(rec.labels.T, 0, None)
        scores = rng.random((rec.num_frames, 2, 14)).astype(np.float32) * 1.2
        scores[np.arange(rec.num_frames)[:, None], np.arange(2)[None, :], labels] += 1.0
        out[rec.key] = scores
    return out


def _sklearn_framewise(ds, predictions, folds=(1, 2, 3, 4, 5, 6)):
    """The framewise part of the report with scikit-learn: per class and averages, top-1 and top-3, per fold."""
    from sklearn.metrics import precision_recall_fscore_support

    labels = list(range(14))
    out = {}
    for name, keys in [("pooled", [k for f in folds for k in ds.fold(f).test])] + [
        (f, list(ds.fold(f).test)) for f in folds
    ]:
        y_true = np.concatenate([ds[k].labels.T.reshape(-1) for k in keys]).astype(np.int64)
        y_score = np.concatenate([predictions[k].reshape(-1, 14) for k in keys])
        keep = y_true >= 0
        y_true, y_score = y_true[keep], y_score[keep]
        ranked = np.argsort(-y_score, axis=1, kind="stable")  # ties: lower action id first
        top1 = ranked[:, 0]
        own = y_score[np.arange(len(y_true)), y_true]
        fourth = -np.sort(-y_score, axis=1)[:, 3]  # top-3 credit only above the 4th score: no credit for a tie
        top3 = np.where((top1 == y_true) | (own > fourth), y_true, top1)
        for k, pred in (("top1", top1), ("top3", top3)):
            averages = ("macro",) if name != "pooled" else (None, "micro", "macro", "weighted")
            out[name, k] = {
                a: precision_recall_fscore_support(y_true, pred, labels=labels, average=a, zero_division=0)
                for a in averages
            }
    return out


def _segmental_loop(ds, predictions, folds=(1, 2, 3, 4, 5, 6)) -> dict:
    """The segmental table the straightforward way: sequence by sequence, with the one-sequence functions."""
    from bimanual_bench.scoring.segmental import _f1, _levenshtein

    counts = {(c, k): [] for c in ("per-sequence", "pooled") for k in (0.10, 0.25, 0.50)}
    edits = {"per-sequence": [], "pooled": []}
    for key in [k for f in folds for k in ds.fold(f).test]:
        labels = ds[key].labels
        pred = predictions[key].argmax(axis=2).T
        for hand in range(2):
            keep = labels[hand] >= 0
            t, p = labels[hand][keep], pred[hand][keep]
            for convention, background in (("per-sequence", None), ("pooled", 0)):
                for k in (0.10, 0.25, 0.50):
                    counts[convention, k].append(segment_counts(t, p, k, background=background))
                a, b = segments(p, background=background)[0], segments(t, background=background)[0]
                longest = max(len(a), len(b))
                edits[convention].append(1.0 - _levenshtein(a, b) / longest if longest else 1.0)
    out = {}
    for convention in ("per-sequence", "pooled"):
        row = {}
        for k in (0.10, 0.25, 0.50):
            c = counts[convention, k]
            row[f"f1@{round(k * 100)}"] = (
                float(np.mean([_f1(*x) for x in c])) if convention == "per-sequence" else _f1(*np.sum(c, axis=0))
            )
        row["edit"] = float(np.mean(edits[convention]))
        out[convention] = row
    return out


def test_bench_score_every_frame(benchmark, dataset, full):
    ds = dataset[0]
    predictions = _predictions(ds)
    timed = Timer(score)
    report = benchmark.pedantic(timed, args=(predictions, ds), rounds=3 if full else 1)
    score_s = timed.best
    cpu_s = timed.best_cpu

    t0 = time.perf_counter()
    reference = _sklearn_framewise(ds, predictions)
    sklearn_s = time.perf_counter() - t0
    # the same figures both ways
    for k, ours in (("top1", report.top1), ("top3", report.top3)):
        p, r, f, support = reference["pooled", k][None]
        assert np.allclose([ours["per_class"][a]["f1"] for a in ours["per_class"]], f, atol=1e-12)
        assert [ours["per_class"][a]["support"] for a in ours["per_class"]] == support.tolist()
        for avg in ("micro", "macro", "weighted"):
            assert np.allclose([ours[avg][m] for m in ("precision", "recall", "f1")], reference["pooled", k][avg][:3])
    for fold, v in report.per_fold.items():
        assert v["top1_macro_f1"] == pytest.approx(reference[fold, "top1"]["macro"][2], abs=1e-12)
        assert v["top3_macro_f1"] == pytest.approx(reference[fold, "top3"]["macro"][2], abs=1e-12)
    assert 0.5 < report.top1["macro"]["f1"] < 1.0
    t0 = time.perf_counter()
    segmental = _segmental_loop(ds, predictions)
    loop_s = time.perf_counter() - t0
    assert segmental == report.segmental  # the batched segmental metrics are exact, not approximations

    frames = int(ds.num_frames.sum())
    benchmark.extra_info.update(
        frames=frames,
        hand_frames_scored=report.top1["frames"],
        score_s=round(score_s, 3),
        score_median_s=round(timed.median, 3),
        score_cpu_s=round(cpu_s, 3),
        sklearn_framewise_s=round(sklearn_s, 3),
        ratio_sklearn_over_score=round(sklearn_s / score_s, 2),
        segmental_loop_s=round(loop_s, 3),
        target_s=TARGET_SCORE_S,
    )
    if full:
        assert cpu_s <= TARGET_SCORE_S, f"scoring took {cpu_s:.2f} s of CPU (target {TARGET_SCORE_S} s)"
