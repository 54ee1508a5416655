"""Statistics of flight tests: rates with 95% Wilson intervals, times and path ratios, near misses."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import stats

from sb3_uam.envs.reward import OUTCOMES


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (scipy's implementation); (nan, nan) for n = 0."""
    if n == 0:
        return (math.nan, math.nan)
    interval = stats.binomtest(int(successes), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(interval.low), float(interval.high))


def summarise(flights: Sequence[Any]) -> dict[str, Any]:
    """Summary of flight records (anything with the fields of :class:`~sb3_uam.evaluation.runner.FlightRecord`).

    Rates carry 95% Wilson intervals; time to goal and path ratio are over successful flights only (None if none).
    """
    n = len(flights)
    summary: dict[str, Any] = {"n": n}
    for outcome in OUTCOMES:
        k = sum(f.outcome == outcome for f in flights)
        key = "success" if outcome == "goal" else outcome
        summary[f"{key}_rate"] = k / n if n else math.nan
        summary[f"{key}_ci95"] = list(wilson_interval(k, n))
    successes = [f for f in flights if f.outcome == "goal"]
    summary["mean_time_to_goal_s"] = float(np.mean([f.time_s for f in successes])) if successes else None
    summary["path_ratio"] = float(np.mean([f.path_length_m / f.straight_line_m for f in successes])) if successes else None
    summary["near_misses_per_flight"] = float(np.mean([f.near_misses for f in flights])) if n else math.nan
    summary["min_separation_m"] = float(np.min([f.min_separation_m for f in flights])) if n else math.nan
    return summary


def format_rate(summary: dict[str, Any], key: str = "success") -> str:
    """A summary's ``key`` rate with its 95% interval, e.g. ``95.6% [94.1, 96.7]``."""
    lo, hi = summary[f"{key}_ci95"]
    return f"{100 * summary[f'{key}_rate']:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]"


def format_table(rows: dict[str, dict[str, Any]]) -> str:
    """A markdown table of summaries, one row per policy."""

    def num(value: float | None, fmt: str) -> str:
        return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, fmt)

    header = "| policy | flights | success [95% CI] | collision | boundary | timeout | time to goal (s) | path ratio | near misses/flight |"
    lines = [header, "|" + "---|" * 9]
    for name, s in rows.items():
        lines.append(
            f"| {name} | {s['n']} | {format_rate(s, 'success')} | {format_rate(s, 'collision')} | {format_rate(s, 'boundary')} | {format_rate(s, 'timeout')} "
            f"| {num(s['mean_time_to_goal_s'], '.1f')} | {num(s['path_ratio'], '.3f')} | {num(s['near_misses_per_flight'], '.2f')} |"
        )
    return "\n".join(lines)
