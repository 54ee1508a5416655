"""Classical forecasters: constant velocity, constant acceleration, and an IMM Kalman filter.

None of them is trained; each is built for the geometry of a :class:`~sb3_uam.prediction.base.ForecastSpec`.
All work in torch on any batch and handle gappy histories (the time between observations is counted in
steps, and the filter predicts through the gaps).
"""

from __future__ import annotations

import math

import torch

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
    forecast is the mixture under the final model probabilities. Vectorised over tracks in torch (float64).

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
        T, k = self.spec.history_length, self.spec.forecast_horizon
        z = tracks.to(torch.float64) * R  # [m]
        B, M = z.shape[0], self.F.shape[0]
        F, Q, Pi = self.F, self.Q, self.Pi
        H_idx = torch.tensor([0, 2], device=z.device)
        x = z.new_zeros(B, M, 4)
        P = z.new_zeros(B, M, 4, 4)
        mu = z.new_full((B, M), 1.0 / M)
        started = torch.zeros(B, dtype=torch.bool, device=z.device)
        P0 = torch.diag(
            z.new_tensor([self.measurement_var, self.initial_speed_var, self.measurement_var, self.initial_speed_var])
        )
        r = self.measurement_var
        eye2 = torch.eye(2, dtype=z.dtype, device=z.device)
        for t in range(T):
            obs = mask[:, t]
            zt = z[:, t]
            # mixing: c_j = sum_i Pi_ij mu_i, mu_{i|j} = Pi_ij mu_i / c_j
            c = mu @ Pi  # (B, M)
            w = Pi[None] * mu[:, :, None] / c.clamp_min(1e-300)[:, None, :]  # (B, i, j)
            x_mix = torch.einsum("bij,bid->bjd", w, x)
            dx = x[:, :, None, :] - x_mix[:, None, :, :]  # (B, i, j, 4)
            P_mix = torch.einsum("bij,bijde->bjde", w, P[:, :, None] + dx[..., :, None] * dx[..., None, :])
            # predict
            x_pred = torch.einsum("mde,bme->bmd", F, x_mix)
            P_pred = F[None] @ P_mix @ F.transpose(1, 2)[None] + Q[None]
            # update with the position measurement where observed
            S = P_pred[:, :, H_idx][:, :, :, H_idx] + r * eye2  # (B, M, 2, 2)
            PHt = P_pred[:, :, :, H_idx]  # (B, M, 4, 2)
            S_inv = torch.linalg.inv(S)
            K = PHt @ S_inv
            innov = zt[:, None, :] - x_pred[:, :, H_idx]  # (B, M, 2)
            x_upd = x_pred + (K @ innov[..., None]).squeeze(-1)
            P_upd = P_pred - K @ PHt.transpose(-1, -2)
            maha = (innov[..., None, :] @ S_inv @ innov[..., :, None]).squeeze(-1).squeeze(-1)
            log_like = -0.5 * maha - 0.5 * torch.logdet(S)
            log_post = torch.log(c.clamp_min(1e-300)) + log_like
            mu_upd = torch.softmax(log_post, dim=-1)
            update = (obs & started)[:, None]
            x_new = torch.where(update[..., None], x_upd, x_pred)
            P_new = torch.where(update[..., None, None], P_upd, P_pred)
            mu_new = torch.where(update, mu_upd, c)
            # a track's first observation starts its filter: at the measurement, velocity unknown
            first = (obs & ~started)[:, None]
            x_init = torch.zeros_like(x)
            x_init[:, :, 0], x_init[:, :, 2] = zt[:, None, 0], zt[:, None, 1]
            x = torch.where(first[..., None], x_init, x_new)
            P = torch.where(first[..., None, None], P0.expand_as(P), P_new)
            mu = torch.where(first, mu.new_full((B, M), 1.0 / M), mu_new)
            started = started | obs
        # forecast: each model extrapolates; the mixture under the final probabilities
        out = []
        xf = x
        for _ in range(k):
            xf = torch.einsum("mde,bme->bmd", F, xf)
            out.append((mu[..., None] * xf[:, :, H_idx]).sum(1))
        return (torch.stack(out, 1) / R).to(tracks.dtype)
