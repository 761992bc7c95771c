"""The trained graph network as an agent of :func:`bimanual_bench.evaluate` (frame by frame, with latency).

The environment's observation (made with the ``window`` the agent asks for) is the windowed scene graph of the right
hand; the left hand is scored on :func:`bimanual_bench.env.mirror_observation` of it, as in the paper (by the
rule the model was trained with, ``config.model.mirroring``: a v1 checkpoint's is v1's). Both views
become one :class:`~bimanual_bench.graphs.GraphBatch` (``GraphBatch.from_instances``), so the ablations' feature modes
are applied to the observation by the benchmark's own rule (:func:`bimanual_bench.graphs.filter_edges`); ``centroids``
and ``sizes`` ask the environment for the boxes (``include_boxes``) and put their centroids or side lengths, in
metres, on the nodes (:func:`bimanual_bench.graphs.box_features`). A model trained with context nodes
(``table-node``, ``head-node``) asks the environment for the same nodes (``context``).
"""

from __future__ import annotations

import numpy as np
import torch

from bimanual_bench.graphs import BOX_FEATURE_MODES, class_count
from bimanual_bench.torch import BothHandsAgent

from ..experiment import ExperimentConfig
from .model import NUM_ACTIONS, GraphInputs
from .split_weights import resolve_precision


class GraphNetworkAgent(BothHandsAgent):
    """Scores both hands of a frame: the graph for the right hand, the mirrored graph for the left.

    Both hands go through the model as one batch of two graphs, on the split-weight pass (:mod:`.split_weights`) in
    ``precision`` (``"float32"``, ``"bfloat16"`` or ``"auto"``: bfloat16 where the CPU has bfloat16 matrix
    instructions), with the model's weights as they are when the agent is built; ``straightforward=True`` runs the
    literal transcription instead (for speed comparisons).
    """

    def __init__(
        self,
        model,
        config: ExperimentConfig,
        device: str = "cpu",
        *,
        precision: str = "float32",
        straightforward: bool = False,
    ) -> None:
        self.context = tuple(config.model.context)  # the runner builds the environment with these nodes
        self.num_classes = class_count(self.context)
        self.model = model.to(device).eval()
        self.window = config.model.window
        self.features = config.model.features
        self.include_boxes = self.features in BOX_FEATURE_MODES  # the runner then gives the environment's boxes
        self.mirroring = config.model.mirroring  # the left hand's view as in training (a v1 checkpoint: v1's rule)
        self.device = device
        self.dtype = resolve_precision(precision)
        self.straightforward = straightforward
        self._inference = None if straightforward else self.model.inference(self.dtype)
        self.chunk = max(1, config.train.predict_batch // 2)  # frames per forward pass of act_batch (memory only)

    @torch.no_grad()
    def _scores(self, observations) -> np.ndarray:
        batch = self.hand_graphs(observations)
        scores = np.zeros((batch.num_graphs, NUM_ACTIONS), dtype=np.float32)
        has_edges = batch.n_edge > 0
        if has_edges.any():
            inputs = GraphInputs.from_batch(batch, self.device, keep=has_edges)
            logits = self.model(inputs, naive=True)[-1] if self.straightforward else self._inference(inputs)[-1]
            scores[has_edges] = torch.softmax(logits, -1).cpu().numpy()
        return scores.reshape(len(observations), 2, NUM_ACTIONS)

    def act(self, observation, info) -> np.ndarray:
        return self.act_batch([observation], [info])[0]
