"""Airspace configuration: every default of the design's airspace table, validated in one place.

The environment, the target model, the sensing code, the reward and the predictor's data generator all
read their constants from an :class:`AirspaceConfig`, so the geometry never silently disagrees between them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from numbers import Integral, Real
from typing import Any

import numpy as np


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the named reward terms (scale per the paper: boundary : crash : arrival : other = 10000 : 10000 : 100 : 1)."""

    arrival: float = 100.0  # bonus on reaching the goal
    crash: float = 10000.0  # penalty for a collision
    boundary: float = 10000.0  # penalty for leaving the airspace
    timeout: float = 100.0  # penalty for running out of time
    heading_bonus: float = 1.0  # facing the goal, no target in perception range
    heading_bonus_threat: float = 0.5  # facing the goal with targets in range
    heading_penalty: float = 1.0  # not facing the goal
    heading_tolerance_deg: float = 30.0  # [deg] "facing" means |goal bearing| below this
    approach: float = 1.0  # per metre of goal distance gained
    trend: float = 1.0  # per sector whose nearest obstacle moves away (minus where it closes in)
    threat: float = 1.0  # per sector, times (1 - normalised distance)^2
    proximity: float = 10.0  # fixed penalty while the nearest target is closer than d_safe
    forecast: float = 1.0  # multiplier of the forecast (t+k) avoidance terms

    def validate(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, Real) or isinstance(value, bool) or not math.isfinite(value) or value < 0:
                raise ValueError(f"reward_weights.{f.name} must be a finite number >= 0, got {value!r}")
        if self.heading_tolerance_deg > 180:
            raise ValueError(f"reward_weights.heading_tolerance_deg must be in [0, 180] deg, got {self.heading_tolerance_deg}")


@dataclass(frozen=True)
class AirspaceConfig:
    """The airspace's parameters with their defaults (units in the comments)."""

    airspace_size_m: float = 1000.0  # [m] side of the square airspace
    dt: float = 0.5  # [s] decision step
    time_limit_steps: int = 600  # [steps] time limit, then truncated
    max_speed: float = 10.0  # [m/s] shared by the UAV and the targets unless set apart
    uav_min_speed: float = 2.0  # [m/s]
    uav_max_speed: float | None = None  # [m/s] None: max_speed
    yaw_rate_deg: float = 30.0  # [deg/s] magnitude of the turning actions
    acceleration: float = 2.0  # [m/s^2] magnitude of the speed actions
    density: float = 80.0  # [targets/km^2]
    target_min_speed: float = 1.0  # [m/s]
    target_max_speed: float | None = None  # [m/s] None: max_speed
    intent_mix: tuple[float, float, float] = (0.5, 0.3, 0.2)  # probabilities of wander, transit, loiter
    perception_radius: float = 100.0  # [m] sector state range
    n_sectors: int = 9  # 40 deg each; sector 1 at the nose, counter-clockwise
    tracking_radius: float = 150.0  # [m] targets tracked (and forecast) within this range
    history_length: int = 20  # [steps] T
    forecast_horizon: int = 6  # [steps] k
    max_tracks: int = 16  # K nearest tracks in the observation
    goal_radius: float = 10.0  # [m]
    collision_distance: float = 5.0  # [m] centre to centre
    safe_distance: float = 20.0  # [m] d_safe
    boundary_margin: float = 50.0  # [m] start and goal at least this far inside the edge
    min_start_goal_distance: float = 300.0  # [m]
    start_clearance: float = 50.0  # [m] no target this close to the start at reset
    sense_boundary: bool = True  # the airspace edge counts as an obstacle in the sector states
    reward_weights: RewardWeights = field(default_factory=RewardWeights)
    reward_scale: float = 1.0  # multiplies the returned reward (e.g. 0.01 for learning); info keeps paper units

    # ---- derived quantities -------------------------------------------------------------------------------
    @property
    def uav_speed_limit(self) -> float:
        """[m/s] the UAV's top speed."""
        return self.max_speed if self.uav_max_speed is None else self.uav_max_speed

    @property
    def target_speed_limit(self) -> float:
        """[m/s] the targets' top speed."""
        return self.max_speed if self.target_max_speed is None else self.target_max_speed

    @property
    def n_targets(self) -> int:
        """Target count = density x area."""
        return int(round(self.density * (self.airspace_size_m / 1000.0) ** 2))

    @property
    def diagonal_m(self) -> float:
        """[m] the airspace diagonal, the goal distance's normaliser."""
        return math.sqrt(2.0) * self.airspace_size_m

    @property
    def sector_width(self) -> float:
        """[rad] angular width of one sector."""
        return 2.0 * math.pi / self.n_sectors

    # ---- validation ---------------------------------------------------------------------------------------
    def __post_init__(self) -> None:
        self._validate()

    def replace(self, **changes: Any) -> AirspaceConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def _validate(self) -> None:
        def number(name: str, lo: float, hi: float, *, lo_open: bool = False) -> None:
            value = getattr(self, name)
            ok = isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)
            ok = ok and (value > lo if lo_open else value >= lo) and value <= hi
            if not ok:
                bracket = "(" if lo_open else "["
                raise ValueError(f"{name} must be a number in {bracket}{lo}, {hi}], got {value!r}")

        def integer(name: str, lo: int, hi: int) -> None:
            value = getattr(self, name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, Integral) or not lo <= value <= hi:
                raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")

        number("airspace_size_m", 100.0, 100000.0)
        number("dt", 0.0, 10.0, lo_open=True)
        integer("time_limit_steps", 1, 10_000_000)
        number("max_speed", 0.0, 100.0, lo_open=True)
        number("uav_min_speed", 0.0, 100.0)
        if self.uav_max_speed is not None:
            number("uav_max_speed", 0.0, 100.0, lo_open=True)
        if self.uav_min_speed > self.uav_speed_limit:
            raise ValueError(
                f"uav_min_speed must be in [0, {self.uav_speed_limit}] m/s (the UAV's top speed), got {self.uav_min_speed}"
            )
        number("yaw_rate_deg", 0.0, 360.0)
        number("acceleration", 0.0, 100.0)
        number("density", 0.0, 1000.0)
        number("target_min_speed", 0.0, 100.0)
        if self.target_max_speed is not None:
            number("target_max_speed", 0.0, 100.0, lo_open=True)
        if self.target_min_speed > self.target_speed_limit:
            raise ValueError(
                f"target_min_speed must be in [0, {self.target_speed_limit}] m/s (the targets' top speed), "
                f"got {self.target_min_speed}"
            )
        mix = self.intent_mix
        if (
            not isinstance(mix, (tuple, list))
            or len(mix) != 3
            or not all(isinstance(p, Real) and not isinstance(p, bool) and math.isfinite(p) and p >= 0 for p in mix)
            or not math.isclose(sum(mix), 1.0, abs_tol=1e-6)
        ):
            raise ValueError(f"intent_mix must be 3 probabilities >= 0 (wander, transit, loiter) summing to 1, got {mix!r}")
        number("perception_radius", 0.0, self.airspace_size_m, lo_open=True)
        integer("n_sectors", 1, 360)
        number("tracking_radius", self.perception_radius, 10.0 * self.airspace_size_m)
        integer("history_length", 2, 1000)
        integer("forecast_horizon", 1, 1000)
        integer("max_tracks", 1, 1024)
        number("goal_radius", 0.0, self.airspace_size_m / 2, lo_open=True)
        number("collision_distance", 0.0, self.airspace_size_m / 2)
        number("safe_distance", self.collision_distance, self.airspace_size_m / 2)
        number("boundary_margin", 0.0, self.airspace_size_m / 2, lo_open=True)
        max_separation = math.sqrt(2.0) * (self.airspace_size_m - 2 * self.boundary_margin)
        number("min_start_goal_distance", 0.0, 0.9 * max_separation)
        number("start_clearance", 0.0, self.airspace_size_m / 2)
        if not isinstance(self.sense_boundary, bool):
            raise ValueError(f"sense_boundary must be True or False, got {self.sense_boundary!r}")
        number("reward_scale", 0.0, 1e6, lo_open=True)
        if not isinstance(self.reward_weights, RewardWeights):
            raise ValueError(f"reward_weights must be a RewardWeights, got {type(self.reward_weights).__name__}")
        self.reward_weights.validate()


def make_config(**kwargs: Any) -> AirspaceConfig:
    """Build a config from keyword arguments, accepting ``reward_weights`` as a dict and ``intent_mix`` as a list."""
    names = {f.name for f in dataclasses.fields(AirspaceConfig)}
    unknown = sorted(set(kwargs) - names)
    if unknown:
        raise ValueError(f"unknown airspace parameter(s) {unknown}; allowed: {sorted(names)}")
    weights = kwargs.get("reward_weights")
    if isinstance(weights, dict):
        allowed = {f.name for f in dataclasses.fields(RewardWeights)}
        bad = sorted(set(weights) - allowed)
        if bad:
            raise ValueError(f"unknown reward weight(s) {bad}; allowed: {sorted(allowed)}")
        kwargs["reward_weights"] = RewardWeights(**weights)
    if isinstance(kwargs.get("intent_mix"), list):
        kwargs["intent_mix"] = tuple(kwargs["intent_mix"])
    return AirspaceConfig(**kwargs)
