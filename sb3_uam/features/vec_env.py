"""Forecast once per transition: a ``VecEnvWrapper`` that adds the forecast sector state to the observations.

:class:`ForecastSectorsVecEnv` runs the frozen forecaster once per vectorised step, on the valid tracks of all
environments (and of the terminal observations of those that just ended) in one batch, and adds the result under
``forecast_sectors``. SB3's ``DictReplayBuffer`` stores that key with each transition, so training batches read
the forecast instead of running the forecaster again, and :class:`~sb3_uam.features.FusedSectorExtractor` uses
the key whenever it is present.
"""

from __future__ import annotations

import copy
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper
from torch import nn

from sb3_uam.envs.uam_env import UAMObservationSpace
from sb3_uam.features.extractor import (
    FORECAST_KEY,
    NO_FORECASTER,
    FusedSectorExtractor,
    SectorGeometry,
    compute_forecast_sectors,
    resolve_forecaster,
    resolve_geometry,
)
from sb3_uam.prediction.inference import ModuleRunner, final_position_runner

_INPUT_KEYS = ("ego", "tracks", "track_mask", "forecast_edge")


class ForecastSectorsVecEnv(VecEnvWrapper):
    """Adds ``forecast_sectors`` (n,) in [0, 1] to every observation of a ``UAM-v0`` vec env.

    Its observation space is the wrapped one plus ``forecast_sectors: Box(0, 1, (n,))``, still carrying the
    airspace config. Terminal observations (``info["terminal_observation"]``) get the key too, computed in the same
    forecaster call, because the replay buffer stores them as next observations.

    :param venv: vectorised ``UAM-v0`` environments
    :param forecaster: a forecaster name of :mod:`sb3_uam.prediction` or a ``Forecaster`` module (copied, on CPU)
    :param fast: run the forecaster through :func:`~sb3_uam.prediction.inference.final_position_runner` (GLPPM's
        compiled path, equal to the module to float32 rounding; other learned forecasters as a TorchScript trace,
        bit for bit); ``False`` calls the module itself
    """

    def __init__(self, venv: VecEnv, forecaster: str | nn.Module = "glppm", fast: bool = True) -> None:
        base = venv.observation_space
        config = getattr(base, "airspace_config", None)
        if not isinstance(base, spaces.Dict) or config is None:
            raise ValueError("ForecastSectorsVecEnv needs the Dict observation space of UAM-v0 (one carrying airspace_config)")
        if FORECAST_KEY in base.spaces:
            raise ValueError(f"the observations already hold {FORECAST_KEY!r}: the wrapper is applied twice")
        self.geometry: SectorGeometry = resolve_geometry(base, {})
        module = resolve_forecaster(forecaster, self.geometry)
        if module is None:
            raise ValueError("ForecastSectorsVecEnv needs a forecaster, got 'none'")
        self.forecaster = module.cpu()
        # what runs per step: at ~25 tracks the cost is per operator, so the fast runner does the same with fewer
        self._runner = final_position_runner(self.forecaster) if fast else ModuleRunner(self.forecaster, trace=False)
        n = self.geometry.n_sectors
        observation_space = UAMObservationSpace(config, {**base.spaces, FORECAST_KEY: spaces.Box(0.0, 1.0, (n,), np.float32)})
        super().__init__(venv, observation_space=observation_space)

    def _forecast(self, batch: dict[str, np.ndarray]) -> np.ndarray:
        return compute_forecast_sectors(self._runner, **{key: batch[key] for key in _INPUT_KEYS}, geometry=self.geometry)

    def reset(self) -> dict[str, np.ndarray]:
        obs = self.venv.reset()
        obs[FORECAST_KEY] = self._forecast(obs)
        return obs

    def step_wait(self) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rewards, dones, infos = self.venv.step_wait()
        ended = [i for i, info in enumerate(infos) if info.get("terminal_observation") is not None]
        batch = {key: obs[key] for key in _INPUT_KEYS}
        if ended:
            # the terminal observations ride in the same forecaster call as the new ones
            batch = {
                key: np.concatenate([obs[key], np.stack([infos[i]["terminal_observation"][key] for i in ended])])
                for key in _INPUT_KEYS
            }
        forecast = self._forecast(batch)
        obs[FORECAST_KEY] = forecast[: self.num_envs]
        for j, i in enumerate(ended):
            infos[i]["terminal_observation"][FORECAST_KEY] = forecast[self.num_envs + j]
        return obs, rewards, dones, infos


def _extractor_of(model: Any) -> FusedSectorExtractor | None:
    extractor = getattr(getattr(model, "policy", model), "features_extractor", None)
    if extractor is None:  # DQN-family policies keep it on the Q-network
        extractor = getattr(getattr(getattr(model, "policy", model), "q_net", None), "features_extractor", None)
    return extractor if isinstance(extractor, FusedSectorExtractor) else None


def wrap_env_for(model: Any, env: gym.Env | VecEnv) -> VecEnv:
    """``env`` as the vec env ``model`` was trained on: with ``forecast_sectors`` when its space has that key.

    The wrapper uses a CPU copy of the model's own forecaster (the one saved in its zip), so it needs no weights file.
    A raw single ``UAM-v0`` works too without this helper: the extractor then computes the forecast itself.
    """
    venv = env if isinstance(env, VecEnv) else DummyVecEnv([lambda: env])
    if FORECAST_KEY not in getattr(model.observation_space, "spaces", {}) or FORECAST_KEY in venv.observation_space.spaces:
        return venv
    extractor = _extractor_of(model)
    if extractor is None or extractor.forecaster is None:
        raise ValueError("the model's observations hold forecast_sectors but its policy has no FusedSectorExtractor forecaster")
    return ForecastSectorsVecEnv(venv, copy.deepcopy(extractor.forecaster).cpu())


def make_uam_vec_env(
    n_envs: int = 4,
    forecaster: str | nn.Module | None = "glppm",
    env_kwargs: dict[str, Any] | None = None,
    seed: int | None = None,
    vec_env_cls: type[VecEnv] | None = None,
    **make_vec_env_kwargs: Any,
) -> VecEnv:
    """Vectorised ``UAM-v0`` environments (each in a ``Monitor``) for training with :class:`FusedSectorExtractor`.

    Args:
        n_envs: number of environments.
        forecaster: what computes the observations' ``forecast_sectors`` (once per step, batched over the
            environments): a name of :mod:`sb3_uam.prediction`, a ``Forecaster`` module, or ``"none"``/None for
            no forecast key (the ``"current"`` state). Use the same as the extractor's. The reward's own forecaster
            is a separate choice: ``env_kwargs={"forecaster": ...}``.
        env_kwargs: keyword arguments of ``UAMEnv`` (airspace parameters, the reward's ``forecaster``).
        seed: seed of the first environment (the others get ``seed + i``).
        vec_env_cls: ``DummyVecEnv`` (default) or ``SubprocVecEnv``.
        **make_vec_env_kwargs: passed on to :func:`stable_baselines3.common.env_util.make_vec_env`.
    """
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_uam.envs import ENV_ID, register_envs

    register_envs()
    venv = make_vec_env(ENV_ID, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs, vec_env_cls=vec_env_cls, **make_vec_env_kwargs)
    if forecaster is None or (isinstance(forecaster, str) and forecaster.lower() == NO_FORECASTER):
        return venv
    return ForecastSectorsVecEnv(venv, forecaster)
