"""The registry of baselines: every committed leaderboard entry is a baseline of it, and a baseline registered from a
test module alone (its family here, one :func:`baselines.registry.register` call) runs through ``reproduce`` and
``submit``."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

import bimanual_bench
from baselines import registry
from baselines.family import ModelFamily, TorchFamily
from baselines.registry import BaselineSpec, RegistryError
from baselines.reproduce import parse_models, reproduce
from baselines.run_folder import RunFolder
from baselines.submission import submit_baselines
from baselines.template import FEATURES, hand_features, observations_features
from baselines.trainer import TrainResult, by_recording, start_training
from bimanual_bench.leaderboard import verify
from bimanual_bench.predictions import load_predictions
from bimanual_bench.samples import hand_samples
from bimanual_bench.scoring import score
from bimanual_bench.splits import FOLDS

REPO = Path(__file__).resolve().parents[2]
DATASET = "bimacs-sim-mini-v2"


def _spec_of(entry: str) -> BaselineSpec:
    """The baseline of a leaderboard entry: its name, or its name and a suffix (``reference-cpu``)."""
    matches = [n for n in registry.names() if entry == n or entry.startswith(n + "-")]
    assert matches, f"leaderboard entry {entry!r} is no baseline of baselines/registry.py"
    return registry.get(max(matches, key=len))


def test_every_committed_leaderboard_entry_is_a_registered_baseline():
    metas = sorted(REPO.glob("leaderboards/*/*/meta.json"))
    assert len(metas) >= 20  # bimacs-sim-v1 and -v2: the paper's models, the extended ones and the frame baselines
    for path in metas:
        meta = json.loads(path.read_text())
        spec = _spec_of(path.parent.name)
        assert (meta["method"], meta["description"], meta["code"]) == (spec.method, spec.description, spec.code_path)
        assert meta["inputs"] == {**spec.inputs, "external_pretrained": False}, path


def test_the_builtin_baselines_and_their_families():
    assert registry.MODELS == ("reference", "contact", "centroids", "sizes", "no-temporal")
    assert registry.reproducible() == registry.ALL_MODELS
    assert registry.ALL_MODELS[5:] == ("table-node", "head-node", "long-context", "pyg-gine")
    assert set(registry.frame_baselines()) == {"template", "logistic"}
    for name in registry.ALL_MODELS:
        assert isinstance(registry.family(name), ModelFamily), name
    assert registry.get("reference").code_path == "baselines/graph_network"
    assert registry.get("long-context").code_path == "baselines/long_context"
    with pytest.raises(RegistryError, match="registered already"):
        registry.register(registry.get("reference"))
    with pytest.raises(RegistryError, match="unknown baseline 'nope'"):
        registry.get("nope")


# -- a toy baseline, defined here alone --------------------------------------------------------------------------------
class BagOfRelations(nn.Module):
    """A linear layer over the template's bag of hand relations of the current frame."""

    def __init__(self) -> None:
        super().__init__()
        self.linear = nn.Linear(FEATURES, 14)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.linear(x)


class ToyAgent:
    def __init__(self, model: BagOfRelations) -> None:
        self.model = model.eval()

    @torch.no_grad()
    def act_batch(self, observations, infos) -> np.ndarray:
        return torch.softmax(self.model(torch.from_numpy(observations_features(observations))), -1).numpy()

    def act(self, observation, info) -> np.ndarray:
        return self.act_batch([observation], [info])[0]


class ToyFamily(TorchFamily):
    code = "tests/baselines/test_baselines_registry.py"

    def build(self, config):
        return BagOfRelations()

    def _xy(self, dataset, keys):
        samples = hand_samples(dataset, keys)
        frames = len(samples) // 2
        right, left = hand_features(dataset, samples.frames[:frames])
        x, y = torch.from_numpy(np.concatenate([right, left])), torch.from_numpy(samples.labels.astype(np.int64))
        return x[y >= 0], y[y >= 0]

    def train(self, dataset, fold, config, *, seed, device="cpu", progress=False, desc="train") -> TrainResult:
        model, t0 = start_training(fold, config, self.build, seed=seed, device=device)
        x, y = self._xy(dataset, fold.train)
        vx, vy = self._xy(dataset, fold.validation)
        optimizer = torch.optim.Adam(model.parameters(), lr=0.05)
        history = []
        for iteration in range(1, config.train.max_iterations + 1):
            loss = nn.functional.cross_entropy(model(x), y)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            with torch.no_grad():
                val = float(nn.functional.cross_entropy(model(vx), vy))
            history.append({"iteration": iteration, "loss": float(loss.detach()), "val_loss": val})
        best = min(history, key=lambda h: h["val_loss"])
        n = config.train.max_iterations
        return TrainResult(model.eval(), best["iteration"], best["val_loss"], n, n * len(y), time.perf_counter() - t0,
                           False, history)  # fmt: skip

    @torch.no_grad()
    def predict(self, model, dataset, keys, config, *, device="cpu", progress=False, **kwargs):
        keys = list(keys)
        samples = hand_samples(dataset, keys)
        right, left = hand_features(dataset, samples.frames[: len(samples) // 2])
        scores = torch.softmax(model(torch.from_numpy(np.concatenate([right, left]))), -1).numpy()
        return by_recording(scores, dataset, keys)

    def agent(self, model, config, device="cpu") -> ToyAgent:
        return ToyAgent(model)


@pytest.fixture(scope="module")
def toy():
    spec = registry.register(
        BaselineSpec(
            "toy-bag",
            ToyFamily(),
            "Toy: linear bag of hand relations",
            "A baseline registered by a test module alone.",
            model={"features": "all", "window": 1},
        )
    )
    yield spec
    registry.unregister(spec.name)


@pytest.fixture(scope="module")
def mini_v2():
    return bimanual_bench.load_dataset(DATASET, progress=False)


@pytest.mark.slow
def test_a_toy_baseline_runs_through_reproduce_and_submit(toy, mini_v2, tmp_path):
    assert parse_models("toy-bag") == ("toy-bag",)
    out = tmp_path / "run"
    result = reproduce(mini_v2, models=["toy-bag"], folds="1-6", out=out, overrides={"max_iterations": 5},
                       progress=False, log=lambda s: None, device="cpu")  # fmt: skip
    assert result.ran == [("toy-bag", f) for f in FOLDS]
    folder = RunFolder(out)
    for name in ("weights.pt", "checkpoint.json", "predictions.npz", "result.json"):
        assert (folder.pair("toy-bag", 1) / name).is_file()
    assert (out / "table_i.md").read_text().startswith("# Table I: toy-bag\n")
    record = folder.read_result("toy-bag", 1, ValueError)
    assert record["model"] == "toy-bag" and record["seed"] == 1 and record["training"]["iterations"] == 5
    assert record["config"]["model"]["window"] == 1 and record["config"]["train"]["max_iterations"] == 5
    predictions = load_predictions(folder.predictions("toy-bag"))
    assert set(predictions) == {k for f in FOLDS for k in mini_v2.fold(f).test}
    assert all(np.allclose(p.sum(-1), 1.0, atol=1e-5) for p in predictions.values())  # softmax of every frame
    expected = score(predictions, mini_v2).summary()
    assert result.reports["toy-bag"].summary()["top1_macro_f1"] == expected["top1_macro_f1"]
    # the checkpoint loads into the toy's own model, through the registry
    model, meta = registry.load_checkpoint(folder.pair("toy-bag", 2), dataset=mini_v2, fold=2)
    assert isinstance(model, BagOfRelations) and meta["fold"] == 2

    lb = tmp_path / "leaderboards"
    (entry,) = submit_baselines(["toy-bag"], mini_v2, run=out, leaderboard=lb, latency_recordings=1,
                                log=lambda s: None)  # fmt: skip
    meta = json.loads((lb / DATASET / "toy-bag" / "meta.json").read_text())
    assert meta["method"] == "Toy: linear bag of hand relations" and meta["code"] == ToyFamily.code
    assert meta["parameters"] == FEATURES * 14 + 14 and meta["seeds"] == [1, 2, 3, 4, 5, 6]
    assert sorted(meta["validation"]) == [str(f) for f in FOLDS] and meta["latency_ms_median"] > 0
    stored = json.loads((lb / DATASET / "toy-bag" / "scores.json").read_text())
    for key in ("top1_macro_f1", "top3_macro_f1", "f1@50"):  # the entry's scores: the run's predictions re-scored
        assert stored[key] == entry.scores[key] == expected[key]
    assert verify(lb).entries == [f"{DATASET}/toy-bag"]
