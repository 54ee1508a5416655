"""The fused sector state: features extractor, feature names, and the forecast-once vec env wrapper.

* :class:`FusedSectorExtractor`: ``Dict`` observation of ``UAM-v0`` -> ``ego | goal | sectors | forecast_sectors``;
* :data:`FEATURE_NAMES`, :func:`feature_names`: the features' fixed names (explanations use them);
* :class:`ForecastSectorsVecEnv`: runs the frozen forecaster once per step, batched over environments, and stores
  the forecast sectors in the observation (so in the replay buffer);
* :func:`make_uam_vec_env`, :func:`fused_policy_kwargs`, :func:`wrap_env_for`: training and deployment helpers.

See ``docs/features.md``.
"""

from sb3_uam.features.extractor import (
    FEATURE_NAMES,
    FORECAST_KEY,
    STATES,
    FusedSectorExtractor,
    SectorGeometry,
    compute_forecast_sectors,
    feature_names,
    fused_policy_kwargs,
)
from sb3_uam.features.vec_env import ForecastSectorsVecEnv, make_uam_vec_env, wrap_env_for

__all__ = [
    "FEATURE_NAMES",
    "FORECAST_KEY",
    "STATES",
    "ForecastSectorsVecEnv",
    "FusedSectorExtractor",
    "SectorGeometry",
    "compute_forecast_sectors",
    "feature_names",
    "fused_policy_kwargs",
    "make_uam_vec_env",
    "wrap_env_for",
]
