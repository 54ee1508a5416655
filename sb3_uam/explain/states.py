"""Decision states from seeded flights: the agent flies, and every step's fused state and scene are recorded.

The fused state is the features extractor's own output (what the Q-head sees). The scene (targets, forecasts, goal,
and for every sector the point that sets its distance) is kept in the UAV's body frame, x forward and y left, so the
plots can place each sector feature's contribution where its nearest target is.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from sb3_uam.envs import sensing
from sb3_uam.envs.uam_env import UAMEnv
from sb3_uam.evaluation.runner import VALIDATION_SEED
from sb3_uam.explain.shap_values import QValueHead

SOURCE_NONE, SOURCE_TARGET, SOURCE_EDGE = 0, 1, 2  # what sets a sector's distance: nothing in range, a target, the edge
_MATCH = 1e-4  # a sector distance (/ radius) within this of a target's is set by that target


@dataclass
class Scene:
    """The situation of one decision, in the UAV's body frame (x forward, y left) [m]."""

    targets: np.ndarray  # (M, 2) targets within the tracking radius now
    track_now: np.ndarray  # (Q, 2) newest observed position of each tracked target (rows of the forecast)
    forecast: np.ndarray  # (Q, 2) each tracked target's forecast position at t+k, relative to the UAV now; (0, 2) without
    uav_future: np.ndarray  # (2,) the UAV's own constant-velocity position at t+k
    goal: np.ndarray  # (2,) the goal
    sector_points: np.ndarray  # (n, 2) the point setting each current sector's distance, NaN where the sector is empty
    sector_source: np.ndarray  # (n,) SOURCE_* of each current sector
    forecast_points: np.ndarray  # (n, 2) the same for the forecast sectors, relative to the UAV now
    forecast_source: np.ndarray  # (n,)


@dataclass
class DecisionStates:
    """Every recorded decision of a set of flights."""

    features: np.ndarray  # (N, F) the extractor's output
    q_values: np.ndarray  # (N, A) the Q-head's output
    actions: np.ndarray  # (N,) the greedy action taken
    seeds: np.ndarray  # (N,) the flight's seed
    steps: np.ndarray  # (N,) the step within the flight (0 = after reset)
    scenes: list[Scene]
    outcomes: dict[int, str]  # seed -> how the flight ended

    def __len__(self) -> int:
        return len(self.actions)

    def index_of(self, seed: int, step: int) -> int:
        """The row of decision ``step`` of flight ``seed``.

        Raises:
            ValueError: that flight or step was not recorded.
        """
        hit = np.flatnonzero((self.seeds == seed) & (self.steps == step))
        if len(hit) == 0:
            steps = self.steps[self.seeds == seed]
            known = f"steps 0..{int(steps.max())}" if len(steps) else f"flights {sorted(self.outcomes)}"
            raise ValueError(f"decision {seed}:{step} was not recorded (recorded: {known})")
        return int(hit[0])


def _to_body(offsets: np.ndarray, heading: float) -> np.ndarray:
    """World-frame offsets (..., 2) in the body frame (x forward, y left)."""
    c, s = math.cos(heading), math.sin(heading)
    x, y = offsets[..., 0], offsets[..., 1]
    return np.stack([c * x + s * y, -s * x + c * y], axis=-1)


def defining_points(body: np.ndarray, sector_values: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """For each sector, the point (body frame) that sets its distance ``sector_values`` (/ ``radius``).

    The nearest of ``body`` (M, 2) in the sector when its distance matches; else, for a sector closer than 1, the edge
    point on the sector's bisector at that distance (boundary sensing); NaN for an empty sector.
    """
    n = len(sector_values)
    points = np.full((n, 2), np.nan)
    source = np.zeros(n, np.int64)
    nearest = np.full(n, np.inf)
    if len(body):
        index = sensing.sector_index(body[None], np.zeros(1), n)[0]
        distance = np.hypot(body[:, 0], body[:, 1]) / radius
        for m in np.argsort(distance):
            if distance[m] < nearest[index[m]]:
                nearest[index[m]] = distance[m]
                points[index[m]] = body[m]
    bisectors = sensing.bisector_angles(0.0, n)
    for s in range(n):
        value = float(sector_values[s])
        if value >= 1.0:
            points[s] = np.nan
        elif abs(nearest[s] - value) <= _MATCH:
            source[s] = SOURCE_TARGET
        else:
            source[s] = SOURCE_EDGE
            points[s] = value * radius * np.array([math.cos(bisectors[s]), math.sin(bisectors[s])])
    return points, source


def check_geometry(extractor: Any, env: UAMEnv) -> None:
    """Refuse an environment whose geometry (dt, k, radii, speed limit, sectors) differs from the extractor's.

    Raises:
        ValueError: a field disagrees (named, with both values); pass matching ``--env-kwargs``.
    """
    geometry = getattr(extractor, "geometry", None)
    if geometry is None or not dataclasses.is_dataclass(geometry):
        return
    for item in dataclasses.fields(geometry):
        ours, theirs = getattr(geometry, item.name), getattr(env.config, item.name, None)
        if theirs is not None and not math.isclose(float(ours), float(theirs), rel_tol=1e-9):
            raise ValueError(
                f"the environment's {item.name}={theirs!r} disagrees with the agent's ({item.name}={ours!r}); "
                "fly it in the airspace it was trained for (leave that env kwarg out)"
            )


def _forecast_offsets(extractor: Any, obs: dict[str, np.ndarray], env: UAMEnv) -> tuple[np.ndarray, np.ndarray]:
    """(newest observed, forecast at t+k) world-frame offsets [m] of the tracked targets, by the agent's forecaster."""
    cfg = env.config
    mask = obs["track_mask"]
    rows = np.flatnonzero((mask > 0.5).any(-1))
    tracks = obs["tracks"][rows]
    newest = np.array([tracks[i, np.flatnonzero(mask[r] > 0.5)[-1]] for i, r in enumerate(rows)]).reshape(-1, 2)
    forecaster = getattr(extractor, "forecaster", None)
    if forecaster is not None and len(rows):
        with torch.no_grad():
            final = forecaster(torch.as_tensor(tracks), torch.as_tensor(mask[rows]))[:, -1].double().numpy()
    elif env._last.get("forecast_final") is not None:
        final = np.asarray(env._last["forecast_final"])[: len(rows)]  # the environment's (reward's) forecaster
    else:
        final = np.zeros((0, 2))
    return newest * cfg.tracking_radius, final * cfg.tracking_radius


def _scene(env: UAMEnv, obs: dict[str, np.ndarray], features: np.ndarray, names: tuple[str, ...], extractor: Any) -> Scene:
    cfg, uav = env.config, env.uav
    heading, radius, n = uav.heading, cfg.perception_radius, cfg.n_sectors
    rel = env.swarm.position - uav.position
    near = np.hypot(rel[:, 0], rel[:, 1]) < cfg.tracking_radius
    targets = _to_body(rel[near], heading)
    newest, final = _forecast_offsets(extractor, obs, env)
    lead = cfg.dt * cfg.forecast_horizon
    uav_future = np.array([uav.speed * lead, 0.0])
    index = {name: i for i, name in enumerate(names)}
    current_cols = [index.get(f"sector_{s + 1}") for s in range(n)]
    forecast_cols = [index.get(f"forecast_sector_{s + 1}") for s in range(n)]
    empty = (np.full((n, 2), np.nan), np.zeros(n, np.int64))
    if all(c is not None for c in current_cols):
        sector_points, sector_source = defining_points(targets[np.hypot(*targets.T) < radius], features[current_cols], radius)
    else:
        sector_points, sector_source = empty
    forecast_body = _to_body(final, heading) if len(final) else np.zeros((0, 2))
    if all(c is not None for c in forecast_cols) and len(forecast_body) == len(newest):
        # the forecast sectors measure from the UAV's own extrapolated position: find the points there, then shift back
        points, forecast_source = defining_points(forecast_body - uav_future, features[forecast_cols], radius)
        forecast_points = points + uav_future
    else:
        forecast_points, forecast_source = empty
    return Scene(
        targets=targets,
        track_now=_to_body(newest, heading),
        forecast=forecast_body,
        uav_future=uav_future,
        goal=_to_body(np.asarray(env.goal) - uav.position, heading),
        sector_points=sector_points,
        sector_source=sector_source,
        forecast_points=forecast_points,
        forecast_source=forecast_source,
    )


def collect_states(
    model: Any,
    head: QValueHead,
    feature_names: tuple[str, ...],
    n_flights: int,
    seed: int = VALIDATION_SEED,
    env_kwargs: dict[str, Any] | None = None,
    max_steps: int | None = None,
) -> DecisionStates:
    """Fly the agent greedily on seeds ``seed .. seed + n_flights - 1`` and record every decision.

    The action is the argmax of ``head`` on the extractor's output, which is the model's own deterministic action.

    Args:
        model: a DQN-family model with ``q_net`` and ``policy.obs_to_tensor``.
        head: its :class:`QValueHead` (float32).
        feature_names: the extractor's feature names.
        n_flights: flights to fly (>= 1).
        seed: first seed; validation seeds (>= 500000) keep explanations off the reported evaluation seeds.
        env_kwargs: :class:`~sb3_uam.envs.UAMEnv` parameters (``density``, ``sense_boundary``, ...).
        max_steps: stop a flight after this many decisions (default: fly to its end).

    Raises:
        ValueError: an argument out of range.
    """
    if not isinstance(n_flights, int) or n_flights < 1:
        raise ValueError(f"n_flights must be an integer >= 1, got {n_flights!r}")
    if seed < VALIDATION_SEED:
        raise ValueError(
            f"seed must be >= {VALIDATION_SEED} (validation seeds); seeds below are the reported evaluation seeds, got {seed}"
        )
    env = UAMEnv(**(env_kwargs or {}))
    q_net = model.q_net
    q_net.set_training_mode(False)
    extractor = q_net.features_extractor
    check_geometry(extractor, env)
    device = next(iter(q_net.parameters())).device
    features, q_values, actions, seeds, steps, scenes = [], [], [], [], [], []
    outcomes: dict[int, str] = {}
    for s in range(seed, seed + n_flights):
        obs, _ = env.reset(seed=s)
        step, done, info = 0, False, {}
        while not done:
            # straight to the extractor: a space with stored forecast sectors would otherwise demand that key
            obs_tensor = {key: torch.as_tensor(value[None], dtype=torch.float32, device=device) for key, value in obs.items()}
            with torch.no_grad():
                feature = extractor(obs_tensor).to("cpu", torch.float32)
                q = head(feature)[0].numpy()
            feature = feature[0].numpy()
            action = int(np.argmax(q))
            features.append(feature)
            q_values.append(q)
            actions.append(action)
            seeds.append(s)
            steps.append(step)
            scenes.append(_scene(env, obs, feature, feature_names, extractor))
            obs, _, terminated, truncated, info = env.step(action)
            step += 1
            done = terminated or truncated or (max_steps is not None and step >= max_steps)
        outcomes[s] = info.get("outcome", "stopped")
    env.close()
    return DecisionStates(
        features=np.asarray(features, np.float64),
        q_values=np.asarray(q_values, np.float64),
        actions=np.asarray(actions, np.int64),
        seeds=np.asarray(seeds, np.int64),
        steps=np.asarray(steps, np.int64),
        scenes=scenes,
        outcomes=outcomes,
    )


__all__ = ["DecisionStates", "Scene", "collect_states", "defining_points"]
