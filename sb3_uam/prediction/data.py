"""Training and evaluation data: track histories and their true futures, from the environment itself.

Samples come from ``UAM-v0`` flights (:class:`~sb3_uam.envs.uam_env.UAMEnv`, whose targets are the one
:class:`~sb3_uam.envs.targets.TargetSwarm` model), so the histories have exactly the observation layout,
including the tracking-radius gaps and short histories of targets that just came into range. The UAV flies
toward its goal with random deviations (a different own-motion per flight). For every tracked target at a
step t the sample is

* ``tracks`` (T, 2), ``track_mask`` (T,): the observation row;
* ``future`` (k, 2): the target's true positions at t+1..t+k relative to the UAV's position at t, / tracking radius;
* ``mode``: its intent mode (index into :data:`~sb3_uam.envs.targets.INTENT_NAMES`); ``n_observed``: mask sum.

A target that re-enters the airspace (new track id) within the horizon gives no sample. Flight ``i`` of a
dataset uses ``reset(seed=seed + i)``: evaluation starts at seed 0, validation at 500 000 and training at
1 000 000, so the three never overlap for any sensible size. The same arguments give identical arrays.
Caches are ``.npz`` files under ``$SB3_UAM_CACHE`` or ``~/.cache/sb3_uam/prediction`` (never in the package).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from sb3_uam.envs.config import AirspaceConfig, make_config

EVALUATION_SEED = 0
VALIDATION_SEED = 500_000
TRAINING_SEED = 1_000_000
DATA_VERSION = 1
_KEYS = ("tracks", "track_mask", "future", "mode", "n_observed")


def default_cache_dir() -> Path:
    """``$SB3_UAM_CACHE`` or ``~/.cache/sb3_uam/prediction``."""
    root = os.environ.get("SB3_UAM_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "sb3_uam" / "prediction"


def _goal_action(obs: dict[str, np.ndarray]) -> int:
    """Turn toward the goal at full speed (action = 3 * yaw_index + accel_index, yaw 0 = left)."""
    bearing = float(obs["goal"][0]) * 180.0  # [deg], counter-clockwise from the nose
    yaw_index = 0 if bearing > 10.0 else (2 if bearing < -10.0 else 1)
    return 3 * yaw_index + 2


def _flight(env: Any, seed: int, rng: np.random.Generator, stride: int, max_steps: int) -> dict[str, np.ndarray]:
    """Samples of one flight from ``reset(seed=seed)``."""
    cfg: AirspaceConfig = env.config
    k, R = cfg.forecast_horizon, cfg.tracking_radius
    obs, _ = env.reset(seed=seed)
    deviate = rng.uniform(0.1, 0.6)  # this flight's probability of a random action per step
    steps_obs, steps_rows, steps_uav = [], [], []
    positions, track_ids = [], []
    for _step in range(max_steps + 1):
        steps_obs.append((obs["tracks"], obs["track_mask"]))
        steps_rows.append(np.asarray(env._last["track_rows"]))
        steps_uav.append(env.uav.position.copy())
        positions.append(env.swarm.position.copy())
        track_ids.append(env.swarm.track_id.copy())
        if _step == max_steps:
            break
        action = int(rng.integers(9)) if rng.random() < deviate else _goal_action(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            steps_obs.append((obs["tracks"], obs["track_mask"]))
            steps_rows.append(np.asarray(env._last["track_rows"]))
            steps_uav.append(env.uav.position.copy())
            positions.append(env.swarm.position.copy())
            track_ids.append(env.swarm.track_id.copy())
            break
    positions_a, ids_a = np.stack(positions), np.stack(track_ids)
    modes_now = env.swarm.mode  # a mode changes only on re-entry, and those samples are dropped
    out: dict[str, list[np.ndarray]] = {key: [] for key in _KEYS}
    offset = int(rng.integers(stride))
    for t in range(offset, len(positions) - k, stride):
        rows = steps_rows[t]
        if rows.size == 0:
            continue
        tracks, mask = steps_obs[t]
        n = rows.size
        future_rows = positions_a[t + 1 : t + 1 + k, rows]  # (k, n, 2)
        same = (ids_a[t + 1 : t + 1 + k, rows] == ids_a[t, rows]).all(axis=0)
        keep = np.flatnonzero(same)
        if keep.size == 0:
            continue
        future = (future_rows.transpose(1, 0, 2) - steps_uav[t]) / R
        out["tracks"].append(tracks[:n][keep])
        out["track_mask"].append(mask[:n][keep])
        out["future"].append(future[keep].astype(np.float32))
        out["mode"].append(modes_now[rows[keep]].astype(np.int8))
        out["n_observed"].append(mask[:n][keep].sum(axis=1).astype(np.int16))
    return {key: np.concatenate(v) if v else None for key, v in out.items()}


def generate_dataset(
    n_samples: int,
    seed: int = TRAINING_SEED,
    config: AirspaceConfig | dict[str, Any] | None = None,
    *,
    stride: int = 2,
    max_flight_steps: int = 200,
    cache: bool = True,
    cache_dir: str | os.PathLike | None = None,
    progress: bool = False,
) -> dict[str, np.ndarray]:
    """Draw ``n_samples`` (history, future) pairs from seeded ``UAM-v0`` flights.

    Args:
        n_samples: how many samples (the last flight is cut to fit).
        seed: seed of the first flight; flight ``i`` uses ``seed + i`` (and the policy's generator ``seed``).
        config: the airspace (an ``AirspaceConfig`` or keyword dict; default: the defaults).
        stride: [steps] keep every ``stride``-th step of a flight (neighbouring steps are near duplicates).
        max_flight_steps: [steps] a flight stops after this many steps, so a dataset spans many flights.
        cache: load from / save to an ``.npz`` cache keyed by every argument.
        cache_dir: where the caches live (default :func:`default_cache_dir`).
        progress: show a tqdm bar.

    Returns:
        ``tracks`` (N, T, 2) float32, ``track_mask`` (N, T) float32, ``future`` (N, k, 2) float32,
        ``mode`` (N,) int8, ``n_observed`` (N,) int16.

    Raises:
        ValueError: ``n_samples`` below 1, or ``stride``/``max_flight_steps`` below 1.
    """
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        raise ValueError(f"n_samples must be an integer >= 1, got {n_samples!r}")
    if stride < 1 or max_flight_steps < 1:
        raise ValueError(f"stride and max_flight_steps must be >= 1 steps, got {stride} and {max_flight_steps}")
    if config is None:
        config = AirspaceConfig()
    elif isinstance(config, dict):
        config = make_config(**config)
    key = json.dumps(
        {
            "v": DATA_VERSION,
            "n": int(n_samples),
            "seed": int(seed),
            "stride": stride,
            "max": max_flight_steps,
            "config": repr(config),
        },
        sort_keys=True,
    )
    digest = hashlib.sha256(key.encode()).hexdigest()[:16]
    path = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    file = path / f"tracks_seed{seed}_n{n_samples}_{digest}.npz"
    if cache and file.exists():
        with np.load(file) as data:
            return {k: data[k] for k in _KEYS}

    from sb3_uam.envs.uam_env import UAMEnv  # the real environment: same target model, same sensing

    env = UAMEnv(forecaster="none", **{f: getattr(config, f) for f in config.__dataclass_fields__})
    rng = np.random.default_rng(seed)
    chunks: dict[str, list[np.ndarray]] = {k: [] for k in _KEYS}
    have, flight = 0, 0
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n_samples, desc=f"trajectories seed {seed}", unit="sample")
    while have < n_samples:
        part = _flight(env, seed + flight, rng, stride, max_flight_steps)
        flight += 1
        if part["tracks"] is None:
            continue
        take = min(len(part["tracks"]), n_samples - have)
        for k in _KEYS:
            chunks[k].append(part[k][:take])
        have += take
        if bar is not None:
            bar.update(take)
    if bar is not None:
        bar.close()
    env.close()
    data = {k: np.concatenate(v) for k, v in chunks.items()}
    if cache:
        path.mkdir(parents=True, exist_ok=True)
        tmp = file.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, **data)
        os.replace(tmp, file)
    return data
