"""Sensing: sector geometry, airspace-edge ranging, track histories and the constant-velocity forecast.

The sector functions are the single source of truth for the geometry: the environment, the reward, the
features extractor, the planners and the explanations all call them. They accept NumPy arrays or torch
tensors with any leading batch shape and return the same kind.

Sector ``i`` (0-based here, ``i + 1`` in names) covers relative bearings ``[i w, (i + 1) w)`` counted
counter-clockwise from the nose, ``w = 2 pi / n_sectors``: sector 1 is left front, sector 5 behind and
sector 9 right front for nine sectors.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi


def _is_torch(x: Any) -> bool:
    return type(x).__module__.startswith("torch")


def _to_numpy(x: Any) -> np.ndarray:
    return x.detach().cpu().numpy() if _is_torch(x) else np.asarray(x)


def _like(result: np.ndarray, reference: Any) -> Any:
    """Return ``result`` as the array kind of ``reference`` (NumPy float stays float64, torch keeps dtype and device)."""
    if _is_torch(reference):
        import torch

        return torch.from_numpy(result).to(device=reference.device, dtype=reference.dtype)
    return result


def _batched(x: Any, trailing: int) -> tuple[np.ndarray, tuple[int, ...]]:
    """``x`` as a contiguous float64 array with its leading dimensions flattened, and those dimensions."""
    array = _to_numpy(x)
    lead = array.shape[: array.ndim - trailing]
    flat = (int(np.prod(lead)), *array.shape[array.ndim - trailing :])  # not -1: zero targets must reshape too
    return np.ascontiguousarray(array.reshape(flat), dtype=np.float64), lead


# ---- compiled kernels: the one implementation of the geometry ------------------------------------------------
@njit(cache=True)
def _sector_of(dx: float, dy: float, heading: float, n_sectors: int) -> int:
    bearing = math.atan2(dy, dx) - heading
    bearing -= TWO_PI * math.floor(bearing / TWO_PI)
    index = int(bearing / (TWO_PI / n_sectors))
    # A bearing a hair below 2 pi can round to n_sectors: it belongs to the last sector.
    return min(max(index, 0), n_sectors - 1)


@njit(cache=True)
def _fold_nearest(sectors: np.ndarray, dx: float, dy: float, heading: float, radius: float, n_sectors: int) -> None:
    """Fold one offset (dx, dy) [m] into a row of sector distances (/ ``radius``): the nearer one stays."""
    distance = math.sqrt(dx * dx + dy * dy) / radius
    if distance >= 1.0:
        return
    s = _sector_of(dx, dy, heading, n_sectors)
    if distance < sectors[s]:
        sectors[s] = distance


@njit(cache=True)
def _sector_index_kernel(rel: np.ndarray, heading: np.ndarray, n_sectors: int) -> np.ndarray:
    out = np.empty(rel.shape[:2], np.int64)
    for b in range(rel.shape[0]):
        for m in range(rel.shape[1]):
            out[b, m] = _sector_of(rel[b, m, 0], rel[b, m, 1], heading[b], n_sectors)
    return out


@njit(cache=True)
def _sector_distances_kernel(
    rel: np.ndarray, valid: np.ndarray, heading: np.ndarray, radius: float, n_sectors: int
) -> np.ndarray:
    out = np.ones((rel.shape[0], n_sectors))
    for b in range(rel.shape[0]):
        for m in range(rel.shape[1]):
            if not valid[b, m]:
                continue
            _fold_nearest(out[b], rel[b, m, 0], rel[b, m, 1], heading[b], radius, n_sectors)
    return out


@njit(cache=True)
def _edge_distances_kernel(position: np.ndarray, heading: np.ndarray, size: float, radius: float, n_sectors: int) -> np.ndarray:
    out = np.zeros((position.shape[0], n_sectors))
    width = TWO_PI / n_sectors
    for b in range(position.shape[0]):
        x, y = position[b, 0], position[b, 1]
        if x < 0.0 or x > size or y < 0.0 or y > size:
            continue  # outside the airspace: the edge is here
        for s in range(n_sectors):
            angle = heading[b] + (s + 0.5) * width
            c, sn = math.cos(angle), math.sin(angle)
            distance = math.inf
            if c > 0.0:
                distance = min(distance, (size - x) / c)
            elif c < 0.0:
                distance = min(distance, -x / c)
            if sn > 0.0:
                distance = min(distance, (size - y) / sn)
            elif sn < 0.0:
                distance = min(distance, -y / sn)
            out[b, s] = min(distance / radius, 1.0)
    return out


@njit(cache=True)
def _cv_forecast_kernel(tracks: np.ndarray, mask: np.ndarray, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    B, T = mask.shape
    forecast = np.zeros((B, horizon, 2))
    valid = np.zeros(B, np.bool_)
    for b in range(B):
        last = -1
        previous = -1
        for t in range(T - 1, -1, -1):
            if mask[b, t] > 0.5:
                if last < 0:
                    last = t
                else:
                    previous = t
                    break
        if last < 0:
            continue
        valid[b] = True
        vx = vy = 0.0
        if previous >= 0:
            gap = last - previous
            vx = (tracks[b, last, 0] - tracks[b, previous, 0]) / gap
            vy = (tracks[b, last, 1] - tracks[b, previous, 1]) / gap
        for h in range(horizon):
            lead = (T - 1 - last) + h + 1
            forecast[b, h, 0] = tracks[b, last, 0] + vx * lead
            forecast[b, h, 1] = tracks[b, last, 1] + vy * lead
    return forecast, valid


@njit(cache=True)
def _observe_kernel(
    target_xy, uav_xy, heading, lead_xy, size, perception_radius, tracking_radius, n_sectors, max_tracks,
    history_xy, history_seen, newest, sense_boundary,
):  # fmt: skip
    """The environment's whole sensing step in one compiled call (the same geometry kernels as above).

    Returns ``(sectors, edge, forecast_edge, tracks, track_mask, rows, n_rows, nearest_m)``: the sector state
    (targets and, with ``sense_boundary``, the edge), the edge distances now and from ``lead_xy``, the K
    nearest tracked targets' histories relative to ``uav_xy`` / tracking radius (newest last) with their mask
    and swarm rows, and the distance to the nearest target.
    """
    n_targets, length = history_seen.shape
    rel = np.empty((1, n_targets, 2))
    distance = np.empty(n_targets)
    nearest = math.inf
    for i in range(n_targets):
        rel[0, i, 0] = target_xy[i, 0] - uav_xy[0]
        rel[0, i, 1] = target_xy[i, 1] - uav_xy[1]
        distance[i] = math.hypot(rel[0, i, 0], rel[0, i, 1])
        nearest = min(nearest, distance[i])
    headings = np.array([heading])
    sectors = _sector_distances_kernel(rel, np.ones((1, n_targets), np.bool_), headings, perception_radius, n_sectors)[0]
    if sense_boundary:
        both = np.empty((2, 2))
        both[0, 0], both[0, 1], both[1, 0], both[1, 1] = uav_xy[0], uav_xy[1], lead_xy[0], lead_xy[1]
        edges = _edge_distances_kernel(both, np.array([heading, heading]), size, perception_radius, n_sectors)
        edge, forecast_edge = edges[0], edges[1]
        for s in range(n_sectors):
            sectors[s] = min(sectors[s], edge[s])
    else:
        edge, forecast_edge = np.ones(n_sectors), np.ones(n_sectors)
    order = np.argsort(distance, kind="mergesort")
    rows = np.zeros(max_tracks, np.int64)
    tracks = np.zeros((max_tracks, length, 2), np.float32)
    track_mask = np.zeros((max_tracks, length), np.float32)
    n_rows = 0
    for j in range(min(max_tracks, n_targets)):
        i = order[j]
        if distance[i] >= tracking_radius:
            break
        rows[n_rows] = i
        for t in range(length):
            slot = (newest + 1 + t) % length
            if history_seen[i, slot]:
                tracks[n_rows, t, 0] = (history_xy[i, slot, 0] - uav_xy[0]) / tracking_radius
                tracks[n_rows, t, 1] = (history_xy[i, slot, 1] - uav_xy[1]) / tracking_radius
                track_mask[n_rows, t] = 1.0
        n_rows += 1
    return sectors, edge, forecast_edge, tracks, track_mask, rows, n_rows, nearest


@njit(cache=True)
def _forecast_state_kernel(forecast_xy, scale, uav_velocity, lead_time, heading, radius, n_sectors, forecast_edge):
    """Forecast sector state of (M, 2) forecast offsets (x ``scale`` gives metres) against the UAV's extrapolation.

    Returns ``(forecast_sectors, nearest_m)``; ``forecast_edge`` (n,) is folded in (pass ones to leave it out).
    """
    sectors = np.ones(n_sectors)
    nearest = math.inf
    for i in range(forecast_xy.shape[0]):
        dx = forecast_xy[i, 0] * scale - uav_velocity[0] * lead_time
        dy = forecast_xy[i, 1] * scale - uav_velocity[1] * lead_time
        nearest = min(nearest, math.hypot(dx, dy))
        _fold_nearest(sectors, dx, dy, heading, radius, n_sectors)
    for s in range(n_sectors):
        sectors[s] = min(sectors[s], forecast_edge[s])
    return sectors, nearest


@njit(cache=True)
def _batch_forecast_state_kernel(
    final, batch_index, ego, forecast_edge, tracking_radius, speed_limit, lead_time, radius, n_sectors
):
    """Forecast sector states of a batch, from the (M, 2) forecasts at t+k of its valid tracks (observation unit).

    ``batch_index`` (M,) names each track's observation; ``ego`` (B, 2) is heading / pi, speed / ``speed_limit``.
    The same float64 steps as :func:`forecast_sector_distances` (so the same numbers), in one pass; float32 out.
    """
    n_obs = ego.shape[0]
    out = np.ones((n_obs, n_sectors))
    heading = np.empty(n_obs)
    shift = np.empty((n_obs, 2))
    for b in range(n_obs):
        heading[b] = np.float64(ego[b, 0]) * math.pi
        speed = np.float64(ego[b, 1]) * speed_limit
        shift[b, 0] = speed * math.cos(heading[b]) * lead_time
        shift[b, 1] = speed * math.sin(heading[b]) * lead_time
    for i in range(final.shape[0]):
        b = batch_index[i]
        dx = np.float64(final[i, 0]) * tracking_radius - shift[b, 0]
        dy = np.float64(final[i, 1]) * tracking_radius - shift[b, 1]
        _fold_nearest(out[b], dx, dy, heading[b], radius, n_sectors)
    result = np.empty((n_obs, n_sectors), np.float32)
    for b in range(n_obs):
        for s in range(n_sectors):
            result[b, s] = min(out[b, s], np.float64(forecast_edge[b, s]))
    return result


# ---- public geometry (NumPy or torch in, the same kind out) --------------------------------------------------
def sector_index(rel_xy: Any, heading: Any, n_sectors: int = 9) -> Any:
    """0-based sector of each offset (..., M, 2) seen from a UAV with ``heading`` (...,)."""
    rel, lead = _batched(rel_xy, 2)
    h = np.broadcast_to(_to_numpy(heading), lead).reshape(-1).astype(np.float64)
    index = _sector_index_kernel(rel, h, n_sectors).reshape((*lead, rel.shape[1]))
    if _is_torch(rel_xy):
        import torch

        return torch.from_numpy(index).to(rel_xy.device)
    return index


def sector_distances(rel_xy: Any, valid: Any, heading: Any, radius: float, n_sectors: int = 9) -> Any:
    """Distance to the nearest valid offset per sector, / ``radius``; 1 where a sector holds none within range.

    :param rel_xy: (..., M, 2) world-frame offsets from the UAV [m]
    :param valid: (..., M) which offsets are real
    :param heading: (...,) UAV heading [rad]
    :return: (..., n_sectors) in [0, 1]
    """
    rel, lead = _batched(rel_xy, 2)
    ok = np.ascontiguousarray(np.broadcast_to(_to_numpy(valid), (*lead, rel.shape[1])).reshape(rel.shape[:2]), dtype=np.bool_)
    h = np.ascontiguousarray(np.broadcast_to(_to_numpy(heading), lead).reshape(-1), dtype=np.float64)
    out = _sector_distances_kernel(rel, ok, h, float(radius), int(n_sectors))
    return _like(out.reshape((*lead, n_sectors)), rel_xy)


def bisector_angles(heading: Any, n_sectors: int = 9) -> Any:
    """World-frame angle [rad] of each sector's bisector, (..., n_sectors)."""
    offsets = (np.arange(n_sectors) + 0.5) * (TWO_PI / n_sectors)
    return _like(np.asarray(_to_numpy(heading), dtype=np.float64)[..., None] + offsets, heading)


def edge_distances(position: Any, heading: Any, airspace_size_m: float, radius: float, n_sectors: int = 9) -> Any:
    """Distance from ``position`` (..., 2) [m] to the airspace edge along each sector bisector, / ``radius``, clipped to 1.

    A position outside the airspace reads 0 in every sector.
    """
    pos, lead = _batched(position, 1)
    h = np.ascontiguousarray(np.broadcast_to(_to_numpy(heading), lead).reshape(-1), dtype=np.float64)
    out = _edge_distances_kernel(pos, h, float(airspace_size_m), float(radius), int(n_sectors))
    return _like(out.reshape((*lead, n_sectors)), position)


def forecast_sector_distances(
    forecast_rel_xy: Any,
    valid: Any,
    heading: Any,
    uav_velocity: Any,
    lead_time_s: float,
    radius: float,
    n_sectors: int = 9,
    forecast_edge: Any | None = None,
) -> Any:
    """The forecast sector state: targets' forecast positions at t+k against the UAV's own constant-velocity extrapolation.

    :param forecast_rel_xy: (..., M, 2) forecast target positions at t+k, relative to the UAV's position at t [m]
    :param valid: (..., M) which forecasts are real
    :param heading: (...,) UAV heading at t [rad]: the sectors stay in the current body frame
    :param uav_velocity: (..., 2) UAV world-frame velocity at t [m/s]
    :param lead_time_s: k * dt [s]
    :param forecast_edge: (..., n_sectors) edge distances from the extrapolated position, or None
    :return: (..., n_sectors) in [0, 1]
    """
    rel_future = forecast_rel_xy - uav_velocity[..., None, :] * lead_time_s
    sectors = sector_distances(rel_future, valid, heading, radius, n_sectors)
    if forecast_edge is not None:
        sectors = sectors.minimum(forecast_edge) if _is_torch(sectors) else np.minimum(sectors, forecast_edge)
    return sectors


def batch_forecast_sector_distances(
    final_xy: np.ndarray,
    batch_index: np.ndarray,
    ego: np.ndarray,
    forecast_edge: np.ndarray,
    tracking_radius: float,
    uav_speed_limit: float,
    lead_time_s: float,
    radius: float,
) -> np.ndarray:
    """:func:`forecast_sector_distances` of a batch of observations in one compiled pass (same steps, same numbers).

    :param final_xy: (M, 2) forecast positions at t+k of the batch's valid tracks, observation unit (/ tracking radius)
    :param batch_index: (M,) which observation each track belongs to
    :param ego: (B, 2) the observations' ``ego``: heading / pi, speed / ``uav_speed_limit``
    :param forecast_edge: (B, n) edge distances from the extrapolated position (its width sets n)
    :return: (B, n) float32 in [0, 1]
    """
    edge = np.ascontiguousarray(forecast_edge, dtype=np.float32)
    return _batch_forecast_state_kernel(
        np.ascontiguousarray(final_xy, dtype=np.float32),
        np.ascontiguousarray(batch_index, dtype=np.int64),
        np.ascontiguousarray(ego, dtype=np.float32),
        edge,
        float(tracking_radius),
        float(uav_speed_limit),
        float(lead_time_s),
        float(radius),
        edge.shape[1],
    )


def constant_velocity_forecast(tracks: Any, mask: Any, horizon: int) -> tuple[Any, Any]:
    """Constant-velocity forecast of track histories for steps 1..``horizon`` after the newest slot.

    The velocity is the displacement between the two newest observations over the steps between them, so
    gappy histories work; a single observation forecasts a target standing still; no observation gives 0.

    :param tracks: (..., T, 2) positions, newest last (any unit)
    :param mask: (..., T) where ``tracks`` holds an observation
    :return: ``(forecast, valid)``: (..., horizon, 2) positions and (...,) whether the track had any observation
    """
    tr, lead = _batched(tracks, 2)
    m = np.ascontiguousarray(_to_numpy(mask).reshape(tr.shape[:2]), dtype=np.float64)
    forecast, valid = _cv_forecast_kernel(tr, m, int(horizon))
    forecast = _like(forecast.reshape((*lead, horizon, 2)), tracks)
    valid = valid.reshape(lead)
    if _is_torch(tracks):
        import torch

        valid = torch.from_numpy(valid).to(tracks.device)
    return forecast, valid


@njit(cache=True)
def _record_kernel(history_xy, history_seen, slot, positions, observer_xy, radius, new_track):
    for i in range(positions.shape[0]):
        if new_track[i]:
            history_seen[i, :] = False
        history_xy[i, slot, 0] = positions[i, 0]
        history_xy[i, slot, 1] = positions[i, 1]
        history_seen[i, slot] = math.hypot(positions[i, 0] - observer_xy[0], positions[i, 1] - observer_xy[1]) < radius


class TrackHistory:
    """Ring buffer of every target's observed positions over the last ``length`` steps.

    A target is observed at a step when it lies within the tracking radius; a target that re-entered the
    airspace is a new track and loses its history.
    """

    def __init__(self, n_targets: int, length: int) -> None:
        self.length = length
        self.positions = np.zeros((n_targets, length, 2))
        self.observed = np.zeros((n_targets, length), dtype=bool)
        self.newest = length - 1  # slot of the newest step

    def record(self, positions: np.ndarray, observer_xy: np.ndarray, radius: float, new_track: np.ndarray | None = None) -> None:
        """Push one step: targets at ``positions`` (N, 2) [m] are observed when within ``radius`` of ``observer_xy``.

        ``new_track`` (N,) marks rows whose history belongs to an old track and is cleared first.
        """
        if new_track is None:
            new_track = np.zeros(len(positions), np.bool_)
        self.newest = (self.newest + 1) % self.length
        _record_kernel(self.positions, self.observed, self.newest, positions, observer_xy, float(radius), new_track)

    def window(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Histories of ``rows``, oldest first: ((R, T, 2) positions [m], (R, T) observed)."""
        order = (self.newest + 1 + np.arange(self.length)) % self.length
        return self.positions[rows][:, order], self.observed[rows][:, order]
