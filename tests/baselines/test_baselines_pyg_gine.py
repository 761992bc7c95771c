"""The ``pyg-gine`` baseline: a PyG model under the paper's protocol, through reproduce, checkpoints and the agent."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from builders import train_reading_recordings

pytest.importorskip("torch_geometric")

from baselines import pyg_gine, registry  # noqa: E402
from baselines.registry import ALL_MODELS, experiment  # noqa: E402
from baselines.reproduce import parse_models, reproduce  # noqa: E402
from bimanual_bench import evaluate  # noqa: E402
from bimanual_bench.predictions import load_predictions  # noqa: E402
from bimanual_bench.torch import TorchAgent  # noqa: E402

TINY = {"latent_size": 8, "num_steps": 1, "max_iterations": 6, "eval_every": 2, "patience": 2, "val_samples": 64}


def test_pyg_gine_is_a_model_of_reproduce():
    assert "pyg-gine" in ALL_MODELS and parse_models("pyg-gine") == ("pyg-gine",)
    assert registry.family("pyg-gine").module is pyg_gine
    config = experiment("pyg-gine", "quick")
    assert (config.model.window, config.model.features) == (10, "all")  # the reference's graphs
    reference = experiment("reference", "quick").train
    assert replace(config.train, learning_rate=reference.learning_rate) == reference  # the same protocol and recipe
    assert config.train.learning_rate == 3e-3  # its own rate (config.EXTENDED_TRAIN)


def test_train_reads_no_test_recording_and_keeps_best_state(tiny, monkeypatch):
    fold = tiny.fold(3)
    config = experiment("pyg-gine", "quick", **TINY)
    result = train_reading_recordings(pyg_gine.train, monkeypatch, tiny, fold, config, seed=5, progress=False)
    vals = [h["val_loss"] for h in result.history]
    assert result.best_val_loss == min(vals) and result.iterations == 6
    assert result.best_iteration == result.history[int(np.argmin(vals))]["iteration"]
    again = pyg_gine.train(tiny, fold, config, seed=5, progress=False)
    assert [h["val_loss"] for h in again.history] == vals  # deterministic for a seed (one thread)


def test_predict_is_what_the_online_agent_scores(tiny):
    config = experiment("pyg-gine", "quick", **TINY)
    model = pyg_gine.build_model(config)
    keys = list(tiny.fold(2).test)
    preds = pyg_gine.predict(model, tiny, keys, config, progress=False)
    agent = pyg_gine.agent(model, config)
    assert isinstance(agent, TorchAgent) and agent.window == 10
    online = evaluate(agent, tiny, folds=[2], recordings=keys[:1], progress=False)
    np.testing.assert_allclose(online.predictions[keys[0]], preds[keys[0]], rtol=1e-5, atol=1e-6)
    assert preds[keys[0]].shape == (tiny[keys[0]].num_frames, 2, 14)


def test_reproduce_trains_saves_and_loads_it(tiny, tmp_path):
    out = tmp_path / "run"
    fast = {**TINY, "max_iterations": 3, "eval_every": 3, "predict_batch": 512}
    result = reproduce(
        tiny, out=out, models=("pyg-gine",), folds="1", overrides=fast, progress=False, log=lambda s: None, device="cpu"
    )
    assert result.ran == [("pyg-gine", 1)]
    preds = load_predictions(out / "predictions" / "pyg-gine.npz")
    assert set(preds) == set(tiny.fold(1).test)
    model, meta = registry.load_checkpoint(out / "models/pyg-gine/fold_1", dataset=tiny, fold=1)
    assert isinstance(model, pyg_gine.GINEClassifier) and meta["config"]["model_name"] == "pyg-gine"
    again = pyg_gine.predict(model, tiny, tiny.fold(1).test, experiment("pyg-gine", "quick", **fast), progress=False)
    for key, scores in again.items():
        np.testing.assert_allclose(scores, preds[key], rtol=1e-5, atol=1e-6)


def test_without_pyg_the_commands_get_a_clear_error(monkeypatch):
    """Without the pyg extra, the pyg-gine baseline says what to install (a BimanualBenchError: the CLIs print it as
    one line and exit 1) instead of an ImportError traceback."""
    import sys

    from baselines import pyg_gine
    from bimanual_bench.errors import BimanualBenchError

    for name in [m for m in sys.modules if m == "torch_geometric" or m.startswith("torch_geometric.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "torch_geometric", None)  # as if not installed
    with pytest.raises(BimanualBenchError, match=r'needs PyTorch Geometric: pip install -e "\.\[pyg\]"'):
        pyg_gine._pyg()
