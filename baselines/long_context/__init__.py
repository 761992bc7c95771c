"""``long-context``: per-frame graph-network embeddings under a causal GRU over the whole recording so far.

The paper's classifier sees the last 10 frames (≈333 ms); this model keeps a state over everything before. Typical
use (the same calls as :mod:`baselines.graph_network`)::

    import bimanual_bench
    from baselines.registry import experiment
    from baselines.long_context import train, predict, LongContextAgent

    dataset = bimanual_bench.load_dataset("bimacs-sim-v2")
    config = experiment("long-context", "quick")
    fold = dataset.fold(1)
    result = train(dataset, fold, config, seed=101)                 # reads fold.train and fold.validation only
    scores = predict(result.model, dataset, fold.test, config)       # key -> [T, 2, 14]
    online = bimanual_bench.evaluate(LongContextAgent(result.model, config), dataset, folds=[1])  # frame by frame

The names below load on first use (PEP 562), so importing the package (e.g. for :mod:`.family`) loads no model.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "LongContextAgent": ".agent",
    "LongContextModel": ".model",
    "SequenceConfig": "..experiment",
    "build_model": ".model",
    "frame_embeddings": ".training",
    "predict": ".training",
    "train": ".training",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
