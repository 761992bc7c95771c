"""Wrappers of :class:`~bimanual_bench.env.BimanualActionsEnv`: the left-hand view, and the old temporal-window alias.

The temporal window is the environment's own argument (``gymnasium.make(id, window=10)``,
``BimanualActionsEnv(..., window=10)``): each recording's observations are built once, for that window.
"""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym

from .env import BimanualActionsEnv, check_window, mirror_observation
from .graphs import MIRRORING, check_mirroring


def TemporalWindow(env: gym.Env, frames: int = 10) -> gym.Env:  # noqa: N802 (the name of the wrapper it replaces)
    """Old spelling of the environment's ``window`` argument: ``env`` remade with ``window=frames``.

    Kept so that existing code runs; new code passes the window where it makes the environment
    (``gymnasium.make(id, window=frames)``). It makes a *new* environment through that argument: a bare
    :class:`~bimanual_bench.env.BimanualActionsEnv` from its settings, any other stack (``gymnasium.make``'s,
    wrappers such as :class:`Mirror` included) from its spec. ``env`` must have no window yet (or this one).
    """
    base = env.unwrapped
    if not isinstance(base, BimanualActionsEnv):
        raise TypeError(f"TemporalWindow remakes a BimanualActionsEnv, got {type(base).__name__}")
    frames = check_window(frames)
    if base.window == frames:
        return env
    if base.window != 1:
        raise ValueError(f"the environment already has a temporal window of {base.window} frames")
    if env is base:
        return BimanualActionsEnv(
            base.dataset,
            fold=base.fold,
            split=base.split,
            root=base.root,
            include_boxes=base.include_boxes,
            context=base.context,
            window=frames,
        )
    spec = env.spec  # the stack's: make's options and the wrappers (a deep copy, arguments included)
    if spec is None or base.spec is None:
        raise TypeError(
            f"TemporalWindow cannot remake this {type(env).__name__} stack (it has no spec): "
            f"pass window={frames} where the environment is made"
        )
    # the base's own arguments, passed as make's (not in the spec, which make deep-copies): a given Dataset object
    # stays the same object
    return gym.make(replace(spec, kwargs={}), **{**base.spec.kwargs, "window": frames})


class Mirror(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """The left hand's view (:func:`~bimanual_bench.env.mirror_observation`): the mirror image by default
    (LeftHand/RightHand one-hots and the *left of*/*right of* bits swap, boxes of ``include_boxes`` observations
    reflected in x); ``mirroring="lateral-bits"`` is v1's rule (boxes unchanged).

    The paper's classifier is trained for the right hand and scores the left hand on the mirrored graph. The
    action's row order is unchanged (row 0 = right hand, row 1 = left hand).
    """

    def __init__(self, env: gym.Env, mirroring: str = MIRRORING) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, mirroring=check_mirroring(mirroring))
        gym.ObservationWrapper.__init__(self, env)
        self.mirroring = mirroring

    def observation(self, observation):
        return mirror_observation(observation, mirroring=self.mirroring)
