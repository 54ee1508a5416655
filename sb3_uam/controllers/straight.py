"""The floor: turn toward the goal and fly at full speed, blind to every target."""

from __future__ import annotations

import math

import numpy as np

from sb3_uam.controllers.base import Controller
from sb3_uam.envs.dynamics import ACCEL_SIGNS, YAW_SIGNS


class StraightToGoal(Controller):
    """Turns toward the goal (straight once within half a turn step of it) and accelerates to top speed.

    Needs only the observation's ``goal`` bearing.

    :param turn_step_deg: [deg] heading change of one turning step (yaw rate x dt); the dead band is half of it
    """

    def __init__(self, env=None, turn_step_deg: float = 15.0) -> None:
        super().__init__(env)
        if env is not None:
            cfg = env.unwrapped.config
            turn_step_deg = cfg.yaw_rate_deg * cfg.dt
        self.dead_band = math.radians(turn_step_deg) / 2.0

    def act(self, obs: dict[str, np.ndarray]) -> int:
        bearing = float(obs["goal"][0]) * math.pi
        yaw = 1.0 if bearing > self.dead_band else (-1.0 if bearing < -self.dead_band else 0.0)
        return 3 * YAW_SIGNS.index(yaw) + ACCEL_SIGNS.index(1.0)
