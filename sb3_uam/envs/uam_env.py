"""``UAM-v0``: a UAV flies to its goal through an airspace full of non-cooperative targets.

The class only composes the pieces: :mod:`~sb3_uam.envs.dynamics` (UAV kinematics, closest approach),
:mod:`~sb3_uam.envs.targets` (target motion), :mod:`~sb3_uam.envs.sensing` (sectors, edge, tracks),
:mod:`~sb3_uam.envs.reward` (named terms) and :mod:`~sb3_uam.envs.rendering` (frames).
``step()`` = simulate -> detect events -> observe -> reward terms -> terminated/truncated -> info.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_uam.envs import dynamics, reward, sensing
from sb3_uam.envs.config import AirspaceConfig, make_config
from sb3_uam.envs.forecasting import EnvForecaster, resolve_forecaster
from sb3_uam.envs.targets import TargetModelParams, TargetSwarm, wrap_scalar


class UAMObservationSpace(spaces.Dict):
    """The ``Dict`` observation space of ``UAM-v0``, carrying the airspace config it was built for.

    Policies receive the environment's observation space, so a features extractor reads the geometry
    constants (dt, horizon, radii, speeds) from ``airspace_config`` instead of guessing them; the config
    travels with the space through vectorised environments and saved models.
    """

    def __init__(self, airspace_config: AirspaceConfig, spaces_dict: dict[str, spaces.Space]) -> None:
        super().__init__(spaces_dict)
        self.airspace_config = airspace_config


class UAMEnv(gym.Env):
    """The urban-air-mobility collision-avoidance airspace.

    Args:
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        forecaster: what the reward's forecast terms use: ``"cv"`` (default), ``"none"``, a forecaster name
            of :mod:`sb3_uam.prediction` or a callable (see :mod:`sb3_uam.envs.forecasting`).
        **airspace: any field of :class:`~sb3_uam.envs.config.AirspaceConfig` (``density``, ``max_speed``, ...).

    Raises:
        ValueError: a parameter out of its range, named with the range.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 8}

    def __init__(self, render_mode: str | None = None, forecaster: str | EnvForecaster | None = "cv", **airspace: Any) -> None:
        self.config: AirspaceConfig = make_config(**airspace)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.forecaster_name = forecaster if isinstance(forecaster, str) or forecaster is None else "custom"
        self.forecaster = resolve_forecaster(forecaster, self.config)
        cfg = self.config
        self.target_params = TargetModelParams.from_config(cfg)
        n, K, T = cfg.n_sectors, cfg.max_tracks, cfg.history_length
        track_bound = np.float32(cfg.diagonal_m / cfg.tracking_radius + 1.0)
        self.observation_space = UAMObservationSpace(
            cfg,
            {
                "ego": spaces.Box(np.array([-1, 0], np.float32), np.array([1, 1], np.float32), dtype=np.float32),
                "goal": spaces.Box(np.array([-1, 0], np.float32), np.array([1, 1], np.float32), dtype=np.float32),
                "sectors": spaces.Box(0.0, 1.0, (n,), np.float32),
                "edge": spaces.Box(0.0, 1.0, (n,), np.float32),
                "forecast_edge": spaces.Box(0.0, 1.0, (n,), np.float32),
                "tracks": spaces.Box(-track_bound, track_bound, (K, T, 2), np.float32),
                "track_mask": spaces.Box(0.0, 1.0, (K, T), np.float32),
            },
        )
        self.action_space = spaces.Discrete(dynamics.N_ACTIONS)
        self._renderer = None
        self._yaw_rate_rad = math.radians(cfg.yaw_rate_deg)
        self.uav: dynamics.UAVState | None = None

    # ---- episode ------------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        cfg, rng = self.config, self.np_random
        lo, hi = cfg.boundary_margin, cfg.airspace_size_m - cfg.boundary_margin
        while True:
            start, goal = rng.uniform(lo, hi, 2), rng.uniform(lo, hi, 2)
            if np.hypot(*(goal - start)) >= cfg.min_start_goal_distance:
                break
        self.goal = goal
        self.uav = dynamics.UAVState(
            start, float(rng.uniform(-np.pi, np.pi)), float(rng.uniform(cfg.uav_min_speed, cfg.uav_speed_limit))
        )
        # The swarm owns a generator of its own, so a copy of it replays the true future (the oracle).
        target_rng = np.random.default_rng(int(rng.integers(0, 2**63 - 1)))
        self.swarm = TargetSwarm(self.target_params, cfg.n_targets, target_rng, clear_of=(start, cfg.start_clearance))
        self.history = sensing.TrackHistory(self.swarm.n, cfg.history_length)
        self._record_tracks()
        self.steps = 0
        self.elapsed_s = 0.0
        self.path_length_m = 0.0
        self.min_separation = float("inf")
        self.near_misses = 0
        self._inside_safe = np.zeros(self.swarm.n, dtype=bool)
        self.trajectory = [start.copy()]
        obs = self._observe()
        return obs, {"min_separation": self._last["nearest_m"], "near_misses": 0}

    def step(self, action: Any) -> tuple[dict, float, bool, bool, dict]:
        if self.uav is None:
            raise RuntimeError("call reset() before step()")
        action = self._checked_action(action)
        cfg, uav = self.config, self.uav
        yaw_sign, accel_sign = dynamics.action_signs(action)
        previous_goal_distance = self._goal_distance
        previous = self._last

        # simulate
        uav_start = dynamics.apply_command(
            uav, yaw_sign * self._yaw_rate_rad, accel_sign * cfg.acceleration, cfg.dt, cfg.uav_min_speed, cfg.uav_speed_limit
        )
        uav_velocity = uav.velocity
        target_start, target_end, reentered = self.swarm.step(cfg.dt)

        # events, by exact closest approach within the step: the earliest one decides
        t_collision, t_goal, t_boundary, min_separation, new_near = dynamics.step_events(
            target_start, target_end, uav_start, uav_velocity, self.goal, cfg.dt, cfg.collision_distance,
            cfg.goal_radius, cfg.airspace_size_m, cfg.safe_distance, reentered, self._inside_safe,
        )  # fmt: skip
        self.min_separation = min(self.min_separation, min_separation)
        self.near_misses += new_near

        self.steps += 1
        self.elapsed_s += cfg.dt
        self.path_length_m += uav.speed * cfg.dt
        self.trajectory.append(uav.position)  # a fresh array every step
        times = {"collision": t_collision, "boundary": t_boundary, "goal": t_goal}
        first = min(times, key=times.get)  # ties go to the failure listed first
        outcome = first if math.isfinite(times[first]) else None
        terminated = outcome is not None
        truncated = not terminated and self.steps >= cfg.time_limit_steps
        if truncated:
            outcome = "timeout"

        # observe
        self._record_tracks(new_track=reentered)
        obs = self._observe()
        now = self._last

        # reward
        goal_distance = self._goal_distance
        forecast = None
        if self.forecaster is not None:
            forecast = (now["forecast_sectors"], previous["forecast_sectors"], now["forecast_nearest_m"])
        terms = reward.reward_terms(
            cfg.reward_weights,
            goal_bearing_rad=now["goal_bearing_rad"],
            goal_progress_m=previous_goal_distance - goal_distance,
            targets_in_range=now["nearest_m"] < cfg.perception_radius,
            outcome=outcome,
            sectors=now["sectors"],
            previous_sectors=previous["sectors"],
            nearest_m=now["nearest_m"],
            forecast=forecast,
            safe_distance_m=cfg.safe_distance,
        )
        info: dict[str, Any] = {
            "is_success": outcome == "goal",  # on every step, so outer TimeLimit wrappers keep Monitor's key
            "min_separation": self.min_separation,
            "near_misses": self.near_misses,
            "reward_terms": terms,
        }
        if terminated or truncated:
            info.update(
                outcome=outcome,
                time_s=self.elapsed_s,
                path_length_m=self.path_length_m,
                straight_line_m=float(math.dist(self.goal, self.trajectory[0])),
            )
        if self.render_mode == "human":
            self.render()
        return obs, cfg.reward_scale * float(sum(terms.values())), terminated, truncated, info

    def _checked_action(self, action: Any) -> int:
        """The action as an int, or a ValueError naming the allowed range."""
        if isinstance(action, np.ndarray) and action.shape in ((), (1,)) and np.issubdtype(action.dtype, np.integer):
            action = action.item()
        if isinstance(action, (int, np.integer)) and not isinstance(action, bool) and 0 <= action < dynamics.N_ACTIONS:
            return int(action)
        raise ValueError(f"action must be an integer in [0, {dynamics.N_ACTIONS - 1}], got {action!r}")

    # ---- sensing ------------------------------------------------------------------------------------------
    def _record_tracks(self, new_track: np.ndarray | None = None) -> None:
        """Push the targets now within the tracking radius into the track histories."""
        self.history.record(self.swarm.position, self.uav.position, self.config.tracking_radius, new_track=new_track)

    def _observe(self) -> dict[str, np.ndarray]:
        """Build the observation (fresh arrays) and keep what the reward and the renderer need in ``self._last``."""
        cfg, uav = self.config, self.uav
        R, n = cfg.perception_radius, cfg.n_sectors
        velocity = uav.velocity
        lead_time = cfg.dt * cfg.forecast_horizon
        sectors, edge, forecast_edge, tracks, track_mask, rows, n_rows, nearest = sensing._observe_kernel(
            self.swarm.position, uav.position, uav.heading, uav.position + velocity * lead_time, cfg.airspace_size_m,
            R, cfg.tracking_radius, n, cfg.max_tracks, self.history.positions, self.history.observed,
            self.history.newest, cfg.sense_boundary,
        )  # fmt: skip
        goal_dx, goal_dy = self.goal[0] - uav.position[0], self.goal[1] - uav.position[1]
        goal_bearing = wrap_scalar(math.atan2(goal_dy, goal_dx) - uav.heading)
        self._goal_distance = math.hypot(goal_dx, goal_dy)
        last: dict[str, Any] = {
            "sectors": sectors,
            "nearest_m": float(nearest),
            "goal_bearing_rad": goal_bearing,
            "track_rows": rows[:n_rows],
            "forecast_final": None,
        }
        if self.forecaster is not None:
            # rows beyond the tracked ones are empty: forecast only the real tracks
            forecast = self.forecaster(tracks[:n_rows], track_mask[:n_rows])
            final = np.ascontiguousarray(forecast[:, -1], dtype=np.float64)
            # against the UAV's own constant-velocity extrapolation, in the current body frame
            future, future_nearest = sensing._forecast_state_kernel(
                final, cfg.tracking_radius, velocity, lead_time, uav.heading, R, n, forecast_edge
            )
            last.update(forecast_sectors=future, forecast_nearest_m=future_nearest, forecast_final=final)
        self._last = last
        return {
            "ego": np.array([uav.heading / math.pi, uav.speed / cfg.uav_speed_limit], np.float32),
            "goal": np.array([goal_bearing / math.pi, min(self._goal_distance / cfg.diagonal_m, 1.0)], np.float32),
            "sectors": sectors.astype(np.float32),
            "edge": edge.astype(np.float32),
            "forecast_edge": forecast_edge.astype(np.float32),
            "tracks": tracks,
            "track_mask": track_mask,
        }

    # ---- rendering ----------------------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self.uav is None:
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            from sb3_uam.envs.rendering import AirspaceRenderer  # matplotlib only when drawing

            self._renderer = AirspaceRenderer(self.config, human=self.render_mode == "human")
        frame = self._renderer.draw(self)
        return None if self.render_mode == "human" else frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
