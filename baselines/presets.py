"""The presets: the training recipe and model sizes a run uses (``paper``, ``quick``, ``cpu``).

A preset sets the graph network's sizes and the recipe of every model; a model's own fields (its spec in
:mod:`baselines.registry`) go over them. :func:`baselines.registry.experiment` makes one model under one preset.

``paper`` is the paper's recipe exactly: 2 × 256 MLPs, 10 processing steps, batches of at most 512, Adam with
learning rate 0.001, up to 3000 iterations with a validation check every 100, the best-validation state kept.
The stopping rule — "training stops when the validation loss starts rising" — is read as: stop after
``patience`` consecutive checks without a new minimum (3 for ``paper``: one noisy rise is not overfitting).
Every batch with more than ``max_batch_edges`` (16 000) edges runs as pieces whose gradients add up to the batch's:
a full batch of 512 ten-frame windows has ≈130 000 edges, too many for memory at paper size and slower at any size
(the measurements are in ``docs/performance.md``). Prediction and validation passes use the same limit; a 1-step
model on symbolic nodes, which holds no per-edge tensor, runs whole batches (``training.piece_edges``).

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

from dataclasses import dataclass, field

from .experiment import SequenceConfig, TrainConfig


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
