"""The agent contract of :func:`bimanual_bench.evaluate`, as typing protocols, and its check.

An agent needs one method, ``act`` (:class:`Agent`); ``batched=True`` also needs ``act_batch`` (:class:`BatchAgent`).
Optional attributes (class attributes are enough) say what the agent asks of the environment, and the runner makes
the environment with them (:class:`AgentSettings`):

- ``window``: frames of temporal context (the environment's ``window``; default 1, the current frame only);
- ``include_boxes``: the nodes also carry their 3D boxes (default False);
- ``context``: the context nodes its graphs need, e.g. ``("table",)`` (default none: the paper's graphs);
- ``reset(recording_key)``: called at every episode start.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .env import check_window
from .graphs import WINDOW, GraphInstance, check_context


@runtime_checkable
class Agent(Protocol):
    """Scores one frame: ``act(observation, info) -> [2, 14]`` (row 0 = right hand, row 1 = left hand; higher =
    more likely), from the environment's observation and ``info`` of that frame."""

    def act(self, observation: GraphInstance, info: dict[str, Any]) -> np.ndarray: ...


@runtime_checkable
class BatchAgent(Agent, Protocol):
    """An :class:`Agent` that also scores a whole episode at once: ``act_batch(observations, infos) -> [T, 2, 14]``,
    the same scores as ``act`` frame by frame (``evaluate(..., batched=True)``)."""

    def act_batch(self, observations: Sequence[GraphInstance], infos: Sequence[dict[str, Any]]) -> np.ndarray: ...


@dataclass(frozen=True)
class AgentSettings:
    """What an agent asks of the environment: its optional attributes, defaults filled in and checked."""

    window: int = WINDOW
    include_boxes: bool = False
    context: tuple[str, ...] = ()


def _methods(protocol: type) -> list[str]:
    """The methods a protocol requires, read from the protocol classes themselves."""
    names: list[str] = []
    for cls in reversed(protocol.__mro__):
        if cls is not Protocol and getattr(cls, "_is_protocol", False):
            names += [n for n, v in vars(cls).items() if callable(v) and not n.startswith("_")]
    return list(dict.fromkeys(names))


def check_agent(agent: object, *, batched: bool = False) -> AgentSettings:
    """Check ``agent`` against :class:`Agent` (:class:`BatchAgent` if ``batched``): every method the protocol
    declares must be there and callable; then read its settings.

    Raises ``TypeError`` naming the missing method or the mistyped attribute (``ValueError`` for a bad value).
    """
    name = type(agent).__name__
    protocol = BatchAgent if batched else Agent
    missing = [m for m in _methods(protocol) if not callable(getattr(agent, m, None))]
    if missing:
        needs = " and ".join(f"{m}()" for m in missing)
        raise TypeError(
            f"{name} does not implement the {protocol.__name__} protocol: it has no {needs} method "
            f"(an agent needs act(observation, info) -> scores[2, 14]"
            f"{'; batched=True also needs act_batch(observations, infos) -> scores[T, 2, 14]' if batched else ''})"
        )
    if hasattr(agent, "reset") and not callable(agent.reset):
        raise TypeError(f"{name}.reset must be a method reset(recording_key), got {type(agent.reset).__name__}")
    try:
        window = check_window(getattr(agent, "window", WINDOW))
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"{name}.window: {exc}") from None
    include_boxes = getattr(agent, "include_boxes", False)
    if not isinstance(include_boxes, bool | np.bool_):
        raise TypeError(f"{name}.include_boxes must be True or False, got {include_boxes!r}")
    context = getattr(agent, "context", ())
    try:
        context = check_context(context)
    except TypeError:
        raise TypeError(f"{name}.context must be a sequence of context node names, got {context!r}") from None
    except ValueError as exc:
        raise ValueError(f"{name}.context: {exc}") from None
    return AgentSettings(window=window, include_boxes=bool(include_boxes), context=context)


__all__ = ["Agent", "AgentSettings", "BatchAgent", "check_agent"]
