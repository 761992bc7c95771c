"""The long-context model: a frame encoder (the paper's graph network) under a causal GRU over the recording so far.

- Frame encoder: :class:`baselines.graph_network.EncodeProcessDecode`, used through its public interface only (its
  internals are being optimised elsewhere). A frame's *embedding* is the global latent that the graph network's
  output layer reads (the decoder's output, ``latent_size`` wide). The encoder here is the same network built with
  ``num_actions = latent_size`` and an identity output layer, loaded with a trained graph network's weights
  (:meth:`LongContextModel.load_frame_model`), so its "logits" are that latent. A ``forward(..., latent=True)`` (or
  ``embed``) method on ``EncodeProcessDecode`` would make the identity layer unnecessary.
- Sequence model: a GRU over the embeddings of one hand's frames, oldest first, from the recording's first frame;
  frame ``t``'s logits are a linear map of ``[h_t, e_t]`` (the GRU state and the frame's own embedding). It is
  causal by construction: ``h_t`` depends on frames ``0..t`` only, so running it frame by frame (:meth:`step`)
  gives what running it over a whole recording gives (:meth:`forward`).
"""

from __future__ import annotations

import torch
from torch import nn

from baselines.experiment import ExperimentConfig
from baselines.graph_network.model import NUM_ACTIONS, EncodeProcessDecode, GraphInputs


class LongContextModel(nn.Module):
    """Frozen frame encoder + causal GRU + linear read-out; see the module docstring."""

    def __init__(
        self,
        node_size: int = 16,
        *,
        latent_size: int = 256,
        num_layers: int = 2,
        num_steps: int = 10,
        hidden_size: int = 128,
        gru_layers: int = 1,
    ) -> None:
        super().__init__()
        self.embedding_size = latent_size
        self.encoder = EncodeProcessDecode(
            node_size, latent_size=latent_size, num_layers=num_layers, num_steps=num_steps, num_actions=latent_size
        )
        with torch.no_grad():
            self.encoder.output.weight.copy_(torch.eye(latent_size))
            self.encoder.output.bias.zero_()
        self.encoder.requires_grad_(False)
        self.gru = nn.GRU(latent_size, hidden_size, num_layers=gru_layers)
        self.head = nn.Linear(hidden_size + latent_size, NUM_ACTIONS)

    def load_frame_model(self, frame_model: EncodeProcessDecode) -> None:
        """Take a trained graph network's weights for the encoder (all but its output layer)."""
        state = {k: v for k, v in frame_model.state_dict().items() if not k.startswith("output.")}
        missing, unexpected = self.encoder.load_state_dict(state, strict=False)
        if unexpected or any(not k.startswith("output.") for k in missing):
            raise ValueError(f"frame model does not fit the encoder: missing {missing}, unexpected {unexpected}")

    def train(self, mode: bool = True) -> LongContextModel:
        """Train mode for the sequence model; the frozen encoder stays in eval mode."""
        super().train(mode)
        self.encoder.eval()
        return self

    @torch.no_grad()
    def embed(self, inputs: GraphInputs, dtype: torch.dtype | None = None) -> torch.Tensor:
        """Frame embeddings ``[B, latent_size]`` (float32) of a batch of graphs: the encoder's last global latent.

        ``dtype`` (e.g. bfloat16) asks the graph network for its reduced-precision inference path, where it has one.
        """
        if dtype is None or dtype == torch.float32:
            return self.encoder(inputs, steps_out="last")[-1]
        return self.encoder(inputs, steps_out="last", dtype=dtype)[-1].float()

    def forward(self, embeddings: torch.Tensor, state: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Logits ``[T, B, 14]`` of sequences of embeddings ``[T, B, E]`` (time first), and the final GRU state."""
        hidden, state = self.gru(embeddings, state)
        return self.head(torch.cat([hidden, embeddings], dim=-1)), state

    def step(self, embedding: torch.Tensor, state: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """One frame: logits ``[B, 14]`` from embeddings ``[B, E]`` and the previous state (None at frame 0)."""
        logits, state = self(embedding[None], state)
        return logits[0], state


def build_model(config: ExperimentConfig) -> LongContextModel:
    """A fresh long-context model for ``config`` (its ``model`` sizes the encoder, its ``sequence`` the GRU); also
    what a checkpoint's weights load into."""
    if config.sequence is None:
        raise ValueError(f"{config.model_name!r} has no sequence configuration (not a long-context model)")
    m, s = config.model, config.sequence
    return LongContextModel(
        m.node_size,
        latent_size=m.latent_size,
        num_layers=m.num_layers,
        num_steps=m.num_steps,
        hidden_size=s.seq_hidden,
        gru_layers=s.seq_layers,
    )
