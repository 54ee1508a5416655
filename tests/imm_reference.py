"""The IMM filter of :class:`sb3_uam.prediction.classical.IMMForecaster` as batched torch ops: the reference
its compiled kernel is tested against (the package's first implementation, kept here word for word)."""

from __future__ import annotations

import torch


def imm_reference_forecast(imm, tracks: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(B, T, 2), (B, T) bool -> (B, k, 2), in the tracks' unit."""
    R = imm.spec.tracking_radius
    T, k = imm.spec.history_length, imm.spec.forecast_horizon
    z = tracks.to(torch.float64) * R  # [m]
    B, M = z.shape[0], imm.F.shape[0]
    F, Q, Pi = imm.F, imm.Q, imm.Pi
    H_idx = torch.tensor([0, 2], device=z.device)
    x = z.new_zeros(B, M, 4)
    P = z.new_zeros(B, M, 4, 4)
    mu = z.new_full((B, M), 1.0 / M)
    started = torch.zeros(B, dtype=torch.bool, device=z.device)
    P0 = torch.diag(
        z.new_tensor([imm.measurement_var, imm.initial_speed_var, imm.measurement_var, imm.initial_speed_var])
    )
    r = imm.measurement_var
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
