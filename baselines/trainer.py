"""What every per-sample trainer of the baselines shares: the start of training, the stopping rule, the result, and
the per-recording split of a prediction pass.

The graph network (:mod:`baselines.graph_network.training`), the long-context model (:mod:`baselines.long_context`)
and the GINE model (:mod:`baselines.pyg_gine`) start training the same way (the fold checked, the seed set, the
model built on the device) and end with the same :class:`TrainResult`; their predictions of both hands of every
frame come as all right-hand samples, then all left-hand ones, split back into recordings by
:func:`by_recording`. One place for those steps keeps the three protocols alike by construction.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np
import torch

from bimanual_bench.splits import check_disjoint

from .early_stopping import EarlyStopping


@dataclass
class TrainResult:
    """A trained model (the best-validation state) and how it got there."""

    model: torch.nn.Module
    best_iteration: int
    best_val_loss: float
    iterations: int
    samples_seen: int
    seconds: float
    stopped_early: bool
    history: list[dict] = field(default_factory=list)

    @classmethod
    def from_stopping(cls, model, stop: EarlyStopping, seconds: float) -> TrainResult:
        """The result of a finished :class:`~baselines.early_stopping.EarlyStopping` run (every trainer's)."""
        return cls(
            model,
            stop.best_iteration,
            stop.best_loss,
            stop.iteration,
            stop.samples_seen,
            seconds,
            stop.stopped_early,
            stop.history,
        )

    def summary(self) -> dict:
        return {
            "best_iteration": self.best_iteration,
            "best_val_loss": self.best_val_loss,
            "iterations": self.iterations,
            "samples_seen": self.samples_seen,
            "seconds": round(self.seconds, 2),
            "stopped_early": self.stopped_early,
            "history": self.history,
        }


def training_stopping(model: torch.nn.Module, tc, *, progress: bool, desc: str) -> EarlyStopping:
    """The stopping rule of a per-sample trainer from its ``TrainConfig`` (patience, cap, check interval; samples/s
    in the bar): the graph network's and pyg-gine's."""
    return EarlyStopping(
        model,
        patience=tc.patience,
        max_iterations=tc.max_iterations,
        eval_every=tc.eval_every,
        progress=progress,
        desc=desc,
        throughput=True,
        postfix_every=5,
    )


def start_training(
    fold, config, build: Callable, *, seed: int, device: str | torch.device
) -> tuple[torch.nn.Module, float]:
    """``(model, start time)``: the fold checked (disjoint splits, training and validation recordings present),
    torch seeded with ``seed``, then ``build(config)`` moved to ``device`` (the seed fixes its initialisation)."""
    check_disjoint(fold)
    if not fold.train or not fold.validation:
        raise ValueError(f"fold {fold.fold} has no training or no validation recordings")
    t0 = time.perf_counter()
    torch.manual_seed(seed)
    return build(config).to(device), t0


def by_recording(per_sample, dataset, keys: Iterable[str]) -> dict:
    """``key -> [T, 2, ...]`` from per-sample rows of :func:`bimanual_bench.samples.hand_samples` order (every
    right-hand sample of ``keys``, then every left-hand one): numpy arrays or torch tensors alike."""
    frames = len(per_sample) // 2
    stack = torch.stack if isinstance(per_sample, torch.Tensor) else np.stack
    per_frame = stack([per_sample[:frames], per_sample[frames:]], 1)  # [frames, 2, ...]
    out, offset = {}, 0
    for key in keys:
        t = dataset[key].num_frames
        out[key] = per_frame[offset : offset + t]
        offset += t
    return out
