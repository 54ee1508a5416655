"""Optuna search space for D3QN, in rl-zoo3's sampler / converter form."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import optuna

BUFFER_SIZES = (20_000, 50_000, 100_000, 200_000)  # [transitions] a UAM-v0 transition is ~8 kB (tracks, twice)
NET_WIDTHS = (64, 128, 256, 512)  # [units] per hidden layer


def convert_d3qn_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Trial parameters -> D3QN keyword arguments (rl-zoo3's ``HYPERPARAMS_CONVERTER`` role, used by ``--trial-id``).

    Only ``net_arch`` goes into ``policy_kwargs``; the manager merges it into the configured ``policy_kwargs``
    so that the features extractor and its options survive.
    """
    hyperparams = dict(sampled_params)
    hyperparams["gamma"] = 1.0 - hyperparams.pop("one_minus_gamma")
    hyperparams["batch_size"] = 2 ** hyperparams.pop("batch_size_pow")
    width, depth = hyperparams.pop("net_width"), hyperparams.pop("net_depth")
    hyperparams["policy_kwargs"] = {"net_arch": [width] * depth}
    return hyperparams


def sample_d3qn_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Sample D3QN hyperparameters (rl-zoo3's ``HYPERPARAMS_SAMPLER`` signature; the last three are unused)."""
    sampled = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 2e-3, log=True),
        "batch_size_pow": trial.suggest_int("batch_size_pow", 5, 9),  # 32 .. 512
        "buffer_size": trial.suggest_categorical("buffer_size", BUFFER_SIZES),
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 1e-3, 0.05, log=True),
        "exploration_fraction": trial.suggest_float("exploration_fraction", 0.05, 0.5),
        "exploration_final_eps": trial.suggest_float("exploration_final_eps", 0.0, 0.2),
        "target_update_interval": trial.suggest_int("target_update_interval", 100, 20_000, log=True),
        "train_freq": trial.suggest_int("train_freq", 1, 16, log=True),
        "gradient_steps": trial.suggest_int("gradient_steps", 1, 4),
        "net_width": trial.suggest_categorical("net_width", NET_WIDTHS),
        "net_depth": trial.suggest_int("net_depth", 1, 3),
    }
    hyperparams = convert_d3qn_params(sampled)
    # rl-zoo3's report shows these beside the raw parameters
    trial.set_user_attr("gamma", hyperparams["gamma"])
    trial.set_user_attr("batch_size", hyperparams["batch_size"])
    trial.set_user_attr("net_arch", hyperparams["policy_kwargs"]["net_arch"])
    return hyperparams


def merge_policy_kwargs(base: dict[str, Any] | None, update: dict[str, Any] | None) -> dict[str, Any]:
    """``base`` with ``update``'s keys on top, one level deep into ``features_extractor_kwargs``."""
    merged = {**(base or {}), **(update or {})}
    if base and update and "features_extractor_kwargs" in base and "features_extractor_kwargs" in update:
        merged["features_extractor_kwargs"] = {**base["features_extractor_kwargs"], **update["features_extractor_kwargs"]}
    return merged


def keeping_policy_kwargs(sampler: Callable[..., dict[str, Any]], base: dict[str, Any] | None) -> Callable[..., dict[str, Any]]:
    """Wrap an rl-zoo3 sampler so that its ``policy_kwargs`` update ``base`` instead of replacing it.

    rl-zoo3's objective does ``kwargs.update(sampled)``: a sampled ``policy_kwargs`` holding ``net_arch`` alone
    would drop the configured features extractor.
    """

    def sample(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
        sampled = sampler(trial, n_actions, n_envs, additional_args)
        if "policy_kwargs" in sampled:
            sampled = {**sampled, "policy_kwargs": merge_policy_kwargs(base, sampled["policy_kwargs"])}
        return sampled

    return sample
