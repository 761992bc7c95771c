"""The paper's classifier (encode-process-decode graph network): model, training, prediction, agent, checkpoints.

Its configurations (the reference, the ablations, the context-node models) are in :mod:`baselines.registry`, the
presets in :mod:`baselines.presets`.

Typical use::

    import bimanual_bench
    from baselines.graph_network import train, predict
    from baselines.registry import experiment

    dataset = bimanual_bench.load_dataset("bimacs-sim-mini-v2")
    config = experiment("reference", "quick")
    fold = dataset.fold(1)
    result = train(dataset, fold, config, seed=1)        # reads fold.train and fold.validation only
    scores = predict(result.model, dataset, fold.test, config)   # key -> [T, 2, 14]
"""

from ..experiment import ConfigError, ExperimentConfig, ModelConfig, TrainConfig
from .checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from .model import EncodeProcessDecode, GraphInputs, count_parameters, mlp, step_losses, training_loss
from .training import Samples, TrainResult, build_model, hand_samples, keep_one_in, make_batch, predict, train

__all__ = [
    "CheckpointError",
    "ConfigError",
    "EncodeProcessDecode",
    "ExperimentConfig",
    "GraphInputs",
    "ModelConfig",
    "Samples",
    "TrainConfig",
    "TrainResult",
    "build_model",
    "count_parameters",
    "hand_samples",
    "keep_one_in",
    "load_checkpoint",
    "make_batch",
    "mlp",
    "predict",
    "save_checkpoint",
    "step_losses",
    "train",
    "training_loss",
]
