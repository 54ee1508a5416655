"""``d3qn`` in rl-zoo3's algorithm, sampler and converter tables. Importing this module imports rl-zoo3."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import rl_zoo3  # noqa: F401  (patches Gymnasium first, as rl-zoo3's own scripts do)
from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
from rl_zoo3.utils import ALGOS
from stable_baselines3.common.base_class import BaseAlgorithm

import sb3_uam  # noqa: F401  (registers UAM-v0)
from sb3_uam.d3qn import D3QN
from sb3_uam.zoo.sampler import convert_d3qn_params, sample_d3qn_params

ZOO_ALGOS: dict[str, type[BaseAlgorithm]] = {"d3qn": D3QN}


def register() -> None:
    """Add ``d3qn`` to rl-zoo3's algorithm, sampler and converter tables (idempotent)."""
    ALGOS.update(ZOO_ALGOS)
    HYPERPARAMS_SAMPLER["d3qn"] = sample_d3qn_params
    HYPERPARAMS_CONVERTER["d3qn"] = convert_d3qn_params


class InferenceLoader:
    """Stands for an off-policy algorithm in rl-zoo3's ``ALGOS`` while enjoying or recording: ``load()`` gives the
    model a one-transition replay buffer (rl-zoo3 does so only for the algorithms it lists itself)."""

    def __init__(self, algo_class: type[BaseAlgorithm]) -> None:
        self.algo_class = algo_class

    def load(self, path: str | Path, custom_objects: dict[str, Any] | None = None, **kwargs: Any) -> BaseAlgorithm:
        # rl-zoo3's own dummy size; optimize_memory_usage cannot go with a one-transition buffer
        custom_objects = {**(custom_objects or {}), "buffer_size": 1, "optimize_memory_usage": False}
        return self.algo_class.load(path, custom_objects=custom_objects, **kwargs)


def register_for_inference() -> None:
    """``register()`` with ``d3qn`` loading as ``InferenceLoader`` does (for enjoy and record_video)."""
    register()
    ALGOS.update({name: InferenceLoader(cls) for name, cls in ZOO_ALGOS.items()})  # type: ignore[misc]
