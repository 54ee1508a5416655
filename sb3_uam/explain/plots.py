"""Figures of the explanations: one decision (sector diagram beside its SHAP bars) and the global maps.

Every diagram is drawn in the UAV's body frame with the nose up: body x (forward) points up the page and body y
(left) to the left, so sector 1 (left front) lies up-left and the sectors run counter-clockwise as in the
environment. The figures are bare ``matplotlib.figure.Figure`` objects (no pyplot, no display, no backend switch).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib import colors, patches
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from sb3_uam.explain.states import SOURCE_EDGE, SOURCE_TARGET, Scene

DPI = 110
CMAP = "coolwarm"  # blue lowers the Q-value, red raises it


def to_page(body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame points (..., 2) (x forward, y left) as page coordinates with the nose up."""
    body = np.asarray(body, dtype=np.float64)
    return -body[..., 1], body[..., 0]


def draw_sectors(ax: Axes, radius: float, n_sectors: int, sector_values: np.ndarray | None = None, numbers: bool = True) -> None:
    """The perception circle, the sector borders and numbers; sectors with a target in range shaded by closeness."""
    width = 360.0 / n_sectors
    for s in range(n_sectors):
        start = 90.0 + s * width  # body angle 0 (the nose) is straight up the page
        if sector_values is not None and sector_values[s] < 1.0:
            shade = 0.15 + 0.45 * (1.0 - float(sector_values[s]))
            ax.add_patch(patches.Wedge((0, 0), radius, start, start + width, color="tab:red", alpha=shade, lw=0))
        angle = math.radians(start)
        ax.plot([0, radius * math.cos(angle)], [0, radius * math.sin(angle)], color="0.6", lw=0.7, zorder=1)
        if numbers:
            middle = math.radians(start + width / 2)
            ax.text(0.86 * radius * math.cos(middle), 0.86 * radius * math.sin(middle), str(s + 1), ha="center",
                    va="center", fontsize=9, color="0.25", zorder=5)  # fmt: skip
    ax.add_patch(patches.Circle((0, 0), radius, fill=False, color="0.4", lw=1.0))


def draw_uav(ax: Axes, size: float) -> None:
    ax.add_patch(patches.Polygon([[0, size], [-0.6 * size, -0.6 * size], [0.6 * size, -0.6 * size]], color="black", zorder=6))


def plot_decision(
    scene: Scene,
    features: np.ndarray,
    shap_values: np.ndarray,
    feature_names: tuple[str, ...],
    title: str,
    path: str | Path,
    perception_radius: float,
    tracking_radius: float,
    n_sectors: int = 9,
) -> Path:
    """One decision: the sector diagram around the UAV beside the SHAP value of every feature for the chosen action.

    Args:
        scene: the decision's :class:`~sb3_uam.explain.states.Scene`.
        features: (F,) the fused state.
        shap_values: (F,) contributions to the chosen action's Q-value.
        title: the figure's title (decision, action, Q-value).
        path: where to write the PNG.
    """
    fig = Figure(figsize=(12.5, 6.2))
    ax, bars = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.0, 1.1]})
    index = {name: i for i, name in enumerate(feature_names)}
    current = np.array([features[index[f"sector_{s + 1}"]] for s in range(n_sectors)]) if "sector_1" in index else None
    draw_sectors(ax, perception_radius, n_sectors, current)
    ax.add_patch(patches.Circle((0, 0), tracking_radius, fill=False, color="0.75", lw=0.8, ls="--"))
    if len(scene.targets):
        ax.scatter(*to_page(scene.targets), s=28, color="tab:red", zorder=7, label="target now")
    if len(scene.forecast):
        ax.scatter(*to_page(scene.forecast), s=34, facecolor="none", edgecolor="tab:orange", lw=1.4, zorder=7,
                   label="forecast at t+k")  # fmt: skip
        for now, later in zip(scene.track_now, scene.forecast, strict=False):
            (x0, y0), (x1, y1) = to_page(now), to_page(later)
            ax.plot([x0, x1], [y0, y1], color="tab:orange", lw=0.7, alpha=0.7, zorder=6)
        ux, uy = to_page(scene.uav_future)
        ax.plot([0, ux], [0, uy], color="black", lw=0.8, ls=":", zorder=6)
        ax.scatter([ux], [uy], marker="^", s=40, facecolor="none", edgecolor="black", zorder=7, label="UAV at t+k")
    goal_distance = float(np.hypot(*scene.goal))
    gx, gy = to_page(scene.goal / max(goal_distance, 1e-9) * 0.95 * tracking_radius)
    ax.annotate("", xy=(gx, gy), xytext=(0, 0), arrowprops={"arrowstyle": "->", "color": "tab:green", "lw": 2.0}, zorder=8)
    ax.text(gx, gy, f" goal {goal_distance:.0f} m", color="tab:green", fontsize=9, zorder=8)
    if goal_distance < tracking_radius:
        ax.scatter(*to_page(scene.goal), marker="*", s=160, color="tab:green", zorder=8)
    draw_uav(ax, 0.05 * tracking_radius)
    limit = 1.08 * tracking_radius
    ax.set_xlim(-limit, limit)
    ax.set_ylim(-limit, limit)
    ax.set_aspect("equal")
    ax.set_xlabel("lateral [m] (left of the nose is left)")
    ax.set_ylabel("forward [m] (the nose points up)")
    ax.legend(loc="lower left", fontsize=8, framealpha=0.8)
    ax.set_title("sectors (shaded: target in range, darker = closer)", fontsize=10)

    order = np.arange(len(feature_names))[::-1]  # the fixed feature order, top to bottom
    colours = ["tab:red" if v > 0 else "tab:blue" for v in shap_values[order]]
    bars.barh(np.arange(len(order)), shap_values[order], color=colours)
    bars.set_yticks(np.arange(len(order)), [f"{feature_names[i]} = {features[i]:.2f}" for i in order], fontsize=8)
    bars.axvline(0.0, color="black", lw=0.8)
    bars.set_xlabel("SHAP value (contribution to the chosen action's Q-value)")
    bars.grid(axis="x", alpha=0.3)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    return path


def _symmetric_norm(values: list[np.ndarray]) -> colors.Normalize:
    finite = np.concatenate([np.abs(v[np.isfinite(v)]) for v in values]) if values else np.zeros(0)
    limit = float(np.percentile(finite, 98)) if finite.size else 1.0
    limit = limit if limit > 0 else 1.0
    return colors.TwoSlopeNorm(vcenter=0.0, vmin=-limit, vmax=limit)


def plot_sector_maps(
    group_values: dict[str, np.ndarray],
    points: np.ndarray,
    sources: np.ndarray,
    title: str,
    path: str | Path,
    perception_radius: float,
    n_sectors: int = 9,
) -> Path:
    """Per decision group, each sector feature's SHAP value placed where that sector's nearest target was.

    Args:
        group_values: group name -> (N, n) SHAP value of each state's sector features.
        points: (N, n, 2) body-frame point setting each sector's distance (NaN for an empty sector).
        sources: (N, n) :data:`~sb3_uam.explain.states.SOURCE_TARGET` or ``SOURCE_EDGE`` (edge points drawn as x).
    """
    names = list(group_values)
    columns = 3
    rows = math.ceil(len(names) / columns)
    fig = Figure(figsize=(5.0 * columns, 4.9 * rows))
    axes = fig.subplots(rows, columns, squeeze=False)
    norm = _symmetric_norm([group_values[name][np.isfinite(points[..., 0])] for name in names])
    mappable = None
    for ax, name in zip(axes.flat, names, strict=False):
        values = group_values[name]
        draw_sectors(ax, perception_radius, n_sectors)
        for source, marker, size in ((SOURCE_TARGET, "o", 9), (SOURCE_EDGE, "x", 9)):
            keep = (sources == source) & np.isfinite(points[..., 0])
            if keep.any():
                x, y = to_page(points[keep])
                mappable = ax.scatter(
                    x, y, c=values[keep], cmap=CMAP, norm=norm, s=size, marker=marker, lw=0.6 if marker == "x" else 0
                )
        draw_uav(ax, 0.06 * perception_radius)
        limit = 1.05 * perception_radius
        ax.set_xlim(-limit, limit)
        ax.set_ylim(-limit, limit)
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=11)
        ax.set_xticks([])
        ax.set_yticks([])
    for ax in axes.flat[len(names) :]:
        ax.axis("off")
    if mappable is not None:
        fig.colorbar(mappable, ax=axes, shrink=0.8, label="SHAP value of the sector feature (group's mean Q)")
    fig.suptitle(title, fontsize=12)
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    return path


def plot_goal_maps(group_values: dict[str, np.ndarray], goals: np.ndarray, title: str, path: str | Path) -> Path:
    """Per decision group, the goal's contribution (goal_bearing + goal_distance) at the goal's body-frame position.

    Args:
        group_values: group name -> (N,) summed SHAP value of the goal features.
        goals: (N, 2) body-frame goal positions [m].
    """
    names = list(group_values)
    columns = 3
    rows = math.ceil(len(names) / columns)
    fig = Figure(figsize=(5.0 * columns, 4.9 * rows))
    axes = fig.subplots(rows, columns, squeeze=False)
    norm = _symmetric_norm([group_values[name] for name in names])
    limit = 1.05 * float(np.max(np.abs(goals))) if len(goals) else 1.0
    mappable = None
    for ax, name in zip(axes.flat, names, strict=False):
        x, y = to_page(goals)
        mappable = ax.scatter(x, y, c=group_values[name], cmap=CMAP, norm=norm, s=9, lw=0)
        ax.axhline(0, color="0.8", lw=0.6)
        ax.axvline(0, color="0.8", lw=0.6)
        draw_uav(ax, 0.04 * limit)
        ax.set_xlim(-limit, limit)
        ax.set_ylim(-limit, limit)
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=11)
        ax.tick_params(labelsize=7)
    for ax in axes.flat[len(names) :]:
        ax.axis("off")
    if mappable is not None:
        fig.colorbar(mappable, ax=axes, shrink=0.8, label="SHAP of goal_bearing + goal_distance (group's mean Q)")
    fig.suptitle(title, fontsize=12)
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    return path


def plot_importance(group_values: dict[str, np.ndarray], feature_names: tuple[str, ...], title: str, path: str | Path) -> Path:
    """Mean |SHAP| of every feature per decision group (a heat map, features in their fixed order)."""
    matrix = np.array([np.abs(group_values[name]).mean(0) for name in group_values])  # (G, F)
    fig = Figure(figsize=(0.42 * len(feature_names) + 2.5, 0.5 * len(group_values) + 2.2))
    ax = fig.subplots()
    image = ax.imshow(matrix, cmap="viridis", aspect="auto")
    ax.set_xticks(np.arange(len(feature_names)), feature_names, rotation=70, ha="right", fontsize=8)
    ax.set_yticks(np.arange(len(group_values)), list(group_values), fontsize=9)
    fig.colorbar(image, ax=ax, label="mean |SHAP|")
    ax.set_title(title, fontsize=11)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    return path


__all__ = ["plot_decision", "plot_goal_maps", "plot_importance", "plot_sector_maps", "to_page"]
