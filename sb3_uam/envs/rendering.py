"""Frames of the airspace: the whole square on the left, the UAV's sector picture on the right.

Drawn with matplotlib, imported only when the first frame is drawn. Shows the UAV with its heading and
flown path, the perception circle and the numbered sector lines, targets (in range or not), their
recent track tails, forecast positions and the goal.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_uam.envs.config import AirspaceConfig
from sb3_uam.envs.sensing import bisector_angles

if TYPE_CHECKING:
    from sb3_uam.envs.uam_env import UAMEnv


class AirspaceRenderer:
    """Draws an environment's current state into an RGB array (and a window with ``human=True``)."""

    def __init__(self, config: AirspaceConfig, human: bool = False, size_px: tuple[int, int] = (960, 480)) -> None:
        import matplotlib

        if not human:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        self.config = config
        self.human = human
        self._plt = plt
        dpi = 80
        if human:
            plt.ion()
            self.figure = plt.figure(figsize=(size_px[0] / dpi, size_px[1] / dpi), dpi=dpi, layout="constrained")
        else:
            from matplotlib.figure import Figure

            self.figure = Figure(figsize=(size_px[0] / dpi, size_px[1] / dpi), dpi=dpi, layout="constrained")
            FigureCanvasAgg(self.figure)
        self.world_ax, self.local_ax = self.figure.subplots(1, 2)

    def draw(self, env: UAMEnv) -> np.ndarray:
        """Draw ``env`` and return the frame as (H, W, 3) uint8."""
        cfg = self.config
        uav, swarm = env.uav, env.swarm
        position, heading = uav.position, uav.heading
        rel = swarm.position - position
        distance = np.hypot(rel[:, 0], rel[:, 1])
        in_range = distance < cfg.perception_radius
        window, observed = env.history.window(env._last["track_rows"])
        final = env._last.get("forecast_final")
        forecast_xy = None if final is None else position + final * cfg.tracking_radius
        path = np.asarray(env.trajectory)

        for ax, local in ((self.world_ax, False), (self.local_ax, True)):
            ax.clear()
            ax.set_aspect("equal")
            ax.set_xticks([]) if local else None
            ax.set_yticks([]) if local else None
            size = cfg.airspace_size_m
            ax.plot([0, size, size, 0, 0], [0, 0, size, size, 0], color="black", lw=1.5)
            ax.plot(path[:, 0], path[:, 1], color="tab:blue", lw=1, alpha=0.7)
            for tail, seen in zip(window, observed, strict=False):
                if seen.any():
                    ax.plot(tail[seen, 0], tail[seen, 1], color="tab:orange", lw=0.8, alpha=0.6)
            ax.scatter(*swarm.position[~in_range].T, s=6 if not local else 14, color="grey", label="target")
            ax.scatter(*swarm.position[in_range].T, s=10 if not local else 24, color="tab:red", label="target in range")
            if forecast_xy is not None and len(forecast_xy):
                ax.scatter(
                    *forecast_xy.T,
                    s=14 if local else 6,
                    marker="x",
                    color="tab:purple",
                    label=f"forecast t+{cfg.forecast_horizon}",
                )
            ax.add_patch(self._circle(env.goal, cfg.goal_radius, color="tab:green", alpha=0.5))
            ax.scatter(*env.goal, marker="*", s=120, color="tab:green", label="goal")
            ax.add_patch(self._circle(position, cfg.perception_radius, fill=False, color="tab:blue", ls="--", lw=0.8))
            nose = np.array([np.cos(heading), np.sin(heading)])
            ax.arrow(
                *position, *(nose * (12 if local else 25)), width=2 if local else 5, color="tab:blue", length_includes_head=True
            )
            if local:
                self._draw_sectors(ax, position, heading)
                span = cfg.tracking_radius
                ax.set_xlim(position[0] - span, position[0] + span)
                ax.set_ylim(position[1] - span, position[1] + span)
                ax.set_title("sectors (1 = left front, counter-clockwise)", fontsize=9)
            else:
                pad = 0.03 * size
                ax.set_xlim(-pad, size + pad)
                ax.set_ylim(-pad, size + pad)
                ax.set_title(f"step {env.steps}  speed {uav.speed:4.1f} m/s  targets {swarm.n}", fontsize=9)
                ax.legend(loc="upper right", fontsize=6, framealpha=0.6)
        self.figure.canvas.draw()
        frame = np.asarray(self.figure.canvas.buffer_rgba())[..., :3].copy()
        if self.human:
            self._plt.pause(1.0 / 30.0)
        return frame

    def _draw_sectors(self, ax: Any, position: np.ndarray, heading: float) -> None:
        cfg = self.config
        width = 2 * np.pi / cfg.n_sectors
        radius = cfg.perception_radius
        for i in range(cfg.n_sectors):
            angle = heading + i * width
            ax.plot(
                [position[0], position[0] + radius * np.cos(angle)],
                [position[1], position[1] + radius * np.sin(angle)],
                color="tab:blue",
                lw=0.5,
            )
        for i, angle in enumerate(bisector_angles(np.asarray(heading), cfg.n_sectors)):
            ax.text(
                *(position + 0.8 * radius * np.array([np.cos(angle), np.sin(angle)])),
                str(i + 1),
                fontsize=8,
                ha="center",
                va="center",
                color="tab:blue",
            )

    @staticmethod
    def _circle(center: np.ndarray, radius: float, **kwargs: Any) -> Any:
        from matplotlib.patches import Circle

        return Circle(tuple(center), radius, **kwargs)

    def close(self) -> None:
        if self.human:
            self._plt.close(self.figure)
