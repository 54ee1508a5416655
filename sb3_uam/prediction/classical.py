"""Classical forecasters: constant velocity, constant acceleration, and an IMM Kalman filter.

None of them is trained; each is built for the geometry of a :class:`~sb3_uam.prediction.base.ForecastSpec`.
All take torch batches of any size (the IMM runs a compiled NumPy kernel inside) and handle gappy histories (the time between observations is counted in
steps, and the filter predicts through the gaps).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit

from sb3_uam.envs.sensing import constant_velocity_forecast
from sb3_uam.prediction.base import Forecaster, ForecastSpec


class ConstantVelocityForecaster(Forecaster):
    """Constant velocity from the two newest observations (the environment's own ``constant_velocity_forecast``)."""

    name = "cv"

    def _forecast(self, tracks: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return constant_velocity_forecast(tracks, mask, self.spec.forecast_horizon)[0]


class ConstantAccelerationForecaster(Forecaster):
    """Constant acceleration: the parabola through the three newest observations, extrapolated.

    The three may be unevenly spaced (gaps); with two observations it falls back to constant velocity and
    with one to standing still.
    """

    name = "ca"

    def _forecast(self, tracks: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        T, k = self.spec.history_length, self.spec.forecast_horizon
        steps = torch.arange(T, device=tracks.device)
        none = torch.full_like(steps, -1)
        # the newest three observed slots, newest first
        i0 = torch.where(mask, steps, none).amax(-1)
        i1 = torch.where(mask & (steps < i0[:, None]), steps, none).amax(-1)
        i2 = torch.where(mask & (steps < i1[:, None]), steps, none).amax(-1)
        cv = constant_velocity_forecast(tracks, mask, k)[0]

        def at(i: torch.Tensor) -> torch.Tensor:
            return torch.gather(tracks, 1, i.clamp(min=0)[:, None, None].expand(-1, 1, 2)).squeeze(1)

        p0, p1, p2 = at(i0), at(i1), at(i2)
        t0, t1, t2 = (i.to(tracks.dtype)[:, None, None] for i in (i0, i1, i2))
        t = (T - 1 + torch.arange(1, k + 1, device=tracks.device, dtype=tracks.dtype))[None, :, None]
        # Lagrange basis through (t2, p2), (t1, p1), (t0, p0): exact on any quadratic in time
        safe = i2 >= 0
        d01 = torch.where(safe[:, None, None], t0 - t1, torch.ones_like(t0))
        d02 = torch.where(safe[:, None, None], t0 - t2, torch.ones_like(t0))
        d12 = torch.where(safe[:, None, None], t1 - t2, torch.ones_like(t0))
        l0 = (t - t1) * (t - t2) / (d01 * d02)
        l1 = (t - t0) * (t - t2) / (-d01 * d12)
        l2 = (t - t0) * (t - t1) / (d02 * d12)
        ca = l0 * p0[:, None] + l1 * p1[:, None] + l2 * p2[:, None]
        return torch.where(safe[:, None, None], ca, cv)


class IMMForecaster(Forecaster):
    """Interacting multiple model (IMM) Kalman filter over constant-velocity and coordinated-turn models.

    All models share the state ``[x, vx, y, vy]`` (metres, m/s): one constant-velocity model (white-noise
    acceleration) and coordinated-turn models at fixed turn rates ``+-turn_rates_deg``; each is linear, so
    each is an exact Kalman filter and the IMM mixes them at every step (Blom and Bar-Shalom). The filter
    runs over the whole history, predicting through unobserved slots, then each model extrapolates and the
    forecast is the mixture under the final model probabilities. A compiled (numba) loop over tracks in float64:
    its 4x4 algebra is about 100x cheaper per call than the same filter in batched torch ops.

    :param turn_rates_deg: [deg/s] magnitudes of the coordinated-turn models
    :param cv_accel_std: [m/s^2] white-noise acceleration of the constant-velocity model
    :param ct_accel_std: [m/s^2] white-noise acceleration of the turn models
    :param measurement_std: [m] position measurement noise (the tracks are exact; this keeps the filter well posed)
    :param stay_probability: probability of keeping the same model over one step
    :param initial_speed_std: [m/s] velocity uncertainty at a track's first observation
    """

    name = "imm"

    def __init__(
        self,
        spec: ForecastSpec | None = None,
        turn_rates_deg: tuple[float, ...] = (12.0, 25.0),
        cv_accel_std: float = 1.0,
        ct_accel_std: float = 0.5,
        measurement_std: float = 0.05,
        stay_probability: float = 0.8,
        initial_speed_std: float = 6.0,
    ) -> None:
        super().__init__(spec)
        dt = self.spec.dt
        rates = [0.0] + [s * math.radians(w) for w in turn_rates_deg for s in (1.0, -1.0)]
        F = torch.stack([self._transition(w, dt) for w in rates])  # (M, 4, 4)
        q_std = [cv_accel_std] + [ct_accel_std] * (len(rates) - 1)
        G = torch.tensor([[0.5 * dt * dt, 0.0], [dt, 0.0], [0.0, 0.5 * dt * dt], [0.0, dt]], dtype=torch.float64)
        Q = torch.stack([(G @ G.T) * s * s for s in q_std])
        M = len(rates)
        Pi = torch.full((M, M), (1.0 - stay_probability) / max(M - 1, 1), dtype=torch.float64)
        Pi.fill_diagonal_(stay_probability if M > 1 else 1.0)
        self.register_buffer("F", F, persistent=False)
        self.register_buffer("Q", Q, persistent=False)
        self.register_buffer("Pi", Pi, persistent=False)
        self.measurement_var = measurement_std**2
        self.initial_speed_var = initial_speed_std**2
        self.turn_rates_deg = tuple(turn_rates_deg)

    @staticmethod
    def _transition(omega: float, dt: float) -> torch.Tensor:
        if abs(omega) < 1e-9:
            return torch.tensor([[1, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1]], dtype=torch.float64)
        s, c = math.sin(omega * dt), math.cos(omega * dt)
        return torch.tensor(
            [
                [1, s / omega, 0, -(1 - c) / omega],
                [0, c, 0, -s],
                [0, (1 - c) / omega, 1, s / omega],
                [0, s, 0, c],
            ],
            dtype=torch.float64,
        )

    def _forecast(self, tracks: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        R = self.spec.tracking_radius
        z = np.ascontiguousarray(tracks.detach().cpu().numpy(), dtype=np.float64) * R  # [m]
        observed = np.ascontiguousarray(mask.detach().cpu().numpy(), dtype=np.bool_)
        p0 = np.array([self.measurement_var, self.initial_speed_var, self.measurement_var, self.initial_speed_var])
        F, Q, Pi = (buffer.cpu().numpy() for buffer in (self.F, self.Q, self.Pi))  # the module may sit on a GPU
        out = _imm_kernel(z, observed, F, Q, Pi, self.measurement_var, p0, self.spec.forecast_horizon)
        return torch.from_numpy(out / R).to(device=tracks.device, dtype=tracks.dtype)


@njit(cache=True)
def _apply_transition(F, x, out):  # pragma: no cover - compiled
    """out = F x for one model's 4x4 transition."""
    for d in range(4):
        acc = 0.0
        for e in range(4):
            acc += F[d, e] * x[e]
        out[d] = acc


@njit(cache=True)
def _imm_kernel(z, observed, F, Q, Pi, r, p0, horizon):  # pragma: no cover - compiled
    """The IMM filter and forecast of :class:`IMMForecaster`, one track at a time (4x4 algebra unrolled in loops).

    z (B, T, 2) [m], observed (B, T) bool, F and Q (M, 4, 4), Pi (M, M) row-stochastic, r the measurement variance,
    p0 (4,) the initial covariance diagonal -> (B, horizon, 2) [m].
    """
    B, T = observed.shape
    M = F.shape[0]
    out = np.zeros((B, horizon, 2))
    x = np.zeros((M, 4))
    P = np.zeros((M, 4, 4))
    mu = np.zeros(M)
    c = np.zeros(M)
    w = np.zeros((M, M))
    x_mix = np.zeros((M, 4))
    P_mix = np.zeros((M, 4, 4))
    x_pred = np.zeros((M, 4))
    P_pred = np.zeros((M, 4, 4))
    tmp = np.zeros((4, 4))
    log_post = np.zeros(M)
    x_upd = np.zeros((M, 4))
    P_upd = np.zeros((M, 4, 4))
    for b in range(B):
        x[:] = 0.0
        P[:] = 0.0
        mu[:] = 1.0 / M
        started = False
        for t in range(T):
            # mixing: c_j = sum_i Pi_ij mu_i, w_ij = Pi_ij mu_i / c_j
            for j in range(M):
                acc = 0.0
                for i in range(M):
                    acc += mu[i] * Pi[i, j]
                c[j] = acc
            for i in range(M):
                for j in range(M):
                    w[i, j] = Pi[i, j] * mu[i] / max(c[j], 1e-300)
            for j in range(M):
                for d in range(4):
                    acc = 0.0
                    for i in range(M):
                        acc += w[i, j] * x[i, d]
                    x_mix[j, d] = acc
                for d in range(4):
                    for e in range(4):
                        acc = 0.0
                        for i in range(M):
                            acc += w[i, j] * (P[i, d, e] + (x[i, d] - x_mix[j, d]) * (x[i, e] - x_mix[j, e]))
                        P_mix[j, d, e] = acc
            # predict: x = F x, P = F P F^T + Q
            for m in range(M):
                _apply_transition(F[m], x_mix[m], x_pred[m])
                for d in range(4):
                    for e in range(4):
                        acc = 0.0
                        for f in range(4):
                            acc += F[m, d, f] * P_mix[m, f, e]
                        tmp[d, e] = acc
                for d in range(4):
                    for e in range(4):
                        acc = Q[m, d, e]
                        for f in range(4):
                            acc += tmp[d, f] * F[m, e, f]
                        P_pred[m, d, e] = acc
            obs = observed[b, t]
            if obs and started:
                # update with the position measurement (H picks x and y, rows 0 and 2)
                best = -np.inf
                for m in range(M):
                    s00 = P_pred[m, 0, 0] + r
                    s01 = P_pred[m, 0, 2]
                    s10 = P_pred[m, 2, 0]
                    s11 = P_pred[m, 2, 2] + r
                    det = s00 * s11 - s01 * s10
                    i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
                    v0 = z[b, t, 0] - x_pred[m, 0]
                    v1 = z[b, t, 1] - x_pred[m, 2]
                    for d in range(4):  # K = P H^T S^-1 (4x2)
                        k0 = P_pred[m, d, 0] * i00 + P_pred[m, d, 2] * i10
                        k1 = P_pred[m, d, 0] * i01 + P_pred[m, d, 2] * i11
                        x_upd[m, d] = x_pred[m, d] + k0 * v0 + k1 * v1
                        for e in range(4):  # P - K (P H^T)^T
                            P_upd[m, d, e] = P_pred[m, d, e] - (k0 * P_pred[m, e, 0] + k1 * P_pred[m, e, 2])
                    maha = v0 * (i00 * v0 + i01 * v1) + v1 * (i10 * v0 + i11 * v1)
                    log_post[m] = np.log(max(c[m], 1e-300)) - 0.5 * maha - 0.5 * np.log(det)
                    best = max(best, log_post[m])
                total = 0.0
                for m in range(M):
                    log_post[m] = np.exp(log_post[m] - best)
                    total += log_post[m]
                for m in range(M):
                    mu[m] = log_post[m] / total
                x[:] = x_upd
                P[:] = P_upd
            elif obs:
                # a track's first observation starts its filter: at the measurement, velocity unknown
                for m in range(M):
                    x[m, 0], x[m, 1], x[m, 2], x[m, 3] = z[b, t, 0], 0.0, z[b, t, 1], 0.0
                    P[m] = 0.0
                    for d in range(4):
                        P[m, d, d] = p0[d]
                    mu[m] = 1.0 / M
                started = True
            else:
                x[:] = x_pred
                P[:] = P_pred
                mu[:] = c
        # forecast: each model extrapolates; the mixture under the final probabilities
        for m in range(M):
            x_mix[m] = x[m]
        for step in range(horizon):
            for m in range(M):
                _apply_transition(F[m], x_mix[m], x_pred[m])
                x_mix[m] = x_pred[m]
                out[b, step, 0] += mu[m] * x_mix[m, 0]
                out[b, step, 1] += mu[m] * x_mix[m, 2]
    return out
