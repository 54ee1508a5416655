"""Where this package's rl-zoo3 hyperparameter files live, and the ablation entries derived from ``d3qn.yml``."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml

# sb3_uam/hyperparams is the packaged copy; in a checkout it is a link to the repository's hyperparams/
HYPERPARAMS_DIR = Path(__file__).resolve().parent.parent / "hyperparams"
DEFAULT_ALGO = "d3qn"
CONFIG_SUFFIXES = (".yml", ".yaml", ".py")


def config_path(name: str = DEFAULT_ALGO) -> Path:
    """The packaged hyperparameter file called ``name`` (``"d3qn"``, ``"d3qn_agent_cv_fused"``, ``"d3qn.yml"``).

    Raises:
        FileNotFoundError: no such file in ``sb3_uam/hyperparams``; the message lists those that exist.
    """
    candidates = (
        [HYPERPARAMS_DIR / name] if name.endswith(CONFIG_SUFFIXES) else [HYPERPARAMS_DIR / f"{name}{s}" for s in CONFIG_SUFFIXES]
    )
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    known = sorted(p.name for p in HYPERPARAMS_DIR.iterdir() if p.suffix in CONFIG_SUFFIXES) if HYPERPARAMS_DIR.is_dir() else []
    raise FileNotFoundError(f"no hyperparameter file {name!r} in {HYPERPARAMS_DIR}; known: {known}")


def _eval_kwargs(value: str | dict[str, Any]) -> dict[str, Any]:
    """A ``policy_kwargs`` string of a configuration as a dict (rl-zoo3 evaluates it with ``torch.nn`` as ``nn``)."""
    if isinstance(value, dict):
        return copy.deepcopy(value)
    import torch

    # the names rl-zoo3's exp_manager offers such strings, without importing rl-zoo3 here
    return eval(value, {"dict": dict, "nn": torch.nn, "th": torch})


FORECAST_WRAPPER = "sb3_uam.features.ForecastSectorsVecEnv"


def _match_forecast_wrapper(entry: dict[str, Any], extractor_kwargs: dict[str, Any]) -> None:
    """Give the forecast-once VecEnv wrapper the extractor's forecaster, or drop it where no forecast is used."""
    wrappers = entry.get("vec_env_wrapper")
    if wrappers is None:
        return
    wrappers = wrappers if isinstance(wrappers, list) else [wrappers]
    uses_forecast = extractor_kwargs.get("state") != "current" and str(extractor_kwargs.get("forecaster")).lower() != "none"
    kept = []
    for wrapper in wrappers:
        name = next(iter(wrapper)) if isinstance(wrapper, dict) else wrapper
        if name != FORECAST_WRAPPER:
            kept.append(wrapper)
        elif uses_forecast:
            kwargs = dict(wrapper[name]) if isinstance(wrapper, dict) else {}
            kept.append({name: {**kwargs, "forecaster": extractor_kwargs["forecaster"]}})
    if kept:
        entry["vec_env_wrapper"] = kept
    else:
        del entry["vec_env_wrapper"]


def ablation(
    agent: str = "glppm-fused",
    *,
    double_q: bool | None = None,
    dueling: bool | None = None,
    env_id: str = "UAM-v0",
) -> dict[str, dict[str, Any]]:
    """A ``hyperparams`` dict for rl-zoo3's ``-conf file.py``: the ``d3qn.yml`` entry of ``env_id`` for one agent.

    Args:
        agent: a name of :data:`sb3_uam.agents.AGENTS`; its state and forecaster go into the features extractor
            (and the forecast-once VecEnv wrapper), its reward forecaster into ``env_kwargs``.
        double_q: D3QN's double-Q target switch; None keeps the default (on).
        dueling: D3QN's dueling network switch; None keeps the default (on).
        env_id: the entry to derive from.

    Returns:
        ``{env_id: hyperparameters}``, everything else as in ``d3qn.yml`` (one source of truth). The
        ``ForecastSectorsVecEnv`` wrapper follows the extractor's forecaster, and goes where no forecast is used.

    Raises:
        ValueError: an unknown agent.
    """
    from sb3_uam.agents import AGENTS

    if agent not in AGENTS:
        raise ValueError(f"agent must be one of {list(AGENTS)}, got {agent!r}")
    spec = AGENTS[agent]
    with open(config_path(DEFAULT_ALGO)) as f:
        entry = copy.deepcopy(yaml.safe_load(f)[env_id])
    policy_kwargs = _eval_kwargs(entry["policy_kwargs"])
    extractor_kwargs = {**policy_kwargs.get("features_extractor_kwargs", {}), "forecaster": spec.forecaster, "state": spec.state}
    policy_kwargs["features_extractor_kwargs"] = extractor_kwargs
    entry["policy_kwargs"] = policy_kwargs
    _match_forecast_wrapper(entry, extractor_kwargs)
    entry["env_kwargs"] = {**entry.get("env_kwargs", {}), **spec.env_kwargs}
    if double_q is not None:
        entry["double_q"] = double_q
    if dueling is not None:
        entry["dueling"] = dueling
    return {env_id: entry}
