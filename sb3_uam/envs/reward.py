"""The reward: a weighted sum of named terms, exposed in ``info["reward_terms"]``.

``R = mission + avoidance``. Mission: ``heading``, ``approach``, ``terminal``. Avoidance, for now (t) and for
the forecast (t+k): ``trend`` (per sector, sign of the change of the nearest distance: moving away is
rewarded), ``threat`` (per sector, grows as the distance shrinks) and ``proximity`` (a fixed penalty below
d_safe). The forecast terms carry the ``forecast_`` prefix and are zero without a forecaster.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sb3_uam.envs.config import RewardWeights

TERMINAL_OUTCOMES = ("goal", "collision", "boundary")
OUTCOMES = ("goal", "collision", "boundary", "timeout")
TERM_NAMES = (
    "heading",
    "approach",
    "terminal",
    "trend",
    "threat",
    "proximity",
    "forecast_trend",
    "forecast_threat",
    "forecast_proximity",
)


@njit(cache=True)
def _trend_and_threat(sectors: np.ndarray, previous_sectors: np.ndarray) -> tuple[float, float]:
    """Sum over sectors of sign(d_t - d_{t-1}) and of (1 - d_t)^2 (compiled: the reward's hot path)."""
    trend = 0.0
    threat = 0.0
    for s in range(sectors.shape[0]):
        change = sectors[s] - previous_sectors[s]
        trend += 1.0 if change > 0.0 else (-1.0 if change < 0.0 else 0.0)
        threat += (1.0 - sectors[s]) ** 2
    return trend, threat


def avoidance_terms(
    weights: RewardWeights, sectors: np.ndarray, previous_sectors: np.ndarray, nearest_m: float, safe_distance_m: float
) -> tuple[float, float, float]:
    """``(trend, threat, proximity)`` of one sector state against the previous one (normalised distances)."""
    closing, threat = _trend_and_threat(sectors, previous_sectors)
    trend = weights.trend * closing
    threat = -weights.threat * threat
    proximity = -weights.proximity if nearest_m < safe_distance_m else 0.0
    return trend, threat, proximity


def terminal_term(weights: RewardWeights, outcome: str | None) -> float:
    """+arrival, -crash, -boundary violation, -timeout; 0 while the flight goes on."""
    return {
        None: 0.0,
        "goal": weights.arrival,
        "collision": -weights.crash,
        "boundary": -weights.boundary,
        "timeout": -weights.timeout,
    }[outcome]


def heading_term(weights: RewardWeights, goal_bearing_rad: float, targets_in_range: bool) -> float:
    """A small bonus for facing the goal (smaller with targets in range), a small penalty otherwise."""
    if abs(goal_bearing_rad) <= np.radians(weights.heading_tolerance_deg):
        return weights.heading_bonus_threat if targets_in_range else weights.heading_bonus
    return -weights.heading_penalty


def reward_terms(
    weights: RewardWeights,
    *,
    goal_bearing_rad: float,
    goal_progress_m: float,
    targets_in_range: bool,
    outcome: str | None,
    sectors: np.ndarray,
    previous_sectors: np.ndarray,
    nearest_m: float,
    forecast: tuple[np.ndarray, np.ndarray, float] | None,
    safe_distance_m: float,
) -> dict[str, float]:
    """All named terms of one step.

    :param forecast: ``(forecast_sectors, previous_forecast_sectors, forecast_nearest_m)`` or None (no forecaster)
    """
    trend, threat, proximity = avoidance_terms(weights, sectors, previous_sectors, nearest_m, safe_distance_m)
    if forecast is None:
        f_trend = f_threat = f_proximity = 0.0
    else:
        f_trend, f_threat, f_proximity = (
            weights.forecast * term for term in avoidance_terms(weights, forecast[0], forecast[1], forecast[2], safe_distance_m)
        )
    return {
        "heading": heading_term(weights, goal_bearing_rad, targets_in_range),
        "approach": weights.approach * goal_progress_m,
        "terminal": terminal_term(weights, outcome),
        "trend": trend,
        "threat": threat,
        "proximity": proximity,
        "forecast_trend": f_trend,
        "forecast_threat": f_threat,
        "forecast_proximity": f_proximity,
    }
