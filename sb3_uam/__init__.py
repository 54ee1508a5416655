"""sb3-uam: a Stable-Baselines3 plugin for UAV collision avoidance among many non-cooperative targets.

Importing the package registers the Gymnasium id ``UAM-v0``. Heavy parts (torch models, rl-zoo3) load lazily.
"""

from __future__ import annotations

from typing import Any

from sb3_uam.envs import ENV_ID, UAMEnv, register_envs

__version__ = "0.1.0"

register_envs()

_LAZY = {
    "D3QN": ("sb3_uam.d3qn", "D3QN"),
    "FusedSectorExtractor": ("sb3_uam.features", "FusedSectorExtractor"),
    "load_pretrained": ("sb3_uam.pretrained", "load_pretrained"),
}


def __getattr__(name: str) -> Any:
    # torch-backed pieces import on first use, so `import sb3_uam` stays cheap for env-only users
    if name in _LAZY:
        import importlib

        module, attribute = _LAZY[name]
        return getattr(importlib.import_module(module), attribute)
    raise AttributeError(f"module 'sb3_uam' has no attribute {name!r}")


__all__ = ["ENV_ID", "UAMEnv", "__version__", "register_envs", *_LAZY]
