"""``long-context``: per-frame graph-network embeddings under a causal GRU over the whole recording so far.

The paper's classifier sees the last 10 frames (≈333 ms); this model keeps a state over everything before. Typical
use (the same calls as :mod:`baselines.graph_network`)::

    import bimanual_bench
    from baselines.graph_network import experiment
    from baselines.long_context import train, predict, LongContextAgent

    dataset = bimanual_bench.load_dataset("bimacs-sim-v1")
    config = experiment("long-context", "quick")
    fold = dataset.fold(1)
    result = train(dataset, fold, config, seed=101)                 # reads fold.train and fold.validation only
    scores = predict(result.model, dataset, fold.test, config)       # key -> [T, 2, 14]
    online = bimanual_bench.evaluate(LongContextAgent(result.model, config), dataset, folds=[1])  # frame by frame
"""

from .agent import LongContextAgent
from .model import LongContextModel, build_model
from .training import frame_embeddings, predict, train

__all__ = ["LongContextAgent", "LongContextModel", "build_model", "frame_embeddings", "predict", "train"]
