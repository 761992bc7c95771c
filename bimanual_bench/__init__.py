"""bimanual-bench: a benchmark for bimanual action recognition from scene graphs.

The KIT Bimanual Actions dataset (real, from a KIT folder, or simulated) as scene graphs per frame, fixed
leave-one-subject-out splits, a Gymnasium environment, and one official scorer. See the README for the commands.
"""

from __future__ import annotations

import gymnasium as _gym

__version__ = "0.1.0"

from .agents import Agent, BatchAgent  # noqa: E402
from .data import DATASETS, Dataset, load_dataset  # noqa: E402
from .evaluation import evaluate  # noqa: E402
from .graphs import GraphBatch, GraphInstance  # noqa: E402
from .registry import ENV_IDS  # noqa: E402  (the Gymnasium ids of the datasets' specs)

for _env_id, _dataset in ENV_IDS.items():
    if _env_id not in _gym.registry:
        _gym.register(id=_env_id, entry_point="bimanual_bench.env:BimanualActionsEnv", kwargs={"dataset": _dataset})

__all__ = [
    "DATASETS",
    "ENV_IDS",
    "Agent",
    "BatchAgent",
    "Dataset",
    "GraphBatch",
    "GraphInstance",
    "evaluate",
    "load_dataset",
    "__version__",
]
