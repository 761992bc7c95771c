"""The long-context model's own configuration: the causal sequence model and its training recipe.

It is part of an :class:`~baselines.graph_network.config.ExperimentConfig` (its ``sequence`` field, set for the
long-context model only; recorded under ``"sequence"`` in ``checkpoint.json`` and ``result.json``), so this module
imports nothing: the graph network's configuration reads it without loading the sequence model.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SequenceConfig:
    """The causal sequence model of ``long-context`` and its training recipe (stage 2, on frozen frame embeddings).

    Field names carry a ``seq_`` prefix so that they can be given as overrides beside the graph network's.
    """

    seq_hidden: int = 128  # GRU hidden units
    seq_layers: int = 1  # stacked GRU layers
    seq_batch: int = 32  # (recording, hand) sequences per iteration
    seq_max_frames: int = 600  # training sequences are random windows of at most this many frames (memory, speed)
    seq_learning_rate: float = 3e-3
    seq_smoothing: float = 0.0  # weight of the smoothing loss (MS-TCN's truncated MSE of frame-to-frame log-probs)
    seq_iterations: int = 1000  # at most
    seq_eval_every: int = 50
    seq_patience: int = 4  # checks without a new validation minimum before stopping
