"""What every non-learning controller shares: SB3's ``predict()`` signature over one environment."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


class Controller:
    """A policy with Stable-Baselines3's ``predict(obs, state, episode_start, deterministic)`` signature.

    Controllers that need the simulator's state (the planners read the UAV's own navigation state and the
    oracle the true target motion) are bound to one environment; pass a batch of one observation or a
    single observation.

    :param env: the ``UAM-v0`` environment (wrapped or not) the controller flies
    """

    def __init__(self, env: gym.Env | None = None) -> None:
        self.env = env.unwrapped if env is not None else None

    def act(self, obs: dict[str, np.ndarray]) -> int:
        """The action for one (unbatched) observation."""
        raise NotImplementedError

    def predict(
        self,
        observation: dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3-style prediction: returns ``(action, state)``; batched observations give a batch of actions."""
        batched = observation["ego"].ndim == 2
        if not batched:
            return np.asarray(self.act(observation)), state
        actions = [self.act({key: value[i] for key, value in observation.items()}) for i in range(len(observation["ego"]))]
        if len(actions) > 1 and self.env is not None:
            raise ValueError("a controller bound to one environment takes a batch of one observation only")
        return np.asarray(actions), state

    def _require_env(self) -> Any:
        if self.env is None:
            raise ValueError(f"{type(self).__name__} reads the simulator's state: construct it with env=...")
        return self.env
