"""Non-learning baselines with SB3's ``predict()`` signature: the floor, the classical method, the ceiling.

* ``straight``: turn toward the goal, full speed (the floor);
* ``cv-planner`` = ``planner:cv``: the sampling planner with constant-velocity forecasts (the classical method);
* ``planner:NAME``: the same planner with any forecaster of :mod:`sb3_uam.prediction` (``planner:glppm``, ...);
* ``oracle``: the same planner fed the simulator's true future target motion (the empirical ceiling).
"""

from __future__ import annotations

import gymnasium as gym

from sb3_uam.controllers.base import Controller
from sb3_uam.controllers.planner import SamplingPlanner, TrueFutureForecaster
from sb3_uam.controllers.straight import StraightToGoal

CONTROLLER_NAMES = ("straight", "cv-planner", "oracle")


def is_controller_name(name: str) -> bool:
    """Whether ``name`` names a controller (``straight``, ``cv-planner``, ``oracle`` or ``planner:FORECASTER``)."""
    return name in CONTROLLER_NAMES or name.startswith("planner:")


def make_controller(name: str, env: gym.Env) -> Controller:
    """Build the controller ``name`` bound to ``env``."""
    if name == "straight":
        return StraightToGoal(env)
    if name == "cv-planner":
        return SamplingPlanner(env, forecaster="cv")
    if name == "oracle":
        return SamplingPlanner(env, forecaster="oracle")
    if name.startswith("planner:"):
        forecaster = name.split(":", 1)[1]
        if not forecaster:
            raise ValueError("planner:NAME needs a forecaster name, e.g. planner:cv or planner:glppm")
        return SamplingPlanner(env, forecaster=forecaster)
    raise ValueError(f"unknown controller {name!r}; choose one of {list(CONTROLLER_NAMES)} or planner:FORECASTER")


__all__ = [
    "CONTROLLER_NAMES",
    "Controller",
    "SamplingPlanner",
    "StraightToGoal",
    "TrueFutureForecaster",
    "is_controller_name",
    "make_controller",
]
