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

    from sb3_uam import model_io

    custom = {"buffer_size": 1} if issubclass(algorithm, OffPolicyAlgorithm) else {}
    # model_io turns a damaged or truncated zip into an error naming the file, not a traceback from inside pickle
    return model_io.load_model(path, algorithm, env=None, device="cpu", custom_objects=custom)


# What a trained agent's state depends on: flying it where any of these differ would feed it silently wrong features.
GEOMETRY_FIELDS = (
    "airspace_size_m",
    "dt",
    "forecast_horizon",
    "history_length",
    "max_tracks",
    "perception_radius",
    "tracking_radius",
    "n_sectors",
    "uav_speed_limit",
)


def check_policy_matches_env(policy: Any, env: gym.Env) -> None:
    """Refuse to fly a trained model in an airspace whose state geometry differs from the one it was trained in.

    Density, target speeds, intent mix and the reward may differ (that is what stress tests vary).
    """
    trained = getattr(getattr(policy, "observation_space", None), "airspace_config", None)
    if trained is None:
        return
    flown = env.unwrapped.config
    for name in GEOMETRY_FIELDS:
        a, b = getattr(trained, name), getattr(flown, name)
        if a != b:
            raise ValueError(
                f"the model was trained with {name}={a} but the environment has {name}={b}: its state would be "
                f"computed with the wrong geometry; fly it with {name}={a} (vary density or target_max_speed instead)"
            )


def make_policy(spec: str, env: gym.Env, algo: str = "d3qn") -> Any:
    """The policy ``spec`` names, ready to fly ``env``: a controller, ``pretrained:NAME`` or a model zip path."""
    if is_controller_name(spec):
        return make_controller(spec, env)
    if spec.startswith(PRETRAINED_PREFIX):
        from sb3_uam.pretrained import load_pretrained

        model = load_pretrained(spec[len(PRETRAINED_PREFIX) :])
    else:
        model = load_model(spec, algo=algo, env=env)
    check_policy_matches_env(model, env)
    return model
