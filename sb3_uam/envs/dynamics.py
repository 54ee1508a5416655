"""UAV kinematics, the action table, and exact closest-approach tests within a step.

Within a decision step the UAV (and every target) moves on a straight line: commands change heading and
speed at the start of the step, then the body moves at the new velocity. Contacts are therefore found
exactly by solving for the first time two straight-line motions come within a distance, so nothing
tunnels through another at high closing speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from sb3_uam.envs.targets import wrap_scalar

YAW_SIGNS = (1.0, 0.0, -1.0)  # left (counter-clockwise), straight, right
ACCEL_SIGNS = (-1.0, 0.0, 1.0)  # decelerate, hold speed, accelerate
N_ACTIONS = len(YAW_SIGNS) * len(ACCEL_SIGNS)
_YAW_WORDS = ("left", "straight", "right")
_ACCEL_WORDS = ("decelerate", "hold", "accelerate")
ACTION_NAMES = tuple(f"{y}-{a}" for y in _YAW_WORDS for a in _ACCEL_WORDS)


def action_signs(action: int) -> tuple[float, float]:
    """Yaw sign (+1 left) and acceleration sign of a ``Discrete(9)`` action: ``action = 3 * yaw_index + accel_index``."""
    return YAW_SIGNS[action // 3], ACCEL_SIGNS[action % 3]


@dataclass
class UAVState:
    """The own aircraft: position [m], heading [rad, world frame, counter-clockwise from +x], speed [m/s]."""

    position: np.ndarray
    heading: float
    speed: float

    @property
    def velocity(self) -> np.ndarray:
        """[m/s] world-frame velocity."""
        return np.array([self.speed * math.cos(self.heading), self.speed * math.sin(self.heading)])

    def copy(self) -> UAVState:
        return UAVState(self.position.copy(), float(self.heading), float(self.speed))


def apply_command(
    state: UAVState, yaw_rate: float, acceleration: float, dt: float, min_speed: float, max_speed: float
) -> np.ndarray:
    """Turn, change speed (clamped to [min_speed, max_speed]), then fly straight for ``dt``; return the start position."""
    start = state.position
    heading = state.heading + yaw_rate * dt
    state.heading = wrap_scalar(heading)
    state.speed = min(max(state.speed + acceleration * dt, min_speed), max_speed)
    state.position = start + state.velocity * dt
    return start


@njit(cache=True)
def first_contact_time(rel_start: np.ndarray, rel_velocity: np.ndarray, radius: float, duration: float) -> np.ndarray:
    """First time in [0, duration] at which ``|rel_start + rel_velocity t| <= radius``; inf where never.

    :param rel_start: (M, 2) offsets at the step's start [m]
    :param rel_velocity: (M, 2) relative velocities [m/s]
    """
    out = np.full(rel_start.shape[0], np.inf)
    for i in range(rel_start.shape[0]):
        px, py, vx, vy = rel_start[i, 0], rel_start[i, 1], rel_velocity[i, 0], rel_velocity[i, 1]
        c = px * px + py * py - radius * radius
        if c <= 0.0:
            out[i] = 0.0
            continue
        a = vx * vx + vy * vy
        b = 2.0 * (px * vx + py * vy)
        disc = b * b - 4.0 * a * c
        if a > 0.0 and disc >= 0.0:
            t = (-b - math.sqrt(disc)) / (2.0 * a)
            if 0.0 <= t <= duration:
                out[i] = t
    return out


@njit(cache=True)
def min_distance_in_step(rel_start: np.ndarray, rel_velocity: np.ndarray, duration: float) -> np.ndarray:
    """Smallest ``|rel_start + rel_velocity t|`` over t in [0, duration], per row [m]."""
    out = np.empty(rel_start.shape[0])
    for i in range(rel_start.shape[0]):
        px, py, vx, vy = rel_start[i, 0], rel_start[i, 1], rel_velocity[i, 0], rel_velocity[i, 1]
        a = vx * vx + vy * vy
        t = 0.0
        if a > 0.0:
            t = min(max(-(px * vx + py * vy) / a, 0.0), duration)
        out[i] = math.hypot(px + vx * t, py + vy * t)
    return out


@njit(cache=True)
def step_events(
    target_start, target_end, uav_start, uav_velocity, goal, dt, collision_distance, goal_radius, size, safe_distance,
    reentered, inside_safe,
):  # fmt: skip
    """Everything that happens within one step, from straight-line motion of the UAV and the targets.

    Returns ``(t_collision, t_goal, t_boundary, min_separation, new_near_misses)``: the first contact times
    [s] (inf where none), the closest approach to any target [m] and how many targets came within
    ``safe_distance`` this step that were not already inside it. Updates ``inside_safe`` in place.
    """
    rel_start = target_start - uav_start
    rel_velocity = (target_end - target_start) / dt - uav_velocity
    t_collision = np.inf
    if rel_start.shape[0]:
        t_collision = first_contact_time(rel_start, rel_velocity, collision_distance, dt).min()
    separation = min_distance_in_step(rel_start, rel_velocity, dt)
    new_near = 0
    for i in range(separation.shape[0]):
        inside = separation[i] < safe_distance and not reentered[i]
        if inside and not inside_safe[i]:
            new_near += 1
        inside_safe[i] = inside
    min_separation = separation.min() if separation.shape[0] else np.inf
    to_goal = (uav_start - goal).reshape(1, 2)
    t_goal = first_contact_time(to_goal, uav_velocity.reshape(1, 2), goal_radius, dt)[0]
    return t_collision, t_goal, exit_time(uav_start, uav_velocity, size, dt), min_separation, new_near


@njit(cache=True)
def exit_time(start: np.ndarray, velocity: np.ndarray, size: float, duration: float) -> float:
    """First time in [0, duration] a straight flight from ``start`` leaves the square [0, size]^2; inf if it stays."""
    t = np.inf
    for axis in range(2):
        p, v = start[axis], velocity[axis]
        if p < 0.0 or p > size:
            return 0.0
        if v > 0.0:
            t = min(t, (size - p) / v)
        elif v < 0.0:
            t = min(t, -p / v)
    return t if t < duration else np.inf
