"""Configurations: the model's sizes, the training recipe, the ablations and the presets.

An experiment is one *model* (the reference or an ablation) under one *preset* (``paper`` or ``quick``). The
ablations are configurations of the same network, not copies of it:

=============  ================  ======  ====================================================================
model          features          window  what changes (the paper's Table II)
=============  ================  ======  ====================================================================
reference      ``all``           10      nothing: every relation, 10-frame temporal concatenation
contact        ``contact``       10      spatial relations other than *contact* are zeroed (temporal edges stay)
centroids      ``centroids``     10      no spatial relations; nodes also carry the 3D box centroid (metres)
no-temporal    ``all``           1       a single frame's scene graph, no temporal concatenation
sizes          ``sizes``         10      the released code's centroid variant, which produced the paper's Table II
                                         *centroids* number: no spatial relations; nodes carry the box's three
                                         side lengths (metres) instead of its centroid
=============  ================  ======  ====================================================================

``paper`` is the paper's recipe exactly: 2 × 256 MLPs, 10 processing steps, batches of at most 512, Adam with
learning rate 0.001, up to 3000 iterations with a validation check every 100, the best-validation state kept.
The stopping rule — "training stops when the validation loss starts rising" — is read as: stop after
``patience`` consecutive checks without a new minimum (3 for ``paper``: one noisy rise is not overfitting).
Every batch with more than ``max_batch_edges`` (16 000) edges runs as pieces whose gradients add up to the batch's:
a full batch of 512 ten-frame windows has ≈130 000 edges, too many for memory at paper size and slower at any size
(the measurements are in ``docs/performance.md``). Prediction and validation passes use the same limit; a 1-step
model on symbolic nodes, which holds no per-edge tensor, runs whole batches (``training.piece_edges``).

Beyond the paper (:data:`EXTENDED`, not part of :data:`MODELS`, the default of ``reproduce``), the paper's future
work as models:

=============  ================  ======  ====================================================================
model          features          window  what changes
=============  ================  ======  ====================================================================
table-node     ``all``           10      the scene graphs get the *table* context node (:mod:`bimanual_bench.graphs`)
head-node      ``all``           10      the scene graphs get the subject's *head* context node
long-context   ``all``           10      the reference's graph network, frozen, embeds every frame; a causal GRU
                                         over the whole recording so far scores it (:mod:`baselines.long_context`,
                                         sized by :class:`~baselines.long_context.config.SequenceConfig`)
=============  ================  ======  ====================================================================

The ``paper`` preset gives the long-context model the paper's graph network and a ``SequenceConfig`` at its
defaults (the paper has no sequence model: those sizes are not the paper's and were not measured). In ``quick`` the
GRU has 64 units and trains on windows of at most 256 frames, the cheapest sizes that kept the segmental score (how
they were chosen, and what each extended model costs: ``docs/reproducing.md``).

``quick`` and ``cpu`` are the configurations the steps × latent study (:mod:`baselines.study`, folds 1-2 of
``bimacs-sim-v1``; its table is in ``baselines/README.md``) picked by the **validation** top-1 macro F1 of the
reference within a wall-time budget for the whole ``reproduce`` run (5 models × 6 folds, 2 CPU cores): ``quick``
within 20 minutes (its numbers are in ``docs/reproducing.md``), ``cpu`` within 2 hours (one working session). Both
change only sizes (latent size, steps) and the validation sample count, never the protocol, and both raise the
iteration cap to the paper's 3000 so that the stopping rule, not the cap, ends training. The study rows each preset
comes from, and why: ``docs/reproducing.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass, field

from bimanual_bench.errors import BimanualBenchError
from bimanual_bench.graphs import LEGACY_MIRRORING, MIRRORING, MIRRORINGS, class_count, node_feature_size

from ..long_context.config import SequenceConfig


class ConfigError(BimanualBenchError, ValueError):
    """An unknown model, preset or configuration field."""


_POSITIVE_INTS = ("window", "latent_size", "num_layers", "num_steps", "batch_size", "max_iterations", "eval_every",
                  "patience", "keep_one_in", "predict_batch")  # fmt: skip
_OPTIONAL_POSITIVE_INTS = ("val_samples", "max_batch_edges")


def _check_values(model: ModelConfig, train: TrainConfig) -> None:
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


ABLATIONS: dict[str, dict] = {
    "reference": {"features": "all", "window": 10},
    "contact": {"features": "contact", "window": 10},
    "centroids": {"features": "centroids", "window": 10},
    "sizes": {"features": "sizes", "window": 10},
    "no-temporal": {"features": "all", "window": 1},
}
"""The models of the paper's Table II (with both readings of its centroid row), as feature mode and window of the
same network."""

MODELS: tuple[str, ...] = tuple(ABLATIONS)
"""The paper's models (the default of ``reproduce``)."""

EXTENDED: dict[str, dict] = {
    "table-node": {"features": "all", "window": 10, "table_node": True},
    "head-node": {"features": "all", "window": 10, "head_node": True},
    "long-context": {"features": "all", "window": 10},
    "pyg-gine": {"features": "all", "window": 10, "latent_size": 32, "num_layers": 2, "num_steps": 2},
}
"""Beyond the paper: the reference with a context node, and the causal long-context model (its frame encoder's
graphs: the reference's, so stage 1 of a fold is the reference model of that fold for the same seed)."""

EXTENDED_MODELS: tuple[str, ...] = tuple(EXTENDED)
ALL_MODELS: tuple[str, ...] = MODELS + EXTENDED_MODELS
SEQUENCE_MODELS: frozenset[str] = frozenset({"long-context"})
"""Models trained by :mod:`baselines.long_context` (the others by :mod:`baselines.graph_network.training`)."""
EXTENDED_TRAIN: dict[str, dict] = {"pyg-gine": {"learning_rate": 3e-3}}
"""Training-recipe fields an extended model sets for itself in every preset (before any override): the GINE model
learns at 3x the graph network's rate (at 1e-3 its validation loss was still falling steadily after 250 iterations
on fold 1 of bimacs-sim-v1, too slow for its 6 folds to fit in minutes); the protocol (folds, validation take,
filters, stopping rule, batch size, checks) is the preset's."""
PYG_MODELS: frozenset[str] = frozenset({"pyg-gine"})
"""Models trained by :mod:`baselines.pyg_gine` (PyTorch Geometric, the ``[pyg]`` extra): its sizes are its own
(``latent_size`` units, ``num_layers`` Linear layers per convolution, ``num_steps`` GINEConv layers) in every
preset, sized so that its 6 folds train in minutes on 2 CPU cores."""


@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    model: dict = field(default_factory=dict)
    train: TrainConfig = field(default_factory=TrainConfig)
    sequence: SequenceConfig = field(default_factory=SequenceConfig)


CPU_RECIPE = TrainConfig(max_iterations=3000, eval_every=25, patience=3, val_samples=2048, predict_batch=1024)
"""The training recipe of the ``quick`` and ``cpu`` presets: the paper's, with validation checks every 25 iterations
on 2048 fixed samples (the study's recipe); only the model sizes differ between the two."""

PRESETS: dict[str, Preset] = {
    "paper": Preset(
        "paper",
        "the paper's hyperparameters exactly: 2 x 256 MLPs, 10 steps, Adam 1e-3, batches <= 512, early stopping",
        model={"latent_size": 256, "num_layers": 2, "num_steps": 10},
        train=TrainConfig(),
    ),
    **{
        name: Preset(
            name,
            f"the study's best within {budget} on 2 CPU cores: 2 x {latent} MLPs, 1 step, stopping rule (cap 3000), "
            "2048 validation samples",
            model={"latent_size": latent, "num_layers": 2, "num_steps": 1},
            train=CPU_RECIPE,
            sequence=SequenceConfig(seq_hidden=64, seq_max_frames=256, seq_iterations=300, seq_eval_every=20),
        )
        for name, budget, latent in (("quick", "20 min", 64), ("cpu", "2 hours", 128))
    },
}


def experiment(model_name: str, preset: str = "quick", **overrides) -> ExperimentConfig:
    """The configuration of ``model_name`` (the reference, an ablation or an extended model) under ``preset``.

    ``overrides`` replace fields of the model, training or sequence configuration by name (for tests and
    experiments; a preset's name then no longer describes the run, so the checkpoint records the overrides too).
    Sequence fields (``seq_*``) only apply to the long-context model and are ignored by the others, so one set of
    overrides can serve a whole ``reproduce`` run.
    """
    if model_name not in ABLATIONS and model_name not in EXTENDED:
        raise ConfigError(f"unknown model {model_name!r}; expected one of {list(ALL_MODELS)}")
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; expected one of {list(PRESETS)}")
    p = PRESETS[preset]
    model_fields = {f.name for f in dataclasses.fields(ModelConfig)}
    train_fields = {f.name for f in dataclasses.fields(TrainConfig)}
    sequence_fields = {f.name for f in dataclasses.fields(SequenceConfig)}
    unknown = set(overrides) - model_fields - train_fields - sequence_fields
    if unknown:
        raise ConfigError(f"unknown configuration fields {sorted(unknown)}")
    model = ModelConfig(**{**p.model, **ABLATIONS.get(model_name, EXTENDED.get(model_name))})
    model = dataclasses.replace(model, **{k: v for k, v in overrides.items() if k in model_fields})
    train = dataclasses.replace(p.train, **EXTENDED_TRAIN.get(model_name, {}))
    train = dataclasses.replace(train, **{k: v for k, v in overrides.items() if k in train_fields})
    sequence = None
    if model_name in SEQUENCE_MODELS:
        sequence = dataclasses.replace(p.sequence, **{k: v for k, v in overrides.items() if k in sequence_fields})
        if min(sequence.seq_hidden, sequence.seq_layers, sequence.seq_batch, sequence.seq_max_frames) < 1:
            raise ConfigError(f"seq_hidden, seq_layers, seq_batch and seq_max_frames must be positive: {sequence}")
    _check_values(model, train)
    if model.window < 1 or model.latent_size < 1 or model.num_layers < 1 or model.num_steps < 1:
        raise ConfigError(f"window, latent_size, num_layers and num_steps must be positive: {model}")
    if not 1 <= train.batch_size <= 512:
        raise ConfigError(f"batch_size must be in 1..512 (the paper's maximum), got {train.batch_size}")
    return ExperimentConfig(model_name, preset, model, train, sequence)
