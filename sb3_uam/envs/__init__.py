"""The airspace environment and its parts (config, dynamics, targets, sensing, reward, rendering)."""

from sb3_uam.envs.config import AirspaceConfig, RewardWeights, make_config
from sb3_uam.envs.dynamics import ACTION_NAMES, N_ACTIONS
from sb3_uam.envs.targets import INTENT_NAMES, TargetModelParams, TargetSwarm
from sb3_uam.envs.uam_env import UAMEnv

ENV_ID = "UAM-v0"


def register_envs() -> None:
    """Register ``UAM-v0`` with Gymnasium (idempotent)."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="sb3_uam.envs.uam_env:UAMEnv",
            max_episode_steps=None,  # the env truncates itself at time_limit_steps (a parameter, not a TimeLimit)
        )


__all__ = [
    "ACTION_NAMES",
    "ENV_ID",
    "INTENT_NAMES",
    "N_ACTIONS",
    "AirspaceConfig",
    "RewardWeights",
    "TargetModelParams",
    "TargetSwarm",
    "UAMEnv",
    "make_config",
    "register_envs",
]
