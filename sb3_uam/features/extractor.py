"""The fused sector state: an SB3 features extractor around a frozen forecaster.

:class:`FusedSectorExtractor` turns the ``Dict`` observation of ``UAM-v0`` into the paper's state
``ego (2) | goal (2) | sectors (n) | forecast_sectors (n)``. The forecast sectors come from the frozen forecaster's
positions at t+k through :func:`sb3_uam.envs.sensing.batch_forecast_sector_distances` (the batched form of
:func:`~sb3_uam.envs.sensing.forecast_sector_distances`, sharing its sector step with the environment's reward
kernel), unless the observation already carries them under ``forecast_sectors`` (added once per step by
:class:`~sb3_uam.features.vec_env.ForecastSectorsVecEnv` and stored in the replay buffer): then the forecaster
does not run at all.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from sb3_uam.envs.sensing import _to_numpy, batch_forecast_sector_distances
from sb3_uam.prediction.inference import FinalPositionRunner, ModuleRunner

FORECAST_KEY = "forecast_sectors"
STATES: tuple[str, ...] = ("fused", "forecast", "current")
NO_FORECASTER = "none"


def feature_names(state: str = "fused", n_sectors: int = 9) -> tuple[str, ...]:
    """The names of the features :class:`FusedSectorExtractor` outputs for ``state``, in order.

    Raises:
        ValueError: ``state`` not one of ``fused``, ``forecast``, ``current``.
    """
    if state not in STATES:
        raise ValueError(f"state must be one of {list(STATES)}, got {state!r}")
    names = ["heading", "speed", "goal_bearing", "goal_distance"]
    if state in ("fused", "current"):
        names += [f"sector_{i + 1}" for i in range(n_sectors)]
    if state in ("fused", "forecast"):
        names += [f"forecast_sector_{i + 1}" for i in range(n_sectors)]
    return tuple(names)


#: the fused state's 22 feature names (nine sectors); explanations and plots use these
FEATURE_NAMES: tuple[str, ...] = feature_names("fused")


@dataclass(frozen=True)
class SectorGeometry:
    """The airspace constants the forecast sector state needs (units in the comments)."""

    dt: float  # [s] decision step
    forecast_horizon: int  # [steps] k
    history_length: int  # [steps] T
    perception_radius: float  # [m] unit of the sector distances
    tracking_radius: float  # [m] unit of ``tracks`` and of the forecast
    uav_speed_limit: float  # [m/s] unit of ego speed
    n_sectors: int

    @property
    def lead_time_s(self) -> float:
        """[s] k * dt, how far ahead the forecast sectors look."""
        return self.dt * self.forecast_horizon

    @classmethod
    def from_config(cls, config: Any) -> SectorGeometry:
        """The geometry of an :class:`~sb3_uam.envs.config.AirspaceConfig`."""
        return cls(**{f.name: getattr(config, f.name) for f in dataclasses.fields(cls)})

    def forecast_spec(self) -> Any:
        """The :class:`~sb3_uam.prediction.ForecastSpec` a forecaster must have been built for."""
        from sb3_uam.prediction import ForecastSpec

        return ForecastSpec(
            dt=float(self.dt),
            history_length=int(self.history_length),
            forecast_horizon=int(self.forecast_horizon),
            tracking_radius=float(self.tracking_radius),
        )


GEOMETRY_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(SectorGeometry))


def resolve_geometry(observation_space: gym.Space, explicit: dict[str, Any]) -> SectorGeometry:
    """The geometry from ``observation_space.airspace_config``, checked against explicit values.

    Args:
        observation_space: the environment's observation space (``UAM-v0``'s carries its config).
        explicit: geometry values the user passed (``None`` values are ignored).

    Raises:
        ValueError: an explicit value disagrees with the space's config (naming it), or the space carries no
            config and a value is missing.
    """
    given = {name: value for name, value in explicit.items() if value is not None}
    config = getattr(observation_space, "airspace_config", None)
    if config is None:
        missing = [name for name in GEOMETRY_FIELDS if name not in given]
        if missing:
            raise ValueError(
                f"the observation space carries no airspace_config, so pass the geometry explicitly; missing: {missing}"
            )
        return SectorGeometry(**given)
    geometry = SectorGeometry.from_config(config)
    for name, value in given.items():
        expected = getattr(geometry, name)
        if not math.isclose(float(value), float(expected), rel_tol=1e-9, abs_tol=1e-12):
            raise ValueError(
                f"{name}={value!r} disagrees with the environment's airspace_config ({name}={expected!r}); "
                f"leave it out to use the environment's value"
            )
    return geometry


def resolve_forecaster(forecaster: str | nn.Module | None, geometry: SectorGeometry) -> nn.Module | None:
    """A frozen, eval-mode forecaster module (a private copy), or None for ``"none"``.

    A name loads through :func:`sb3_uam.prediction.load_forecaster`; a module (e.g. from
    :func:`~sb3_uam.features.fused_policy_kwargs`) is copied, so each network owning an extractor holds its own.

    Raises:
        ValueError: unknown name, or a forecaster built for another dt / T / k / tracking radius.
    """
    if forecaster is None or (isinstance(forecaster, str) and forecaster.lower() == NO_FORECASTER):
        return None
    if isinstance(forecaster, str):
        from sb3_uam.prediction import load_forecaster

        module = load_forecaster(forecaster, geometry.forecast_spec())
    elif isinstance(forecaster, nn.Module):
        # a private copy: the online and target Q-networks must not share parameter storage (Polyak updates in place)
        module = copy.deepcopy(forecaster)
    else:
        raise ValueError(f"forecaster must be a forecaster name, 'none' or a Forecaster module, got {forecaster!r}")
    check = getattr(module, "check_config", None)
    if check is not None:
        check(geometry.forecast_spec())
    module.eval()
    for parameter in module.parameters():
        parameter.requires_grad_(False)
    return module


def compute_forecast_sectors(
    forecaster: nn.Module | FinalPositionRunner,
    ego: torch.Tensor | np.ndarray,
    tracks: torch.Tensor | np.ndarray,
    track_mask: torch.Tensor | np.ndarray,
    forecast_edge: torch.Tensor | np.ndarray,
    geometry: SectorGeometry,
) -> torch.Tensor | np.ndarray:
    """The forecast sector state of a batch of observations, running ``forecaster`` once on its valid tracks only.

    Takes NumPy arrays (the vec-env wrapper, once per step) or tensors (the extractor, on any device); the
    bookkeeping around the forecaster runs in NumPy either way, because the sector geometry is a compiled NumPy
    kernel and the batches are small.

    Args:
        forecaster: a forecaster module ``(M, T, 2), (M, T) -> (M, k, 2)`` in the observation's unit, or a
            :class:`~sb3_uam.prediction.inference.FinalPositionRunner` (the vec-env wrapper's fast path).
        ego: (B, 2) heading / pi, speed / uav_speed_limit.
        tracks: (B, K, T, 2) and ``track_mask`` (B, K, T) as in the observation.
        forecast_edge: (B, n) edge distances from the UAV's extrapolated position.

    Returns:
        (B, n) float32, a tensor on ``ego``'s device for tensor input, else an array: per sector the nearer of the
        nearest forecast target at t+k (relative to the UAV's constant-velocity position at t+k, current body frame)
        and ``forecast_edge``, / perception radius.
    """
    ego_np, tracks_np, mask_np, edge_np = (_to_numpy(x) for x in (ego, tracks, track_mask, forecast_edge))
    observed = mask_np > 0.5
    valid = observed.any(-1)  # (B, K): rows holding any observation
    batch_index, track_index = valid.nonzero()
    if len(batch_index):
        runner = forecaster if isinstance(forecaster, FinalPositionRunner) else ModuleRunner(forecaster, trace=False)
        # one call for the whole batch
        final = runner(
            np.ascontiguousarray(tracks_np[batch_index, track_index], dtype=np.float32), observed[batch_index, track_index]
        )
    else:
        final = np.zeros((0, 2), np.float32)
    sectors = batch_forecast_sector_distances(
        final,
        batch_index,
        ego_np,
        edge_np,
        geometry.tracking_radius,
        geometry.uav_speed_limit,
        geometry.lead_time_s,
        geometry.perception_radius,
    )
    if isinstance(ego, torch.Tensor):
        return torch.from_numpy(sectors).to(ego.device)
    return sectors


class FusedSectorExtractor(BaseFeaturesExtractor):
    """Features extractor of the fused sector state ``ego | goal | sectors | forecast_sectors``.

    The geometry constants come from ``observation_space.airspace_config`` (``UAM-v0``'s observation space carries
    it); explicit values are only needed for a space without one, and must agree with it otherwise.

    The forecaster is frozen: its parameters never require grad, it stays in eval mode whatever
    ``set_training_mode`` asks, and it is a registered submodule, so the saved model's ``state_dict`` carries it.
    When the observation holds ``forecast_sectors`` (see :class:`~sb3_uam.features.ForecastSectorsVecEnv`) the
    extractor reads them and does not run the forecaster.

    :param observation_space: the Dict observation space of ``UAM-v0`` (optionally with ``forecast_sectors``)
    :param forecaster: a name of :data:`sb3_uam.prediction.FORECASTER_NAMES`, a ``Forecaster`` module, or
        ``"none"`` (only with ``state="current"``); ignored for ``state="current"``
    :param state: ``"fused"`` (22 features at nine sectors), ``"forecast"`` (forecast sectors replace the current
        ones, 13) or ``"current"`` (no forecast, 13)
    :param dt: [s] decision step; this and the following only to state or check the geometry
    :param forecast_horizon: [steps] k
    :param history_length: [steps] T
    :param perception_radius: [m]
    :param tracking_radius: [m]
    :param uav_speed_limit: [m/s]
    :param n_sectors: number of sectors
    """

    def __init__(
        self,
        observation_space: gym.spaces.Dict,
        forecaster: str | nn.Module | None = "glppm",
        state: str = "fused",
        dt: float | None = None,
        forecast_horizon: int | None = None,
        history_length: int | None = None,
        perception_radius: float | None = None,
        tracking_radius: float | None = None,
        uav_speed_limit: float | None = None,
        n_sectors: int | None = None,
    ) -> None:
        if state not in STATES:
            raise ValueError(f"state must be one of {list(STATES)}, got {state!r}")
        if not isinstance(observation_space, gym.spaces.Dict):
            raise ValueError(f"observation_space must be the Dict space of UAM-v0, got {type(observation_space).__name__}")
        geometry = resolve_geometry(
            observation_space,
            {
                "dt": dt,
                "forecast_horizon": forecast_horizon,
                "history_length": history_length,
                "perception_radius": perception_radius,
                "tracking_radius": tracking_radius,
                "uav_speed_limit": uav_speed_limit,
                "n_sectors": n_sectors,
            },
        )
        names = feature_names(state, geometry.n_sectors)
        super().__init__(observation_space, features_dim=len(names))
        self.state = state
        self.geometry = geometry
        self.feature_names = names
        uses_forecast = state != "current"
        required = ["ego", "goal"] + (["sectors"] if state != "forecast" else [])
        if uses_forecast:
            required += ["tracks", "track_mask", "forecast_edge"]
        missing = [key for key in required if key not in observation_space.spaces]
        if missing:
            raise ValueError(f"observation_space lacks the key(s) {missing} that state={state!r} needs")
        sectors_shape = observation_space.spaces["sectors" if "sectors" in observation_space.spaces else "forecast_edge"].shape
        if sectors_shape != (geometry.n_sectors,):
            raise ValueError(f"n_sectors={geometry.n_sectors} disagrees with the observation's sector shape {sectors_shape}")
        self.forecaster = resolve_forecaster(forecaster, geometry) if uses_forecast else None
        if uses_forecast and self.forecaster is None:
            raise ValueError(f"state={state!r} needs a forecaster (a name of sb3_uam.prediction), got forecaster={forecaster!r}")

    @property
    def forecaster_name(self) -> str:
        """The forecaster's registry name, or ``"none"``."""
        return NO_FORECASTER if self.forecaster is None else str(getattr(self.forecaster, "name", type(self.forecaster).__name__))

    def train(self, mode: bool = True) -> FusedSectorExtractor:
        # Frozen: SB3's set_training_mode(True) must not switch the forecaster (dropout, norms). It is skipped rather
        # than switched back, because SB3 calls this on every predict() and the recursion would cost per step.
        self.training = mode
        for child in self.children():
            if child is not self.forecaster:
                child.train(mode)
        if self.forecaster is not None and self.forecaster.training:
            self.forecaster.eval()
        return self

    def forecast_sectors(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, n) forecast sectors: the stored ones when the observation has them, else computed by the forecaster."""
        stored = observations.get(FORECAST_KEY)
        if stored is not None:
            return stored
        return compute_forecast_sectors(
            self.forecaster,
            observations["ego"],
            observations["tracks"],
            observations["track_mask"],
            observations["forecast_edge"],
            self.geometry,
        )

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        parts = [observations["ego"], observations["goal"]]
        if self.state != "forecast":
            parts.append(observations["sectors"])
        if self.state != "current":
            parts.append(self.forecast_sectors(observations).to(observations["ego"].dtype))
        return torch.cat(parts, dim=1)


def fused_policy_kwargs(
    forecaster: str | nn.Module = "glppm",
    state: str = "fused",
    net_arch: list[int] | None = None,
    **extractor_kwargs: Any,
) -> dict[str, Any]:
    """``policy_kwargs`` for D3QN's ``MultiInputPolicy`` with a :class:`FusedSectorExtractor`.

    A learned forecaster's name is loaded here (once), and the frozen module itself goes into the kwargs: a saved
    model then rebuilds its extractor from the zip alone, with no weights file outside it. Classical forecasters
    (``cv``, ``ca``, ``imm``) have no weights and stay names.

    Args:
        forecaster: a name of :data:`sb3_uam.prediction.FORECASTER_NAMES`, a ``Forecaster`` module, or ``"none"``.
        state: ``"fused"``, ``"forecast"`` or ``"current"`` (the forecaster is then dropped).
        net_arch: hidden layer sizes of the Q-network (default ``[256, 256]``).
        **extractor_kwargs: explicit geometry for :class:`FusedSectorExtractor` (``dt``, ``forecast_horizon``, ...).
    """
    if state not in STATES:
        raise ValueError(f"state must be one of {list(STATES)}, got {state!r}")
    if state == "current":
        forecaster = NO_FORECASTER
    elif isinstance(forecaster, str):
        from sb3_uam.prediction import LEARNED_FORECASTERS, load_forecaster

        if forecaster.lower() in LEARNED_FORECASTERS:
            # learned weights travel in the kwargs; classical ones stay names (built for the env's geometry)
            forecaster = load_forecaster(forecaster)
    return {
        "features_extractor_class": FusedSectorExtractor,
        "features_extractor_kwargs": {"forecaster": forecaster, "state": state, **extractor_kwargs},
        "net_arch": list(net_arch) if net_arch is not None else [256, 256],
    }
