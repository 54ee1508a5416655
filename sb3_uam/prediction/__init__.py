"""Trajectory-intent prediction: GLPPM, its variants, the prediction baselines, data and shipped weights.

* :class:`Forecaster`: ``forward(tracks (..., T, 2), track_mask (..., T)) -> forecast (..., k, 2)`` in the
  observation layout of ``UAM-v0`` (relative to the UAV now, world frame, / tracking radius);
* :func:`load_forecaster`: any of :data:`FORECASTER_NAMES`, frozen, in eval mode (learned ones from the
  package's checksummed weights);
* :func:`env_forecaster`: the environment's NumPy forecaster hook (``gymnasium.make("UAM-v0", forecaster="glppm")``);
* :func:`generate_dataset`: seeded (history, future) samples from the environment's own flights.

Training (``python -m sb3_uam.prediction.train``) and evaluation (``python -m sb3_uam.prediction.evaluate``)
live in their own modules and are not imported here.
"""

from sb3_uam.prediction.base import Forecaster, ForecastSpec
from sb3_uam.prediction.data import generate_dataset
from sb3_uam.prediction.loading import (
    CLASSICAL_FORECASTERS,
    FORECASTER_NAMES,
    LEARNED_FORECASTERS,
    env_forecaster,
    load_forecaster,
)

__all__ = [
    "CLASSICAL_FORECASTERS",
    "FORECASTER_NAMES",
    "LEARNED_FORECASTERS",
    "ForecastSpec",
    "Forecaster",
    "env_forecaster",
    "generate_dataset",
    "load_forecaster",
]
