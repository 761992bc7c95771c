"""The split-weight pass (baselines.graph_network.split_weights): equal to the literal model, in training and inference.

Random graph batches of several sizes, with edgeless graphs inside a batch and batches without any edge; gradients
and Adam loss curves; the bfloat16 path; the cache of inference weights; the online agent and bench-inference.
"""

from __future__ import annotations

import argparse
import json
import re
import warnings

import numpy as np
import pytest
import torch
from builders import REPO

from baselines import bench_inference
from baselines.graph_network import EncodeProcessDecode, GraphInputs, training_loss
from baselines.graph_network.agent import GraphNetworkAgent
from baselines.graph_network.model import adam_losses
from baselines.graph_network.split_weights import resolve_precision
from baselines.graph_network.training import build_model
from baselines.registry import experiment


class _Batch:
    """Duck-types what :meth:`GraphInputs.from_batch` reads of a ``GraphBatch``: random graphs of given sizes."""

    def __init__(self, rng: np.random.Generator, sizes: list[tuple[int, int]], centroids: bool = False) -> None:
        self.feature_mode = "centroids" if centroids else "all"
        self.n_node = np.array([n for n, _ in sizes])
        self.n_edge = np.array([e for _, e in sizes])
        self.node_class = rng.integers(0, 16, self.n_node.sum())
        senders, receivers, offset = [], [], 0
        for n, e in sizes:
            senders.append(rng.integers(0, n, e) + offset)
            receivers.append(rng.integers(0, n, e) + offset)
            offset += n
        self.senders, self.receivers = np.concatenate(senders), np.concatenate(receivers)
        self.edge_bits = rng.integers(1, 1 << 16, self.n_edge.sum())
        onehot = np.eye(16, dtype=np.float32)[self.node_class]
        self._features = np.concatenate([onehot, rng.normal(size=(len(onehot), 3)).astype(np.float32)], 1)

    def node_features(self) -> np.ndarray:
        return self._features


SIZES = {
    "one graph": [(7, 30)],
    "window-like": [(70, 420), (70, 400)],
    "many small": [(3, 4), (1, 0), (5, 12), (2, 1), (9, 40)],
    "edgeless graph inside": [(6, 20), (4, 0), (8, 25)],
    "no edge at all": [(3, 0), (5, 0)],
}


def _model(node_size: int, latent: int, steps: int, seed: int = 0, dtype=torch.float32) -> EncodeProcessDecode:
    torch.manual_seed(seed)
    model = EncodeProcessDecode(node_size, latent_size=latent, num_steps=steps)
    with torch.no_grad():  # non-zero LayerNorm shifts and biases, so that every weight block matters
        for p in model.parameters():
            if p.ndim == 1:
                p.add_(0.1 * torch.randn_like(p))
    return model.to(dtype)


@pytest.mark.parametrize("sizes", list(SIZES.values()), ids=list(SIZES))
@pytest.mark.parametrize("centroids", [False, True], ids=["symbolic", "centroids"])
@pytest.mark.parametrize("steps", [1, 4])
def test_fast_equals_straightforward_float32(sizes, centroids, steps):
    g = GraphInputs.from_batch(_Batch(np.random.default_rng(len(sizes)), sizes, centroids))
    model = _model(19 if centroids else 16, 32, steps).eval()
    slow = model(g, naive=True)
    with torch.no_grad():
        inference = model(g)
    training = model(g)  # the autograd path: split weights built afresh
    assert inference.shape == slow.shape == (steps, len(sizes), 14)
    assert float(slow.detach().abs().max()) > 0.1  # a real comparison, not of zeros
    torch.testing.assert_close(inference, slow, rtol=0, atol=1e-4)
    torch.testing.assert_close(training, slow, rtol=0, atol=1e-4)
    with torch.no_grad():
        torch.testing.assert_close(model(g, steps_out="last")[0], slow[-1], rtol=0, atol=1e-4)


def test_paper_size_window_graphs_equal_within_1e4():
    g = GraphInputs.from_batch(_Batch(np.random.default_rng(3), SIZES["window-like"]))
    model = _model(16, 256, 10).eval()
    with torch.no_grad():
        slow = model(g, naive=True)[-1]
        fast = model(g, steps_out="last")[-1]
    assert float((fast - slow).abs().max()) < 1e-4


@pytest.mark.parametrize("centroids", [False, True], ids=["symbolic", "centroids"])
def test_gradients_equal_in_float64(centroids):
    g = GraphInputs.from_batch(_Batch(np.random.default_rng(5), SIZES["edgeless graph inside"], centroids))
    g.node_types, g.edge_codes = g.node_types.double(), g.edge_codes.double()
    model = _model(19 if centroids else 16, 12, 3, dtype=torch.float64)
    y = torch.tensor([3, 0, 11])
    training_loss(model(g), y).backward()
    fast = {k: p.grad.clone() for k, p in model.named_parameters() if p.grad is not None}
    model.zero_grad()
    training_loss(model(g, naive=True), y).backward()
    slow = {k: p.grad for k, p in model.named_parameters() if p.grad is not None and float(p.grad.abs().max()) > 0}
    assert set(slow) <= set(fast) and len(slow) > 20
    for k, grad in slow.items():
        torch.testing.assert_close(fast[k], grad, rtol=1e-9, atol=1e-11)


def _loss_curve(naive: bool, dtype, steps: int = 20) -> np.ndarray:
    rng = np.random.default_rng(11)
    batches = []
    for _ in range(steps):
        sizes = [(int(n), int(rng.integers(0, 3 * n))) for n in rng.integers(2, 10, 6)]
        g = GraphInputs.from_batch(_Batch(rng, sizes))
        g.node_types, g.edge_codes = g.node_types.to(dtype), g.edge_codes.to(dtype)
        batches.append((g, torch.from_numpy(rng.integers(0, 14, len(sizes)))))
    return adam_losses(_model(16, 16, 3, seed=2, dtype=dtype), batches, naive=naive)


def test_loss_curve_equal_over_20_adam_steps():
    fast64, slow64 = _loss_curve(False, torch.float64), _loss_curve(True, torch.float64)
    assert np.abs(fast64 - slow64).max() < 1e-10  # the algebra is exact
    fast32, slow32 = _loss_curve(False, torch.float32), _loss_curve(True, torch.float32)
    assert np.abs(fast32 - slow32).max() < 1e-4
    assert fast32[-5:].mean() < fast32[:5].mean()  # it trains


def test_bfloat16_close_and_float32_logits_returned():
    g = GraphInputs.from_batch(_Batch(np.random.default_rng(8), SIZES["window-like"] + SIZES["many small"]))
    model = _model(16, 64, 4).eval()
    with torch.no_grad():
        ref = model(g, steps_out="last")[-1]
        low = model(g, steps_out="last", dtype=torch.bfloat16)[-1]
    assert low.dtype == torch.float32
    err = float((low - ref).abs().max())
    assert 0 < err < 0.15 * float(ref.abs().max())
    p_ref, p_low = torch.softmax(ref, -1), torch.softmax(low, -1)
    assert float((p_ref - p_low).abs().max()) < 0.05
    with pytest.raises(ValueError, match="inference"):
        model(g, dtype=torch.bfloat16)  # autograd on: the reduced path is for inference only


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_inference_is_deterministic(dtype):
    g = GraphInputs.from_batch(_Batch(np.random.default_rng(9), SIZES["many small"]))
    model = _model(16, 32, 3).eval()
    with torch.no_grad():
        first = model(g, dtype=dtype)
        again = model(g, dtype=dtype)
        rebuilt = model(GraphInputs.from_batch(_Batch(np.random.default_rng(9), SIZES["many small"])), dtype=dtype)
    assert torch.equal(first, again) and torch.equal(first, rebuilt)


def test_inference_is_a_snapshot_of_the_weights():
    g = GraphInputs.from_batch(_Batch(np.random.default_rng(4), SIZES["one graph"]))
    model = _model(16, 16, 2)
    before = model.inference(torch.float32)
    expected = model(g, naive=True).detach()[-1:]
    torch.testing.assert_close(before(g), expected, rtol=0, atol=1e-5)
    opt = torch.optim.Adam(model.parameters(), lr=1e-2, fused=True)  # in place, no version-counter bump
    training_loss(model(g), torch.tensor([1])).backward()
    opt.step()
    after = model.inference()
    with torch.no_grad():
        torch.testing.assert_close(after(g, steps_out="all"), model(g, naive=True), rtol=0, atol=1e-5)
        torch.testing.assert_close(model(g), model(g, naive=True), rtol=0, atol=1e-5)  # forward: current weights
    torch.testing.assert_close(before(g), expected, rtol=0, atol=1e-5)  # the old snapshot keeps the old weights
    assert float((after(g) - before(g)).abs().max()) > 1e-3


def test_state_dict_keys_unchanged():
    model = build_model(experiment("reference", "paper"))
    keys = list(model.state_dict())
    assert len(keys) == 3 * 3 * 6 + 2 and keys[-2:] == ["output.weight", "output.bias"]
    assert "core.edge.0.weight" in keys and model.state_dict()["core.edge.0.weight"].shape == (256, 2048)


def test_resolve_precision():
    assert resolve_precision("float32") == torch.float32
    assert resolve_precision("bfloat16") == torch.bfloat16
    assert resolve_precision("auto") in (torch.float32, torch.bfloat16)
    with pytest.raises(ValueError, match="unknown precision"):
        resolve_precision("float16")


def test_agent_paths_agree_on_environment_frames(tiny):
    config = experiment("reference", "quick", latent_size=32, num_steps=3, window=3)
    torch.manual_seed(0)
    model = build_model(config)
    observations = bench_inference.online_observations(tiny, 1, 12, config.model.window, stride=1)
    assert len(observations) == 12
    agents = {
        "fast": GraphNetworkAgent(model, config),
        "reduced": GraphNetworkAgent(model, config, precision="bfloat16"),
        "straightforward": GraphNetworkAgent(model, config, straightforward=True),
    }
    times, scores = bench_inference.time_agents(agents, observations, warmup=1)
    assert all(len(t) == 12 and np.all(t > 0) for t in times.values())
    assert scores["fast"].shape == (12, 2, 14)
    np.testing.assert_allclose(scores["fast"], scores["straightforward"], rtol=0, atol=1e-5)
    np.testing.assert_allclose(scores["reduced"], scores["fast"], rtol=0, atol=0.05)
    np.testing.assert_allclose(scores["fast"].sum(-1), 1.0, atol=1e-5)
    agents["fast"].chunk = 5  # act_batch in chunks gives what act gives frame by frame
    np.testing.assert_allclose(agents["fast"].act_batch(observations, [{}] * 12), scores["fast"], rtol=0, atol=1e-6)


def test_bench_inference_json(tiny_bench, capsys):
    # reduced: measured on any CPU (emulated where bfloat16 is not native)
    args = _bench_args(agreement_frames=20, reduced=True)
    with pytest.warns(UserWarning, match="untrained"):
        assert bench_inference.run(args) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("fast_ms", "reduced_ms", "straightforward_ms", "ratio", "agreement"):
        assert isinstance(out[key], float) and out[key] > 0
    assert out["ratio"] == pytest.approx(out["straightforward_ms"] / out["fast_ms"])
    assert out["frames"] == 4 and out["fold"] == 2 and not out["trained"]
    assert out["max_abs_score_diff"] < 1e-4
    assert 0 <= out["agreement"] <= 1 and out["agreement_detail"]["frames"] >= 20


def test_bench_inference_is_a_cli_subcommand():
    from baselines.cli import build_parser

    args = build_parser().parse_args(["bench-inference", "--preset", "paper", "--json"])
    assert args.func is bench_inference.run and args.json and args.preset == "paper"
    assert args.frames == bench_inference.DEFAULT_FRAMES and args.checkpoint is None
    assert args.max_seconds == bench_inference.DEFAULT_MAX_SECONDS == 120 and not args.reduced and not args.quiet
    args = build_parser().parse_args(["bench-inference", "--reduced", "--max-seconds", "30", "--quiet"])
    assert args.reduced and args.max_seconds == 30.0 and args.quiet


def _bench_args(**kw):
    args = dict(
        threads=None,
        dataset="tiny",
        root=None,
        checkpoint=None,
        preset="quick",
        fold=2,
        seed=0,
        frames=4,  # all that fold 2's test recordings of the tiny dataset give
        agreement_frames=10,
        json=True,
        reduced=False,
        max_seconds=600.0,
        quiet=True,
    )
    args.update(kw)
    return argparse.Namespace(**args)


@pytest.fixture
def tiny_bench(tiny, monkeypatch):
    import bimanual_bench

    monkeypatch.setattr(bimanual_bench, "load_dataset", lambda *a, **k: tiny)
    return monkeypatch


def test_bench_inference_skips_bfloat16_without_matrix_units(tiny_bench, capsys):
    def refuse(*args, **kwargs):
        raise AssertionError("the bfloat16 agreement ran on a CPU without bfloat16 matrix units")

    tiny_bench.setattr(bench_inference, "bfloat16_native", lambda: False)
    tiny_bench.setattr(bench_inference, "precision_agreement", refuse)
    assert bench_inference.run(_bench_args()) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["bfloat16_native"] is False and out["reduced_ms"] is None and out["reduced_p95_ms"] is None
    assert out["reduced_ratio"] is None and out["agreement"] is None and out["agreement_detail"] is None
    assert "no bfloat16 matrix units" in out["reduced_skipped"] and "--reduced" in out["reduced_skipped"]
    assert out["fast_ms"] > 0 and out["straightforward_ms"] > 0 and out["frames"] == 4 and not out["budget_reached"]
    assert bench_inference.run(_bench_args(json=False)) == 0
    text = capsys.readouterr().out
    assert re.search(r"reduced \(bfloat16\) +skipped", text)
    assert "bfloat16 figures skipped: this CPU has no bfloat16 matrix units" in text and "--reduced" in text
    assert "bfloat16 matrix units: no" in text and "top-1 agreement" not in text


@pytest.mark.parametrize("native, asked", [(True, False), (False, True)])
def test_bench_inference_measures_bfloat16_when_native_or_asked(tiny_bench, capsys, native, asked):
    tiny_bench.setattr(bench_inference, "bfloat16_native", lambda: native)
    with pytest.warns(UserWarning, match="untrained"):
        assert bench_inference.run(_bench_args(reduced=asked)) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["bfloat16_native"] is native and out["reduced_skipped"] is None
    assert out["reduced_ms"] > 0 and out["reduced_ratio"] > 0 and 0 <= out["agreement"] <= 1
    assert out["agreement_detail"]["recordings"] == out["agreement_detail"]["recordings_requested"]


def test_bench_inference_keeps_within_its_budget_and_says_so(tiny_bench, capsys):
    tiny_bench.setattr(bench_inference, "bfloat16_native", lambda: True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no agreement measured: no warning about what it would mean
        assert bench_inference.run(_bench_args(agreement_frames=0, max_seconds=1e-6)) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["budget_reached"] and out["max_seconds"] == 1e-6
    assert out["frames"] == bench_inference.MIN_FRAMES < out["frames_requested"] == 4
    assert out["agreement_detail"]["recordings"] == 0 < out["agreement_detail"]["recordings_requested"] == 4
    assert out["agreement"] is None
    assert bench_inference.run(_bench_args(agreement_frames=0, max_seconds=1e-6, json=False)) == 0
    text = capsys.readouterr().out
    assert f"budget of --max-seconds 1e-06 reached: {bench_inference.MIN_FRAMES} of 4 frames timed, 0 of 4 " in text
    assert "agreement bfloat16 vs float32: not measured, no test recording fitted in the budget" in text


def test_the_agreement_pass_starts_only_recordings_that_fit(tiny, monkeypatch):
    """On a clock that each recording advances by 1 s per frame and precision, the pass stops at the first recording
    that the pace so far (or the given seconds per frame) says would end after the deadline."""
    from types import SimpleNamespace

    from baselines.graph_network import training

    config = experiment("reference", "quick", latent_size=16, num_steps=2, window=2)
    model = build_model(config)
    whole = bench_inference.precision_agreement(model, tiny, 2, config, 0)
    assert whole["recordings"] == whole["recordings_requested"] == 4 and not whole["budget_reached"]
    clock = [0.0]
    real_predict = training.predict

    def slow_predict(model, dataset, keys, *args, **kwargs):
        clock[0] += sum(dataset[k].num_frames for k in keys)
        return real_predict(model, dataset, keys, *args, **kwargs)

    monkeypatch.setattr(training, "predict", slow_predict)
    monkeypatch.setattr(bench_inference, "time", SimpleNamespace(perf_counter=lambda: clock[0]))
    first = tiny[tiny.fold(2).test[0]].num_frames  # 4 test recordings: the spread order is the fold's order
    part = bench_inference.precision_agreement(model, tiny, 2, config, 0, deadline=2 * first + 0.5)
    assert part["recordings"] == 1 and part["budget_reached"] and part["frames"] == first
    clock[0] = 0.0
    none = bench_inference.precision_agreement(model, tiny, 2, config, 0, deadline=2 * first - 1, seconds_per_frame=2)
    assert none["recordings"] == 0 and none["budget_reached"] and np.isnan(none["agreement"])


def test_bench_inference_shows_a_progress_bar(tiny_bench, capsys):
    tiny_bench.setattr(bench_inference, "bfloat16_native", lambda: False)
    assert bench_inference.run(_bench_args(quiet=False)) == 0
    assert "timing" in capsys.readouterr().err
    assert bench_inference.run(_bench_args(quiet=True)) == 0
    assert "timing" not in capsys.readouterr().err


@pytest.mark.parametrize(
    "flags, native",
    [("fpu sse2 avx512f avx512_bf16", True), ("fpu amx_bf16 amx_tile", True), ("fpu sse2 avx2 avx512f", False)],
)
def test_bfloat16_detection_reads_the_cpu_flags(monkeypatch, flags, native):
    from pathlib import Path

    from baselines.graph_network import split_weights as fast

    real = Path.read_text
    monkeypatch.setattr(
        Path, "read_text", lambda self, *a, **k: f"flags\t\t: {flags}\n" if str(self) == "/proc/cpuinfo" else real(self)
    )
    assert fast.bfloat16_native.__wrapped__() is native


def _benchmark_table():
    import importlib.util

    path = REPO / "tools" / "benchmark_table.py"
    spec = importlib.util.spec_from_file_location("benchmark_table", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_benchmark_table_pairs_with_the_straightforward_implementation():
    def bench(name, median, **info):
        return {"fullname": f"benchmarks/test_bench_x.py::{name}", "stats": {"median": median}, "extra_info": info}

    data = {
        "datetime": "2026-01-02T03:04:05.678",
        "benchmarks": [
            bench("test_bench_loop_straightforward[kit]", 2.0, frames=100),
            bench("test_bench_vectorised[kit]", 0.5, frames=10_000, frames_per_s=20_000),
            bench("test_bench_online[fast]", 0.02, ratio_vs_straightforward=5.5),
            bench("test_bench_other", 0.004),
        ],
    }
    tool = _benchmark_table()
    rows = {r["benchmark"]: r for r in tool.rows(data)}
    assert rows["test_bench_x.py::test_bench_vectorised[kit]"]["ratio"] == "400.00x"  # (2 / 100) / (0.5 / 10000)
    assert rows["test_bench_x.py::test_bench_vectorised[kit]"]["throughput"] == "20,000 frames/s"
    assert rows["test_bench_x.py::test_bench_online[fast]"]["ratio"] == "5.50x"
    assert rows["test_bench_x.py::test_bench_other"]["ratio"] is None
    assert rows["test_bench_x.py::test_bench_other"]["throughput"] == "250 ops/s"
    assert rows["test_bench_x.py::test_bench_online[fast]"]["median"] == "20 ms"
    text = tool.table(data, "python -m pytest benchmarks --benchmark-enable --benchmark-json=FILE -q")
    assert text.splitlines()[0] == "| benchmark | median | throughput | vs straightforward |"
    assert "Machine: " in text and "torch" in text and "Run 2026-01-02 03:04:05 UTC" in text
    assert text.endswith("`python -m pytest benchmarks --benchmark-enable --benchmark-json=FILE -q`")


def test_one_step_symbolic_pass_builds_no_per_edge_incidence():
    # the quick preset's model (1 step, symbolic nodes) evaluates its edge update per triple: building the [E, 2V + K]
    # edge-input incidence and the per-edge receive sums for it was a tenth of its forward pass, for nothing
    g = GraphInputs.from_batch(_Batch(np.random.default_rng(5), SIZES["window-like"]))
    with torch.no_grad():
        _model(16, 16, 1).inference(torch.float32)(g)
    assert "edge_inputs" not in g._ops and "receive" not in g._ops
    with torch.no_grad():
        _model(16, 16, 2).inference(torch.float32)(g)
    assert {"edge_inputs", "receive"} <= set(g._ops)


@pytest.mark.parametrize("latent", [12, 64, 128, 256])
def test_graph_sums_of_halves_equal_the_sum_of_the_concatenation_bit_for_bit(latent):
    # the global update's (Σ e′, Σ v′) are two sums of [V, N] rows since the [V, 2N] concatenation was dropped:
    # each column adds the same rows in the same order, so the result must not change in any bit
    from baselines.graph_network.model import Incidence
    from baselines.graph_network.split_weights import graph_sums

    rng = np.random.default_rng(latent)
    node_graph = torch.from_numpy(np.repeat(np.arange(300), rng.integers(1, 90, 300)))
    received, v = torch.randn(len(node_graph), latent), torch.randn(len(node_graph), latent)
    graph_sum = Incidence.segment_sum(node_graph, 300)
    assert torch.equal(graph_sums(graph_sum, received, v), graph_sum @ torch.cat([received, v], 1))
