"""Validation seeds for rl-zoo3's evaluation envs (agent selection and tuning), apart from the reported ones."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from stable_baselines3.common.vec_env import VecEnv


class EpisodeSeeds(gym.Wrapper):
    """Seeds every episode: a reset without a seed uses the previous episode's seed + ``stride``.

    Args:
        env: the environment.
        stride: seed step between consecutive episodes (the number of envs in the VecEnv, so that env ``i``
            of ``n`` runs seeds ``s + i, s + i + n, ...`` and no two envs share one).
    """

    def __init__(self, env: gym.Env, stride: int = 1) -> None:
        super().__init__(env)
        self.stride = stride
        self._next_seed: int | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        if seed is None:
            seed = self._next_seed
        if seed is not None:
            self._next_seed = seed + self.stride
        return self.env.reset(seed=seed, options=options)


def restart_seeds_on_reset(venv: VecEnv, first_seed: int) -> VecEnv:
    """Make every ``venv.reset()`` (one per evaluation) restart the episode seeds at ``first_seed``.

    Each evaluation then flies the same episodes, seeds ``first_seed, first_seed + 1, ...`` (with
    ``EpisodeSeeds`` inside). The innermost VecEnv's ``reset`` is replaced in place rather than wrapped, so the
    wrapper stack stays the training env's: EvalCallback syncs VecNormalize by walking both stacks in lockstep.
    """
    base = venv.unwrapped
    reset = base.reset

    def reset_at_first_seed():
        base.seed(first_seed)
        return reset()

    base.reset = reset_at_first_seed  # type: ignore[method-assign]
    return venv
