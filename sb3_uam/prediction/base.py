"""The :class:`Forecaster` interface every predictor of :mod:`sb3_uam.prediction` implements.

A forecaster maps track histories in the observation layout of ``UAM-v0`` to future positions:

* ``tracks`` (..., T, 2): positions of one tracked target over the last T steps, relative to the UAV's
  *current* position, world frame, / tracking radius, newest last, 0 where not observed;
* ``track_mask`` (..., T): 1 where ``tracks`` holds an observation;
* ``forecast`` (..., k, 2): positions at t+1..t+k in the same frame and unit.

Every forecaster carries its :class:`ForecastSpec` (dt, T, k, tracking radius) and refuses an environment
configuration that disagrees with it. A history without any observation forecasts zeros.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn


@dataclass(frozen=True)
class ForecastSpec:
    """The geometry a forecaster was built (or trained) for; units in the comments."""

    dt: float = 0.5  # [s] step between history slots and forecast steps
    history_length: int = 20  # [steps] T
    forecast_horizon: int = 6  # [steps] k
    tracking_radius: float = 150.0  # [m] the unit of ``tracks`` and ``forecast``

    @classmethod
    def from_config(cls, config: Any) -> ForecastSpec:
        """The spec of an :class:`~sb3_uam.envs.config.AirspaceConfig` (or anything with the same fields)."""
        return cls(
            dt=float(config.dt),
            history_length=int(config.history_length),
            forecast_horizon=int(config.forecast_horizon),
            tracking_radius=float(config.tracking_radius),
        )

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def mismatches(self, other: ForecastSpec) -> list[str]:
        """Human-readable differences ``field: mine vs theirs``; empty when the two agree."""
        out = []
        for f in dataclasses.fields(self):
            mine, theirs = getattr(self, f.name), getattr(other, f.name)
            if not math.isclose(float(mine), float(theirs), rel_tol=1e-9, abs_tol=1e-12):
                out.append(f"{f.name}: forecaster {mine} vs config {theirs}")
        return out


def to_bool_mask(track_mask: torch.Tensor) -> torch.Tensor:
    """A float or bool mask as bool (an observation is a value above 0.5)."""
    return track_mask if track_mask.dtype == torch.bool else track_mask > 0.5


class Forecaster(nn.Module):
    """Base class: batch-shape handling, input checks, metadata and the all-empty rule.

    Subclasses implement :meth:`_forecast` on flat batches ``(B, T, 2)``, ``(B, T)`` bool -> ``(B, k, 2)``.

    :param spec: the geometry (default: the airspace defaults)
    """

    #: registry name (``"glppm"``, ``"cv"``, ...)
    name: str = "forecaster"
    #: whether the forecaster has trained weights shipped in ``weights/``
    learned: bool = False

    def __init__(self, spec: ForecastSpec | None = None) -> None:
        super().__init__()
        self.spec = spec or ForecastSpec()

    # ---- metadata ---------------------------------------------------------------------------------------------
    @property
    def dt(self) -> float:
        return self.spec.dt

    @property
    def history_length(self) -> int:
        return self.spec.history_length

    @property
    def forecast_horizon(self) -> int:
        return self.spec.forecast_horizon

    @property
    def tracking_radius(self) -> float:
        return self.spec.tracking_radius

    @property
    def metadata(self) -> dict[str, Any]:
        return {"name": self.name, **self.spec.as_dict()}

    def check_config(self, config: Any) -> None:
        """Refuse a configuration (an ``AirspaceConfig`` or a :class:`ForecastSpec`) whose geometry differs.

        Raises:
            ValueError: naming every field that disagrees.
        """
        other = config if isinstance(config, ForecastSpec) else ForecastSpec.from_config(config)
        bad = self.spec.mismatches(other)
        if bad:
            raise ValueError(
                f"forecaster {self.name!r} was built for dt/history_length/forecast_horizon/tracking_radius = "
                f"{self.spec.dt}/{self.spec.history_length}/{self.spec.forecast_horizon}/{self.spec.tracking_radius}, "
                f"which the config does not match ({'; '.join(bad)})"
            )

    # ---- forward ----------------------------------------------------------------------------------------------
    def forward(self, tracks: torch.Tensor, track_mask: torch.Tensor) -> torch.Tensor:
        """Forecast positions at t+1..t+k: (..., T, 2), (..., T) -> (..., k, 2)."""
        T, k = self.spec.history_length, self.spec.forecast_horizon
        if tracks.dim() < 2 or tracks.shape[-1] != 2 or tracks.shape[-2] != T:
            raise ValueError(f"tracks must have shape (..., {T}, 2) (history_length {T}), got {tuple(tracks.shape)}")
        if tuple(track_mask.shape) != tuple(tracks.shape[:-1]):
            raise ValueError(
                f"track_mask must have shape {tuple(tracks.shape[:-1])} (tracks without the last axis), "
                f"got {tuple(track_mask.shape)}"
            )
        batch = tracks.shape[:-2]
        if not tracks.is_floating_point():
            tracks = tracks.float()
        mask = to_bool_mask(track_mask).reshape(-1, T)
        flat = tracks.reshape(-1, T, 2)
        mask_f = mask.to(flat.dtype)
        flat = flat * mask_f[..., None]  # whatever sits in unobserved slots never matters
        if flat.shape[0] == 0:
            return flat.new_zeros(*batch, k, 2)
        forecast = self._forecast(flat, mask).to(flat.dtype)
        valid = mask.any(dim=-1)
        forecast = torch.where(valid[:, None, None], torch.nan_to_num(forecast), torch.zeros_like(forecast))
        return forecast.reshape(*batch, k, 2)

    def _forecast(self, tracks: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:  # pragma: no cover - abstract
        raise NotImplementedError

    def extra_repr(self) -> str:
        s = self.spec
        return f"dt={s.dt}, T={s.history_length}, k={s.forecast_horizon}, tracking_radius={s.tracking_radius}"


def last_observed(tracks: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Index of the newest observation per row (-1 if none) and its position (0 if none): ``(B,)``, ``(B, 2)``."""
    T = tracks.shape[-2]
    steps = torch.arange(T, device=tracks.device)
    last = torch.where(mask, steps, torch.full_like(steps, -1)).amax(dim=-1)
    index = last.clamp(min=0)
    position = torch.gather(tracks, 1, index[:, None, None].expand(-1, 1, 2)).squeeze(1)
    position = torch.where((last >= 0)[:, None], position, torch.zeros_like(position))
    return last, position
