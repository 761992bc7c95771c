"""Any baseline's checkpoint, whatever its model family: the loader the commands and the submission use.

:func:`baselines.graph_network.load_checkpoint` checks a checkpoint and loads its weights into a graph network; the
long-context model is built on the graph network, so the choice between the two lives here, above both packages.
"""

from __future__ import annotations

from pathlib import Path

import torch

from .graph_network import checkpoint as graph_network_checkpoint
from .graph_network.config import PYG_MODELS, ExperimentConfig
from .graph_network.training import build_model
from .long_context.model import build_model as build_sequence_model


def build_any(config: ExperimentConfig) -> torch.nn.Module:
    """The untrained model of ``config``: the PyG model (``pyg-gine``), the long-context model if it has a sequence
    stage, else the graph network."""
    if config.model_name in PYG_MODELS:
        from .pyg_gine import build_model as build_pyg_model

        return build_pyg_model(config)
    return build_sequence_model(config) if config.sequence is not None else build_model(config)


def load_checkpoint(directory: str | Path, **expected) -> tuple[torch.nn.Module, dict]:
    """``(model, meta)`` of any baseline's checkpoint folder; ``expected`` as for the graph network's loader."""
    return graph_network_checkpoint.load_checkpoint(directory, build=build_any, **expected)
