"""The trained long-context model as an online agent of :func:`bimanual_bench.evaluate`: one frame at a time.

Each step embeds the observation (the right hand's windowed scene graph) and its mirrored view (the left hand's),
advances both hands' GRU states by one frame and scores the frame: nothing of later frames is used. The state is
cleared at every episode start (``reset``, or an observation of frame 0). ``act_batch`` runs a whole episode at once
and gives the same scores.
"""

from __future__ import annotations

import numpy as np
import torch

from baselines.experiment import ExperimentConfig
from baselines.graph_network.model import GraphInputs
from bimanual_bench.env import both_hands
from bimanual_bench.vocab import NUM_ACTIONS

from .model import LongContextModel


class LongContextAgent:
    """Scores both hands of each frame from the frames seen so far (see the module docstring)."""

    def __init__(self, model: LongContextModel, config: ExperimentConfig, device: str = "cpu") -> None:
        if config.model.features != "all" or config.model.context:
            raise ValueError(
                f"the agent reads the environment's plain scene graphs; {config.model_name!r} uses features="
                f"{config.model.features!r} with context nodes {list(config.model.context)}"
            )
        self.model = model.to(device).eval()
        self.window = config.model.window
        self.mirroring = config.model.mirroring  # the rule of its training graphs (boxless here: both rules agree)
        self.device = device
        self.chunk = max(1, config.train.predict_batch // 2)  # frames per encoder pass of act_batch (memory only)
        self._state: torch.Tensor | None = None
        self._key: str | None = None

    def reset(self, recording_key: str | None = None) -> None:
        """Forget the previous frames (a new episode)."""
        self._state, self._key = None, recording_key

    def _embed(self, observations) -> torch.Tensor:
        inputs = GraphInputs.from_batch(both_hands(observations, mirroring=self.mirroring), self.device)
        return self.model.embed(inputs).reshape(len(observations), 2, -1)  # [T, 2 hands, E]

    @torch.no_grad()
    def act(self, observation, info) -> np.ndarray:
        if info.get("frame") == 0 or info.get("recording", self._key) != self._key:
            self.reset(info.get("recording"))
        logits, self._state = self.model.step(self._embed([observation])[0], self._state)
        return torch.softmax(logits, dim=-1).cpu().numpy()

    @torch.no_grad()
    def act_batch(self, observations, infos) -> np.ndarray:
        """A whole episode from its first frame: ``[T, 2, 14]``."""
        if not observations:
            return np.zeros((0, 2, NUM_ACTIONS), dtype=np.float32)
        parts = [self._embed(observations[i : i + self.chunk]) for i in range(0, len(observations), self.chunk)]
        logits, _ = self.model(torch.cat(parts))
        self.reset()
        return torch.softmax(logits, dim=-1).cpu().numpy()
