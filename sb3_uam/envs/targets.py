"""The target motion model: non-cooperative birds and off-nominal drones with three intent modes.

One piece of code, used by the environment and by the predictor's data generator alike. Every update is
vectorised over targets; all randomness comes from the generator passed in.

Modes (drawn at spawn with ``intent_mix``):

* ``WANDER`` (the paper's model): acceleration ~ U[-2, 2] m/s^2 and yaw rate ~ U[-45, 45] deg/s, held for
  U[1, 4] s, then drawn again;
* ``TRANSIT``: steers toward a waypoint with a bounded yaw rate, the wander perturbation on top at reduced
  amplitude, and draws a new waypoint on arrival;
* ``LOITER``: circles at a yaw rate of +-U[10, 30] deg/s with speed noise.

A target leaving the airspace re-enters at a random boundary point heading inward, as a new track.
Targets never react to the UAV.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from sb3_uam.envs.config import AirspaceConfig

WANDER, TRANSIT, LOITER = 0, 1, 2
INTENT_NAMES = ("wander", "transit", "loiter")


@dataclass(frozen=True)
class TargetModelParams:
    """Parameters of the target motion model (units in the comments)."""

    airspace_size_m: float = 1000.0  # [m]
    min_speed: float = 1.0  # [m/s]
    max_speed: float = 10.0  # [m/s]
    intent_mix: tuple[float, float, float] = (0.5, 0.3, 0.2)
    wander_acceleration: float = 2.0  # [m/s^2] bound of the held acceleration
    wander_yaw_rate_deg: float = 45.0  # [deg/s] bound of the held yaw rate
    hold_time_s: tuple[float, float] = (1.0, 4.0)  # [s] how long a wander command is held
    transit_perturbation: float = 0.3  # wander amplitude factor on top of transit steering
    transit_max_yaw_rate_deg: float = 20.0  # [deg/s] steering toward the waypoint
    transit_gain: float = 1.0  # [1/s] yaw rate per radian of bearing error
    transit_arrival_m: float = 20.0  # [m] a waypoint this close counts as reached
    loiter_yaw_rate_deg: tuple[float, float] = (10.0, 30.0)  # [deg/s] circling rate magnitude
    loiter_speed_noise: float = 0.5  # [m/s^2] bound of the loiterer's held acceleration
    reentry_spread_deg: float = 60.0  # [deg] re-entry heading within this of the inward normal

    def kernel_constants(self) -> np.ndarray:
        """The parameters the compiled step reads, packed (angles in radians)."""
        return np.array(
            [
                self.wander_acceleration,
                math.radians(self.wander_yaw_rate_deg),
                *self.hold_time_s,
                self.transit_perturbation,
                math.radians(self.transit_max_yaw_rate_deg),
                self.transit_gain,
                self.transit_arrival_m,
                self.loiter_speed_noise,
                self.min_speed,
                self.max_speed,
                self.airspace_size_m,
            ]  # fmt: skip
        )

    @classmethod
    def from_config(cls, config: AirspaceConfig) -> TargetModelParams:
        """The model parameters an environment with ``config`` uses."""
        return cls(
            airspace_size_m=config.airspace_size_m,
            min_speed=config.target_min_speed,
            max_speed=config.target_speed_limit,
            intent_mix=tuple(config.intent_mix),
        )


@njit(cache=True)
def wrap_scalar(angle: float) -> float:
    """Wrap one angle [rad] to [-pi, pi) (compiled, callable from Python and from the kernels)."""
    wrapped = (angle + math.pi) % (2.0 * math.pi) - math.pi
    return wrapped - 2.0 * math.pi if wrapped >= math.pi else wrapped  # rounding can land on +pi exactly


@njit(cache=True)
def _advance_targets(
    position, heading, speed, mode, acceleration, yaw_rate, hold_left, waypoint, loiter_rate, uniforms, dt, constants
):  # fmt: skip
    """One step of every target, in place (compiled; the vectorised body of :meth:`TargetSwarm.step`).

    ``constants`` packs the model's parameters in the order of :meth:`TargetModelParams.kernel_constants`.
    Returns the masks of transit targets that reached their waypoint and of targets that left the airspace.
    """
    (wander_acceleration, wander_yaw_rate, hold_lo, hold_hi, transit_perturbation, transit_max_yaw_rate,
     transit_gain, transit_arrival_m, loiter_speed_noise, min_speed, max_speed, size) = (
        constants[0], constants[1], constants[2], constants[3], constants[4], constants[5],
        constants[6], constants[7], constants[8], constants[9], constants[10], constants[11])  # fmt: skip
    n = position.shape[0]
    arrived = np.zeros(n, np.bool_)
    left = np.zeros(n, np.bool_)
    for i in range(n):
        hold_left[i] -= dt
        if hold_left[i] <= 0.0:
            if mode[i] == LOITER:
                acc_bound, yaw_bound = loiter_speed_noise, 0.0
            elif mode[i] == TRANSIT:
                acc_bound, yaw_bound = wander_acceleration * transit_perturbation, wander_yaw_rate * transit_perturbation
            else:
                acc_bound, yaw_bound = wander_acceleration, wander_yaw_rate
            acceleration[i] = (2.0 * uniforms[0, i] - 1.0) * acc_bound
            yaw_rate[i] = (2.0 * uniforms[1, i] - 1.0) * yaw_bound
            hold_left[i] = hold_lo + (hold_hi - hold_lo) * uniforms[2, i]
        yaw = yaw_rate[i]
        if mode[i] == TRANSIT:
            error = math.atan2(waypoint[i, 1] - position[i, 1], waypoint[i, 0] - position[i, 0]) - heading[i]
            error = wrap_scalar(error)
            yaw += min(max(transit_gain * error, -transit_max_yaw_rate), transit_max_yaw_rate)
        elif mode[i] == LOITER:
            yaw += loiter_rate[i]
        h = heading[i] + yaw * dt
        heading[i] = wrap_scalar(h)
        speed[i] = min(max(speed[i] + acceleration[i] * dt, min_speed), max_speed)
        position[i, 0] += speed[i] * math.cos(heading[i]) * dt
        position[i, 1] += speed[i] * math.sin(heading[i]) * dt
        x, y = position[i, 0], position[i, 1]
        if mode[i] == TRANSIT:
            arrived[i] = math.hypot(waypoint[i, 0] - x, waypoint[i, 1] - y) < transit_arrival_m
        left[i] = x < 0.0 or x > size or y < 0.0 or y > size
    return arrived, left


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles [rad] to [-pi, pi) (arrays; :func:`wrap_scalar` for one float)."""
    wrapped = (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi
    wrapped = np.where(wrapped >= np.pi, wrapped - 2.0 * np.pi, wrapped)  # rounding can land on +pi exactly
    return float(wrapped) if wrapped.ndim == 0 else wrapped


class TargetSwarm:
    """State and motion of all targets, as flat arrays (one row per target).

    :param params: the motion model's parameters
    :param n_targets: how many targets fly (constant: leavers re-enter)
    :param rng: the generator every draw comes from (the swarm keeps it)
    :param clear_of: optional ``(point_xy, radius_m)``: no target spawns this close to the point
    """

    def __init__(
        self,
        params: TargetModelParams,
        n_targets: int,
        rng: np.random.Generator,
        clear_of: tuple[np.ndarray, float] | None = None,
    ) -> None:
        self.params = params
        self._constants = params.kernel_constants()
        self.n = int(n_targets)
        self.rng = rng
        n = self.n
        self.position = np.zeros((n, 2))  # [m]
        self.heading = np.zeros(n)  # [rad]
        self.speed = np.zeros(n)  # [m/s]
        self.mode = np.zeros(n, dtype=np.int8)
        self.acceleration = np.zeros(n)  # [m/s^2] held command
        self.yaw_rate = np.zeros(n)  # [rad/s] held perturbation command
        self.hold_left = np.zeros(n)  # [s]
        self.waypoint = np.zeros((n, 2))  # [m] transit goal
        self.loiter_rate = np.zeros(n)  # [rad/s]
        self.track_id = np.arange(n, dtype=np.int64)
        self._next_track_id = n
        everyone = np.arange(n)
        self._spawn(everyone, self._uniform_positions(n))
        self.heading[everyone] = rng.uniform(-np.pi, np.pi, n)
        if clear_of is not None and n:
            point, radius = np.asarray(clear_of[0], dtype=float), float(clear_of[1])
            for _ in range(1000):
                close = np.flatnonzero(np.hypot(*(self.position - point).T) < radius)
                if close.size == 0:
                    break
                self.position[close] = self._uniform_positions(close.size)

    # ---- spawning -----------------------------------------------------------------------------------------
    def _uniform_positions(self, count: int) -> np.ndarray:
        return self.rng.uniform(0.0, self.params.airspace_size_m, (count, 2))

    def _spawn(self, idx: np.ndarray, position: np.ndarray) -> None:
        """Give the targets ``idx`` a fresh mode, speed and commands at ``position`` (heading set by the caller)."""
        p, m = self.params, idx.size
        u = self.rng.random((6, m))  # one draw for everything a spawn needs
        self.position[idx] = position
        self.mode[idx] = np.searchsorted(np.cumsum(p.intent_mix)[:2], u[0], side="right")
        self.speed[idx] = p.min_speed + (p.max_speed - p.min_speed) * u[1]
        self.hold_left[idx] = 0.0  # draws a command on the next step
        self.waypoint[idx] = p.airspace_size_m * u[2:4].T
        lo, hi = np.radians(p.loiter_yaw_rate_deg)
        self.loiter_rate[idx] = np.where(u[4] < 0.5, -1.0, 1.0) * (lo + (hi - lo) * u[5])

    def _reenter(self, idx: np.ndarray) -> None:
        """Targets ``idx`` left the airspace: re-enter at random boundary points, heading inward, as new tracks."""
        p, m = self.params, idx.size
        u = self.rng.random((3, m))
        side = np.minimum((4 * u[0]).astype(np.int64), 3)  # 0: x=0, 1: x=L, 2: y=0, 3: y=L
        along = p.airspace_size_m * u[1]
        edge = np.where(side % 2 == 0, 0.0, p.airspace_size_m)
        position = np.where((side < 2)[:, None], np.stack([edge, along], 1), np.stack([along, edge], 1))
        inward = np.array([0.0, np.pi, 0.5 * np.pi, -0.5 * np.pi])[side]
        spread = np.radians(p.reentry_spread_deg)
        self._spawn(idx, position)
        self.heading[idx] = wrap_angle(inward + spread * (2.0 * u[2] - 1.0))
        self.track_id[idx] = self._next_track_id + np.arange(m)
        self._next_track_id += m

    # ---- motion -------------------------------------------------------------------------------------------
    @property
    def velocity(self) -> np.ndarray:
        """[m/s] (n, 2) world-frame velocities."""
        return self.speed[:, None] * np.stack([np.cos(self.heading), np.sin(self.heading)], 1)

    def step(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance all targets by ``dt`` seconds.

        Within a step each target moves on a straight line (commands first, then motion), so closest
        approach within the step is exact.

        :return: ``(start, end, reentered)``: positions at the step's start and its straight-line end
            (before re-entry) [m], and the mask of targets that left and re-entered as new tracks
        """
        # The same amount of randomness every step, whoever needs it, so the stream is easy to reason about.
        uniforms = self.rng.random((3, self.n))
        start = self.position.copy()
        arrived, left = _advance_targets(
            self.position, self.heading, self.speed, self.mode, self.acceleration, self.yaw_rate, self.hold_left,
            self.waypoint, self.loiter_rate, uniforms, float(dt), self._constants,
        )  # fmt: skip
        end = self.position.copy()
        n_arrived, n_left = arrived.sum(), left.sum()
        if n_arrived:
            self.waypoint[arrived] = self._uniform_positions(int(n_arrived))
        if n_left:
            self._reenter(np.flatnonzero(left))
        return start, end, left

    def copy(self) -> TargetSwarm:
        """An independent copy, generator included: stepping it shows the true future of this swarm."""
        return copy.deepcopy(self)


__all__ = [
    "INTENT_NAMES",
    "LOITER",
    "TRANSIT",
    "WANDER",
    "TargetModelParams",
    "TargetSwarm",
    "wrap_angle",
    "wrap_scalar",
]
