"""Turn a policy name into something with ``predict()``: a controller, a saved model, or a shipped agent."""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym

from sb3_uam.controllers import is_controller_name, make_controller

PRETRAINED_PREFIX = "pretrained:"


def load_model(path: str, algo: str = "d3qn", env: gym.Env | None = None) -> Any:
    """Load a saved SB3 model (``algo`` one of ``d3qn`` or Stable-Baselines3's and sb3-contrib's algorithm names).

    The replay buffer is not loaded: evaluation only needs the policy.
    """
    if not os.path.isfile(path) and not os.path.isfile(path + ".zip"):
        raise ValueError(f"policy {path!r} is neither a controller name, pretrained:NAME, nor an existing model file")
    algo = algo.lower()
    if algo == "d3qn":
        from sb3_uam.d3qn import D3QN as algorithm
    else:
        import sb3_contrib
        import stable_baselines3

        algorithm = getattr(stable_baselines3, algo.upper(), None) or getattr(sb3_contrib, algo.upper(), None)
        if algorithm is None:
            raise ValueError(f"algo must be d3qn or an SB3 / sb3-contrib algorithm name (dqn, ppo, qrdqn, ...), got {algo!r}")
    # buffer_size=1: a DQN-family model would otherwise allocate its full replay buffer just to fly
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    custom = {"buffer_size": 1} if issubclass(algorithm, OffPolicyAlgorithm) else {}
    return algorithm.load(path, env=None, device="cpu", custom_objects=custom)


def make_policy(spec: str, env: gym.Env, algo: str = "d3qn") -> Any:
    """The policy ``spec`` names, ready to fly ``env``: a controller, ``pretrained:NAME`` or a model zip path."""
    if is_controller_name(spec):
        return make_controller(spec, env)
    if spec.startswith(PRETRAINED_PREFIX):
        from sb3_uam.pretrained import load_pretrained

        return load_pretrained(spec[len(PRETRAINED_PREFIX) :])
    return load_model(spec, algo=algo, env=env)
