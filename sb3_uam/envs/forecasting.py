"""The environment's forecaster hook: what predicts the tracked targets' positions at t+1..t+k.

A forecaster here is any callable ``f(tracks, track_mask) -> forecast`` on one observation's arrays:
``tracks`` (K, T, 2) and ``track_mask`` (K, T) exactly as in the observation (positions relative to the UAV
now, world frame, / tracking radius) and ``forecast`` (K, k, 2) in the same frame and unit. The reward's
forecast terms and the rendered forecast positions use it.

* ``"cv"`` (default): constant velocity, cheap;
* ``"none"`` or ``None``: no forecast (the paper's baseline reward);
* any other name: a forecaster of :mod:`sb3_uam.prediction` (``"glppm"``, ``"lstm"``, ``"imm"``, ...), loaded
  frozen through :func:`sb3_uam.prediction.env_forecaster`;
* a callable with the signature above.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sb3_uam.envs.config import AirspaceConfig
from sb3_uam.envs.sensing import _cv_forecast_kernel

EnvForecaster = Callable[[np.ndarray, np.ndarray], np.ndarray]


class ConstantVelocityForecaster:
    """Constant-velocity extrapolation of the two newest observations of each track."""

    def __init__(self, horizon: int) -> None:
        self.horizon = horizon

    def __call__(self, tracks: np.ndarray, track_mask: np.ndarray) -> np.ndarray:
        # the compiled kernel behind sensing.constant_velocity_forecast, called directly on the hot path
        return _cv_forecast_kernel(tracks.astype(np.float64), track_mask.astype(np.float64), self.horizon)[0]


def resolve_forecaster(spec: str | EnvForecaster | None, config: AirspaceConfig) -> EnvForecaster | None:
    """Turn the ``forecaster`` argument of the environment into a callable (or None for no forecast)."""
    if spec is None or (isinstance(spec, str) and spec.lower() == "none"):
        return None
    if isinstance(spec, str):
        if spec.lower() == "cv":
            return ConstantVelocityForecaster(config.forecast_horizon)
        try:
            from sb3_uam.prediction import env_forecaster
        except ImportError as error:  # the learned forecasters need torch
            raise ValueError(f"forecaster {spec!r} needs sb3_uam.prediction, which failed to import: {error}") from error
        return env_forecaster(spec, config)
    if callable(spec):
        return spec
    raise ValueError(f"forecaster must be 'cv', 'none', a forecaster name of sb3_uam.prediction or a callable, got {spec!r}")
