"""rl-zoo3's ExperimentManager with what sb3-uam needs: extractor classes by name, sampled ``policy_kwargs`` merged
into the configured ones, validation seeds for evaluation, and RDB storages with heartbeat and retry."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any
from unittest import mock

import gymnasium as gym
import optuna
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER
from rl_zoo3.utils import get_class_by_name
from stable_baselines3.common.vec_env import VecEnv

from sb3_uam.evaluation.runner import VALIDATION_SEED
from sb3_uam.zoo.registry import register
from sb3_uam.zoo.sampler import keeping_policy_kwargs, merge_policy_kwargs
from sb3_uam.zoo.seeding import EpisodeSeeds, restart_seeds_on_reset
from sb3_uam.zoo.storage import GRACE_PERIOD_S, HEARTBEAT_INTERVAL_S, MAX_RETRY, make_storage


def _chain(first: Callable[[gym.Env], gym.Env] | None, second: Callable[[gym.Env], gym.Env]) -> Callable[[gym.Env], gym.Env]:
    def wrap(env: gym.Env) -> gym.Env:
        return second(first(env) if first is not None else env)

    return wrap


class UAMExperimentManager(ExperimentManager):
    """``rl_zoo3.exp_manager.ExperimentManager``, all its arguments unchanged, plus:

    :param heartbeat_interval: [s] Optuna heartbeat of a running trial on an RDB ``storage``
    :param grace_period: [s] a trial without a heartbeat this long is failed and retried by the next worker
    :param max_retry: retries of such a trial, with the same parameters (``None``: no limit)
    :param validation_seed: evaluation episodes (EvalCallback, tuning) use seeds from here, one per episode,
        the same at every evaluation; reported flight tests start at 0
    """

    def __init__(
        self,
        *args: Any,
        heartbeat_interval: int = HEARTBEAT_INTERVAL_S,
        grace_period: int = GRACE_PERIOD_S,
        max_retry: int | None = MAX_RETRY,
        validation_seed: int = VALIDATION_SEED,
        **kwargs: Any,
    ) -> None:
        register()
        super().__init__(*args, **kwargs)
        self.heartbeat_interval = heartbeat_interval
        self.grace_period = grace_period
        self.max_retry = max_retry
        self.validation_seed = validation_seed
        self._trial_policy_kwargs: dict[str, Any] = {}

    # ---- hyperparameters -------------------------------------------------------------------------------------
    def load_trial(self, storage: str, study_name: str, trial_id: int | None = None, convert: bool = True) -> dict[str, Any]:
        params = super().load_trial(storage, study_name, trial_id, convert)
        if convert and isinstance(params.get("policy_kwargs"), dict):
            # merged into the configured policy_kwargs in read_hyperparameters, not put in their place
            self._trial_policy_kwargs = params.pop("policy_kwargs")
        return params

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        hyperparams, saved_hyperparams = super().read_hyperparameters()
        overridden = self.custom_hyperparams is not None and "policy_kwargs" in self.custom_hyperparams
        if self._trial_policy_kwargs and not overridden:
            base = hyperparams.get("policy_kwargs", {})
            if isinstance(base, str):
                # still rl-zoo3's string form: stay a string so that config.yml records the expression
                merged: str | dict[str, Any] = f"dict({base}, **{self._trial_policy_kwargs!r})"
            else:
                merged = merge_policy_kwargs(base, self._trial_policy_kwargs)
            hyperparams["policy_kwargs"] = saved_hyperparams["policy_kwargs"] = merged
        return hyperparams, saved_hyperparams

    def _preprocess_hyperparams(self, hyperparams: dict[str, Any]):  # type: ignore[override]
        hyperparams, env_wrapper, callbacks, vec_env_wrapper = super()._preprocess_hyperparams(hyperparams)
        policy_kwargs = hyperparams.get("policy_kwargs")
        if isinstance(policy_kwargs, dict) and isinstance(policy_kwargs.get("features_extractor_class"), str):
            # the yml names the extractor by its dotted path: rl-zoo3's eval namespace does not know sb3_uam
            policy_kwargs = dict(policy_kwargs)
            policy_kwargs["features_extractor_class"] = get_class_by_name(policy_kwargs["features_extractor_class"])
            hyperparams["policy_kwargs"] = policy_kwargs
        return hyperparams, env_wrapper, callbacks, vec_env_wrapper

    # ---- environments -------------------------------------------------------------------------------------
    def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False) -> VecEnv:
        if not eval_env:
            return super().create_envs(n_envs, eval_env=eval_env, no_log=no_log)
        env_wrapper = self.env_wrapper
        self.env_wrapper = _chain(env_wrapper, functools.partial(EpisodeSeeds, stride=n_envs))
        try:
            env = super().create_envs(n_envs, eval_env=True, no_log=no_log)
        finally:
            self.env_wrapper = env_wrapper
        return restart_seeds_on_reset(env, self.validation_seed)

    # ---- tuning --------------------------------------------------------------------------------------------
    def hyperparameters_optimization(self) -> None:
        create_study = optuna.create_study

        def create_study_with_storage(*args: Any, **kwargs: Any) -> optuna.Study:
            kwargs["storage"] = make_storage(kwargs.get("storage"), self.heartbeat_interval, self.grace_period, self.max_retry)
            return create_study(*args, **kwargs)

        sampler = keeping_policy_kwargs(HYPERPARAMS_SAMPLER[self.algo], self._hyperparams.get("policy_kwargs"))
        # rl-zoo3 calls optuna.create_study(storage=<the --storage string>) and HYPERPARAMS_SAMPLER[algo] inside
        with (
            mock.patch.object(optuna, "create_study", create_study_with_storage),
            mock.patch.dict(HYPERPARAMS_SAMPLER, {self.algo: sampler}),
        ):
            super().hyperparameters_optimization()
