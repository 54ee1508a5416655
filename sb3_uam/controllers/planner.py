"""The classical method: a greedy sampling planner over the 9 actions, with any forecaster.

Each step it holds every action for ``horizon_steps`` decision steps, flies the UAV's kinematics forward,
and scores the path against the forecast motion of the tracked targets:

1. an action whose path leaves the airspace ranks below every action that stays inside (the edge is
   respected), the later exit ranking higher;
2. then the smallest separation from any target along the path (closest approach on every sub-step
   segment, so nothing slips between samples), capped at ``separation_cap_m``: separation first;
3. then goal progress (the smallest goal distance reached along the path): goal second.

The forecaster is any of the environment's (``"cv"``, a :mod:`sb3_uam.prediction` name, a callable on the
observation's tracks); the oracle is the same planner fed the simulator's true future
(:class:`TrueFutureForecaster`). The forecaster runs once per step, on all tracked targets at once.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from sb3_uam.controllers.base import Controller
from sb3_uam.envs.dynamics import ACCEL_SIGNS, N_ACTIONS, YAW_SIGNS
from sb3_uam.envs.forecasting import EnvForecaster, resolve_forecaster

_YAW = np.repeat(np.asarray(YAW_SIGNS), len(ACCEL_SIGNS))  # per action index
_ACCEL = np.tile(np.asarray(ACCEL_SIGNS), len(YAW_SIGNS))


class TrueFutureForecaster:
    """A perfect forecaster: the tracked targets' true positions at t+1..t+H, read from a copy of the simulator.

    Same call signature as the environment's forecasters (observation's tracks in, forecast out, same frame
    and unit), so the planner cannot tell it from a learned one. Targets that leave the airspace within the
    horizon are placed far away (they cannot meet a UAV that stays inside).

    :param env: the environment whose future it reads
    :param horizon: steps to forecast (default: the environment's forecast horizon)
    """

    def __init__(self, env: gym.Env, horizon: int | None = None) -> None:
        self.env = env.unwrapped
        self.horizon = horizon or self.env.config.forecast_horizon

    def __call__(self, tracks: np.ndarray, track_mask: np.ndarray) -> np.ndarray:
        env, cfg = self.env, self.env.config
        rows = env._last["track_rows"][: len(tracks)]
        swarm = env.swarm.copy()
        future = np.empty((len(rows), self.horizon, 2))
        gone = np.zeros(len(rows), dtype=bool)
        for h in range(self.horizon):
            _, end, reentered = swarm.step(cfg.dt)
            gone |= reentered[rows]
            future[:, h] = end[rows]
            future[gone, h] = 1e9
        return (future - env.uav.position) / cfg.tracking_radius


class SamplingPlanner(Controller):
    """Greedy sampling planner: separation first, goal progress second, the edge respected.

    :param env: the ``UAM-v0`` environment it flies (reads the UAV's own position, the goal and the config)
    :param forecaster: ``"cv"`` (the classical method), a :mod:`sb3_uam.prediction` name, ``"oracle"`` or a
        callable ``(tracks, track_mask) -> forecast`` as in :mod:`sb3_uam.envs.forecasting`
    :param horizon_steps: how many decision steps each action is held (default: the forecast horizon k);
        beyond the forecaster's horizon the forecast is extended at its last velocity
    :param separation_cap_m: [m] separations above this count as equally safe (default: d_safe + 10 m)
    """

    def __init__(
        self,
        env: gym.Env,
        forecaster: str | EnvForecaster = "cv",
        horizon_steps: int | None = None,
        separation_cap_m: float | None = None,
    ) -> None:
        super().__init__(env)
        cfg = self.env.config
        self.horizon = int(horizon_steps or cfg.forecast_horizon)
        if self.horizon < 1:
            raise ValueError(f"horizon_steps must be an integer >= 1, got {horizon_steps!r}")
        self.separation_cap_m = float(cfg.safe_distance + 10.0 if separation_cap_m is None else separation_cap_m)
        if not self.separation_cap_m > 0:
            raise ValueError(f"separation_cap_m must be > 0 m, got {separation_cap_m!r}")
        if isinstance(forecaster, str) and forecaster == "oracle":
            self.forecaster: EnvForecaster = TrueFutureForecaster(self.env, self.horizon)
        else:
            resolved = resolve_forecaster(forecaster, cfg)
            if resolved is None:
                raise ValueError("forecaster must not be 'none' for a planner: it plans against forecasts")
            self.forecaster = resolved
        self.forecaster_name = forecaster if isinstance(forecaster, str) else type(forecaster).__name__

    # ---- the world model ----------------------------------------------------------------------------------
    def uav_paths(self) -> np.ndarray:
        """(9, H + 1, 2) UAV positions [m] at steps 0..H when each action is held."""
        env, cfg = self.env, self.env.config
        uav, dt = env.uav, cfg.dt
        steps = np.arange(1, self.horizon + 1)
        heading = uav.heading + _YAW[:, None] * np.radians(cfg.yaw_rate_deg) * dt * steps
        speed = np.clip(uav.speed + _ACCEL[:, None] * cfg.acceleration * dt * steps, cfg.uav_min_speed, cfg.uav_speed_limit)
        moves = np.stack([np.cos(heading), np.sin(heading)], -1) * (speed * dt)[..., None]
        paths = np.concatenate([np.zeros((N_ACTIONS, 1, 2)), np.cumsum(moves, axis=1)], axis=1)
        return paths + uav.position

    def target_paths(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """(M, H + 1, 2) tracked targets' positions [m] now (observed) and forecast at steps 1..H."""
        cfg, uav = self.env.config, self.env.uav
        tracked = obs["track_mask"][:, -1] > 0.5  # tracked now: observed in the newest slot
        tracks = obs["tracks"][tracked].astype(np.float64)
        if len(tracks) == 0:
            return np.zeros((0, self.horizon + 1, 2))
        forecast = np.asarray(self.forecaster(tracks, obs["track_mask"][tracked]), dtype=np.float64)
        if forecast.shape[1] < self.horizon:  # extend at the last forecast velocity
            last, step = forecast[:, -1:], forecast[:, -1:] - forecast[:, -2:-1] if forecast.shape[1] > 1 else 0.0
            extra = np.arange(1, self.horizon - forecast.shape[1] + 1)[None, :, None]
            forecast = np.concatenate([forecast, last + step * extra], axis=1)
        paths = np.concatenate([tracks[:, -1:], forecast[:, : self.horizon]], axis=1)
        return paths * cfg.tracking_radius + uav.position

    # ---- scoring ------------------------------------------------------------------------------------------
    def scores(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Per action: ``exit_step`` (H + 1 where the path stays inside), ``separation_m`` and ``goal_progress_m``."""
        env, cfg = self.env, self.env.config
        uav_paths, target_paths = self.uav_paths(), self.target_paths(obs)
        size = cfg.airspace_size_m
        outside = ((uav_paths < 0.0) | (uav_paths > size)).any(axis=-1)  # (9, H + 1)
        exit_step = np.where(outside.any(axis=1), outside.argmax(axis=1), self.horizon + 1)
        if len(target_paths):
            rel0 = target_paths[None, :, :-1] - uav_paths[:, None, :-1]  # (9, M, H, 2) segment starts
            delta = (target_paths[None, :, 1:] - uav_paths[:, None, 1:]) - rel0
            denom = np.einsum("...i,...i->...", delta, delta)
            with np.errstate(invalid="ignore", divide="ignore"):
                s = np.where(denom > 0, -np.einsum("...i,...i->...", rel0, delta) / denom, 0.0)
            closest = rel0 + np.clip(s, 0.0, 1.0)[..., None] * delta
            separation = np.sqrt(np.einsum("...i,...i->...", closest, closest)).min(axis=(1, 2))
        else:
            separation = np.full(N_ACTIONS, np.inf)
        goal_distance = np.hypot(*(uav_paths - env.goal).transpose(2, 0, 1)).min(axis=1)
        progress = float(np.hypot(*(env.uav.position - env.goal))) - goal_distance
        return {"exit_step": exit_step, "separation_m": separation, "goal_progress_m": progress}

    def act(self, obs: dict[str, np.ndarray]) -> int:
        self._require_env()
        score = self.scores(obs)
        safety = np.minimum(score["separation_m"], self.separation_cap_m)
        # lexsort sorts by the last key first: stay inside, then separation, then progress
        order = np.lexsort((score["goal_progress_m"], safety, score["exit_step"]))
        return int(order[-1])
