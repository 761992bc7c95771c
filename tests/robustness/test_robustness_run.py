"""``bimanual-bench-baselines robustness`` (issue 27): one file per (model, cell), resumable; ``evaluate`` and the
environment on a corrupted set."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import bimanual_bench
from bimanual_bench import evaluate, load_dataset
from bimanual_bench import robustness as rb
from bimanual_bench.scoring.robustness import CLEAN

MINI = "bimacs-sim-mini-v2"


class NodeCount:
    """Scores from the node count of each frame (so that perception changes change them)."""

    calls = 0

    def predict(self, dataset, keys):
        NodeCount.calls += 1
        out = {}
        for k in keys:
            r = dataset[k]
            s = np.zeros((r.num_frames, 2, 14), np.float32)
            s[np.arange(r.num_frames), 0, np.diff(r.frame_offsets) % 14] = 1.0
            s[:, 1, 0] = 0.5
            out[k] = s
        return out

    def act(self, obs, info):
        s = np.zeros((2, 14), np.float32)
        s[0, len(obs.nodes) % 14] = 1.0
        return s


def test_the_run_writes_one_file_per_model_and_cell_and_resumes(tmp_path, monkeypatch):
    from baselines import registry
    from baselines import robustness as run

    monkeypatch.setattr(registry.get("template").family, "fit", lambda ds, keys, seed: NodeCount())
    cells = [CLEAN, "lost-hands/s5"]
    out = run.run_robustness(None, ["template"], dataset=MINI, out=tmp_path, cells=cells, processes=1, progress=False)
    files = sorted(p.name for p in (out / "template").iterdir())
    assert files == ["clean.npz", "lost-hands_s5.npz"]
    timing = json.loads((out / "timing.json").read_text())
    assert set(timing) == set(cells) and timing["lost-hands/s5"]["generate_s"] > 0
    rp = rb.load_folder(out / "template")
    base = load_dataset(MINI, progress=False)
    rb.check_base(rp, base, where="run")
    assert rp.cells[CLEAN][0] == base.content_hash and rp.cells["lost-hands/s5"][0] != base.content_hash
    assert not np.array_equal(rp.cells[CLEAN][1], rp.cells["lost-hands/s5"][1])  # fewer hands, other counts
    calls = NodeCount.calls
    run.run_robustness(None, ["template"], dataset=MINI, out=tmp_path, cells=cells, processes=1, progress=False)
    assert NodeCount.calls == calls  # everything was there: nothing predicted again


def test_unknown_models_and_cells_are_refused(tmp_path):
    from baselines import robustness as run
    from bimanual_bench.errors import BimanualBenchError

    with pytest.raises(BimanualBenchError, match="models \\['reference'\\]"):
        run.run_robustness(None, ["reference"], dataset=MINI, out=tmp_path, progress=False)
    with pytest.raises(BimanualBenchError, match="unknown robustness cell"):
        run.run_robustness(None, ["template"], dataset=MINI, out=tmp_path, cells=["lost-hands/s0"], progress=False)


def test_evaluate_and_the_environment_take_a_corruption():
    agent = NodeCount()
    clean = evaluate(agent, MINI, folds=[2], progress=False)
    bad = evaluate(agent, MINI, folds=[2], progress=False, corruption="missed-detections", severity=5)
    assert clean.predictions.keys() == bad.predictions.keys()
    k = next(iter(clean.predictions))
    assert not np.array_equal(clean.predictions[k], bad.predictions[k])
    env = gym.make(
        bimanual_bench.ENV_IDS and "BimanualBench/BimacsSimMini-v2", corruption="missed-detections", severity=5, fold=2
    )
    obs, info = env.reset(options={"recording": k})
    ds = env.unwrapped.dataset
    assert ds.corruption == ("missed-detections", 5) and len(obs.nodes) == np.diff(ds[k].frame_offsets)[0]
