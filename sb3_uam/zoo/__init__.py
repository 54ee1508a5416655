"""rl-zoo3 integration: ``d3qn`` in rl-zoo3's tables, this package's hyperparameters, tuning with Optuna.

rl-zoo3 patches Gymnasium globally when imported, so nothing here imports it before it is needed:
``import sb3_uam`` and ``import sb3_uam.zoo`` do not; ``register()``, ``UAMExperimentManager`` and the zoo
entry points (``python -m sb3_uam.train``, ``enjoy``, ``record_video``) do.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "register": "sb3_uam.zoo.registry",
    "register_for_inference": "sb3_uam.zoo.registry",
    "InferenceLoader": "sb3_uam.zoo.registry",
    "UAMExperimentManager": "sb3_uam.zoo.exp_manager",
    "ablation": "sb3_uam.zoo.config",
    "config_path": "sb3_uam.zoo.config",
    "HYPERPARAMS_DIR": "sb3_uam.zoo.config",
    "sample_d3qn_params": "sb3_uam.zoo.sampler",
    "convert_d3qn_params": "sb3_uam.zoo.sampler",
    "make_storage": "sb3_uam.zoo.storage",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sb3_uam.zoo' has no attribute {name!r}")


__all__ = list(_LAZY)
