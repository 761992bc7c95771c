"""One model under one preset: :class:`ExperimentConfig`, the record every model family trains from and every
checkpoint, ``result.json`` and ``reproduce`` run folder stores, with its parts and their checks.

The parts: the network and its input (:class:`ModelConfig`), the training recipe (:class:`TrainConfig`) and, for the
long-context model only, its causal sequence stage (:class:`SequenceConfig`). Every family reads this module and no
family's code is imported here, so the model packages (:mod:`baselines.graph_network`, :mod:`baselines.long_context`,
:mod:`baselines.pyg_gine`) need not know each other's configuration. Which models exist (each a set of these fields)
is :mod:`baselines.registry`; the presets and :func:`~baselines.presets.experiment`, which makes one of these, are
:mod:`baselines.presets`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass

from bimanual_bench.errors import BimanualBenchError
from bimanual_bench.graphs import LEGACY_MIRRORING, MIRRORING, MIRRORINGS, class_count, node_feature_size


class ConfigError(BimanualBenchError, ValueError):
    """An unknown model, preset or configuration field."""


_POSITIVE_INTS = ("window", "latent_size", "num_layers", "num_steps", "batch_size", "max_iterations", "eval_every",
                  "patience", "keep_one_in", "predict_batch")  # fmt: skip
_OPTIONAL_POSITIVE_INTS = ("val_samples", "max_batch_edges")


def check_values(model: ModelConfig, train: TrainConfig) -> None:
    """Every numeric field of the right kind (``--set learning_rate=-1`` or ``nan``, ``latent_size=abc``), checked
    before anything is written, so a bad override never reaches a run folder."""
    values = {**dataclasses.asdict(model), **dataclasses.asdict(train)}
    for name in _POSITIVE_INTS + _OPTIONAL_POSITIVE_INTS:
        v = values[name]
        if v is None and name in _OPTIONAL_POSITIVE_INTS:
            continue
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ConfigError(f"field {name!r} must be a positive integer, got {v!r}")
    lr = values["learning_rate"]
    if isinstance(lr, bool) or not isinstance(lr, int | float) or not math.isfinite(lr) or lr <= 0:
        raise ConfigError(f"field 'learning_rate' must be a finite positive number, got {lr!r}")


@dataclass(frozen=True)
class ModelConfig:
    """The network and its input: sizes of the encode-process-decode model, the graphs' feature mode and window."""

    features: str = "all"
    window: int = 10
    latent_size: int = 256
    num_layers: int = 2
    num_steps: int = 10
    table_node: bool = False  # the scene graphs' table context node (bimanual_bench.graphs)
    head_node: bool = False  # the scene graphs' head context node
    # how the left hand's view is made (bimanual_bench.graphs.MIRRORINGS): the mirror image, or v1's "lateral-bits"
    # (boxes unchanged); a record without the field is v1's, so an old checkpoint is used with the rule it had
    mirroring: str = MIRRORING

    def __post_init__(self) -> None:
        if self.mirroring not in MIRRORINGS:
            raise ConfigError(
                f"model field 'mirroring': unknown rule {self.mirroring!r}; expected one of {list(MIRRORINGS)}"
            )

    @property
    def context(self) -> tuple[str, ...]:
        """The context nodes of the model's scene graphs, in :data:`bimanual_bench.graphs.CONTEXT_NODES` order."""
        return tuple(name for name, on in (("table", self.table_node), ("head", self.head_node)) if on)

    @property
    def node_size(self) -> int:
        return node_feature_size(self.features, class_count(self.context))


@dataclass(frozen=True)
class TrainConfig:
    """The training recipe (the paper's, in the ``paper`` preset)."""

    batch_size: int = 512
    learning_rate: float = 1e-3
    max_iterations: int = 3000
    eval_every: int = 100
    patience: int = 3
    subsampled_actions: tuple[str, ...] = ("idle", "hold")
    keep_one_in: int = 3
    val_samples: int | None = None  # None: every validation sample; else a fixed, seeded subset of this size
    predict_batch: int = 512  # samples per forward pass at prediction (memory only; no effect on the scores)
    # A batch with more edges runs as pieces of at most this many: in training their gradients add up to the batch's
    # (the same gradient up to float summation order), at prediction and validation each piece is one forward
    # pass. Speed and memory only: pieces keep every per-edge tensor small enough for the allocator to reuse and
    # the cache to hold (one whole batch of 512 ten-frame windows, 130 000 edges, made every step fault in fresh
    # pages: 1.69x slower at 4 steps). None: one pass per batch.
    max_batch_edges: int | None = 16_000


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


@dataclass(frozen=True)
class ExperimentConfig:
    """One model under one preset: everything that determines a trained model, besides the data and the seed."""

    model_name: str
    preset: str
    model: ModelConfig
    train: TrainConfig
    sequence: SequenceConfig | None = None  # only for the long-context model

    def to_dict(self) -> dict:
        """JSON-able; options at their defaults that the paper's models never use are left out, so the records of
        the paper's models are exactly what they were before the extended models existed; ``mirroring`` is left out
        when it is v1's ``"lateral-bits"`` (a record without it is v1's: :meth:`from_dict`), so a v1 record and a
        new one never compare equal."""
        d = asdict(self)
        if d["model"]["mirroring"] == LEGACY_MIRRORING:
            del d["model"]["mirroring"]
        d["train"]["subsampled_actions"] = list(self.train.subsampled_actions)
        for name in ("table_node", "head_node"):
            if not d["model"][name]:
                del d["model"][name]
        if d["train"]["max_batch_edges"] is None:
            del d["train"]["max_batch_edges"]
        if d["sequence"] is None:
            del d["sequence"]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ExperimentConfig:
        try:
            train = dict(d["train"])
            train["subsampled_actions"] = tuple(train["subsampled_actions"])
            sequence = SequenceConfig(**d["sequence"]) if d.get("sequence") is not None else None
            model = {"mirroring": LEGACY_MIRRORING, **d["model"]}  # a record from before the field: v1's rule
            return cls(d["model_name"], d["preset"], ModelConfig(**model), TrainConfig(**train), sequence)
        except (KeyError, TypeError) as exc:
            raise ConfigError(f"not an experiment configuration: {exc}") from None
