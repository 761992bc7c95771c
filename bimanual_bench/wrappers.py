"""Wrappers of :class:`~bimanual_bench.env.BimanualActionsEnv`: the paper's temporal window and the left-hand view."""

from __future__ import annotations

import gymnasium as gym

from .env import BimanualActionsEnv, mirror_observation


class TemporalWindow(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Observe the paper's temporal concatenation: the current frame's graph plus up to ``frames - 1`` earlier ones.

    The frames form one disjoint-union graph (oldest first) with temporal edges linking each instance to itself one
    frame earlier (current → past). The wrapper configures the base environment's observation builder, so it
    composes with :class:`Mirror` in either order.
    """

    def __init__(self, env: gym.Env, frames: int = 10) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, frames=frames)  # so that ``env.spec.make()`` recreates it
        gym.Wrapper.__init__(self, env)
        base = env.unwrapped
        if not isinstance(base, BimanualActionsEnv):
            raise TypeError(f"TemporalWindow wraps a BimanualActionsEnv, got {type(base).__name__}")
        if frames < 1:
            raise ValueError(f"frames must be at least 1, got {frames}")
        if base.window not in (1, frames):
            raise ValueError(f"the environment already has a temporal window of {base.window} frames")
        base.window = frames
        self.frames = frames


class Mirror(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """The left hand's view: LeftHand/RightHand one-hots and the *left of*/*right of* bits swap.

    The paper's classifier is trained for the right hand and scores the left hand on the mirrored graph. The
    action's row order is unchanged (row 0 = right hand, row 1 = left hand).
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)

    def observation(self, observation):
        return mirror_observation(observation)
