"""Learned forecasters: GLPPM (the paper's series structure 1), its variants, and recurrent baselines.

All share one input encoding and one output head (:class:`LearnedForecaster`):

* input per history slot (5 channels): position relative to the newest observation, the step displacement
  from the previous slot (0 unless both are observed), and the mask itself, so gaps are visible;
* output: the k displacements from the newest observed position, added back to it.

Only the sequence encoder differs:

* ``glppm``: LSTM stack (LEB, local extraction block) -> linear -> Mamba stack (GAB, global association block);
* ``series2``: Mamba -> linear -> LSTM;  ``parallel``: LSTM and Mamba side by side, fused by a linear layer;
* ``lstm``, ``mamba``: one kind of stack alone;  ``gru``: a GRU stack (in the spirit of RT-GRU).

The Mamba blocks are :mod:`mambapy.mamba`'s ``ResidualBlock`` (wrapped, not rewritten).
"""

from __future__ import annotations

import inspect
from typing import Any

import torch
from mambapy.mamba import MambaConfig, ResidualBlock, RMSNorm
from torch import nn
from torch.nn import functional as F

from sb3_uam.prediction.base import Forecaster, ForecastSpec, last_observed

N_INPUT_CHANNELS = 5


class GlobalAssociationBlock(nn.Module):
    """A stack of mambapy Mamba residual blocks with a final RMS norm: (B, L, d_model) -> (B, L, d_model).

    :param parallel_scan: mambapy's parallel scan (``True``) or its sequential loop (``False``); for T = 20
        on a CPU the sequential loop is faster (see ``docs/prediction.md``), and both compute the same thing.
    """

    def __init__(
        self, d_model: int, n_layers: int, d_state: int = 4, expand: int = 2, d_conv: int = 4, parallel_scan: bool = False
    ) -> None:
        super().__init__()
        self.config = MambaConfig(
            d_model=d_model, n_layers=n_layers, d_state=d_state, expand_factor=expand, d_conv=d_conv, pscan=parallel_scan
        )
        self.layers = nn.ModuleList([ResidualBlock(self.config) for _ in range(n_layers)])
        self.norm = RMSNorm(d_model, self.config.rms_norm_eps)

    def set_parallel_scan(self, enabled: bool) -> None:
        """Switch every block between the parallel and the sequential selective scan."""
        self.config.pscan = bool(enabled)
        for layer in self.layers:
            layer.mixer.config.pscan = bool(enabled)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self.layers:
            x = layer(x)
        return self.norm(x)

    def forward_last(self, x: torch.Tensor, time_major: bool = False) -> torch.Tensor:
        """``forward(x)[:, -1]``, computing the last block at the final position only: (B, L, d) -> (B, d).

        With ``time_major`` the input is (L, B, d) instead (what an LSTM's output is in memory, so no copy is made).

        The selective scan's final state has a closed form, ``h_L = sum_t exp(A (S_L - S_t)) delta_t B_t x_t`` with
        ``S_t`` the cumulative step sizes, and the output reads it only through ``C_L``, so
        ``y = sum_t delta_t x_t * sum_n exp(A_n (S_L - S_t)) B_tn C_Ln``: no step-by-step loop runs and no state is
        kept. This is what the forecasters read, and it is the bulk of their cost on a CPU, so it is written for
        PyTorch's CPU kernels at these small sizes: every large tensor keeps ED innermost and contiguous (broadcasting
        along a strided innermost axis is several times slower), the 4-tap causal depthwise convolution is K fused
        multiply-adds (cheaper than a oneDNN call), a rank-1 ``dt_proj`` is one multiply-add instead of a matmul.
        Matches the full forward to float rounding, gradients included (tested).
        """
        seq = 0 if time_major else 1
        if len(self.layers) > 1:
            x = x.transpose(0, 1) if time_major else x
            for layer in self.layers[:-1]:
                x = layer(x)
            x = x.transpose(0, 1) if time_major else x
        block = self.layers[-1]
        mixer = block.mixer
        cfg = mixer.config
        length, inner = x.shape[seq], cfg.d_inner
        xz = mixer.in_proj(_rms_norm(block.norm, x))
        xs, z_last = xz[..., :inner], xz.select(seq, -1)[:, inner:]
        weight = mixer.conv1d.weight[:, 0].T.contiguous()  # (K, ED): causal depthwise filter, newest tap last
        taps = weight.shape[0]
        padded = F.pad(xs, (0, 0) * (2 - seq) + (taps - 1, 0))  # zeros before the first step
        bias = mixer.conv1d.bias if mixer.conv1d.bias is not None else torch.zeros_like(weight[0])
        conv = torch.addcmul(bias, padded.narrow(seq, 0, length), weight[0])
        for j in range(1, taps):
            conv = torch.addcmul(conv, padded.narrow(seq, j, length), weight[j])
        xs = F.silu(conv)  # (B, L, ED)
        delta, b, c = torch.split(mixer.x_proj(xs), [cfg.dt_rank, cfg.d_state, cfg.d_state], dim=-1)
        delta, b, c = mixer._apply_layernorms(delta, b, c)
        if cfg.dt_rank == 1:
            delta = torch.addcmul(mixer.dt_proj.bias, delta, mixer.dt_proj.weight[:, 0])
        else:
            delta = F.linear(delta, mixer.dt_proj.weight, mixer.dt_proj.bias)
        delta = F.softplus(delta)  # (B, L, ED)
        cumulative = delta.cumsum(seq)
        rate = torch.exp(mixer.A_log.float()).T.contiguous()  # (N, ED): -A
        elapsed = cumulative.narrow(seq, length - 1, 1) - cumulative  # S_L - S_t
        decay = torch.exp(elapsed.unsqueeze(-2) * -rate)  # (B, L, N, ED)
        readout = (b * c.narrow(seq, length - 1, 1)).unsqueeze(-1)  # (B, L, N, 1): B_t C_L per state
        y = ((decay * readout).sum(-2) * (delta * xs)).sum(seq) + mixer.D.float() * xs.select(seq, -1)
        out = mixer.out_proj(y * F.silu(z_last)) + x.select(seq, -1)
        return _rms_norm(self.norm, out)


def _rms_norm(norm: RMSNorm, x: torch.Tensor) -> torch.Tensor:
    """mambapy's ``RMSNorm`` through PyTorch's ``rms_norm`` (same formula, one dispatched call instead of five)."""
    weight = getattr(norm, "weight", None)
    return F.rms_norm(x, (x.shape[-1],), weight, norm.eps)


class LearnedForecaster(Forecaster):
    """Shared encoding and head; subclasses build ``self.encoder`` mapping (B, T, C) -> (B, width) summaries.

    :param spec: geometry the weights are trained for
    :param position_scale_m: [m] unit of the network's positions and displacements
    :param arch: architecture keyword arguments (saved with the weights)
    """

    learned = True

    def __init__(self, spec: ForecastSpec | None = None, position_scale_m: float = 15.0, **arch: Any) -> None:
        super().__init__(spec)
        self.position_scale_m = float(position_scale_m)
        # the resolved sizes (defaults included) travel with the weights, so a later default change cannot break them
        defaults = {
            k: v.default for k, v in inspect.signature(self._build).parameters.items() if v.default is not inspect.Parameter.empty
        }
        self.arch = {**defaults, "head_hidden": 64, **arch}
        width = self._build(**self.arch)
        hidden = int(self.arch["head_hidden"])
        k = self.spec.forecast_horizon
        self.head = nn.Sequential(nn.Linear(width, hidden), nn.SiLU(), nn.Linear(hidden, 2 * k))

    def _build(self, **arch: Any) -> int:  # pragma: no cover - abstract
        raise NotImplementedError

    def _encode(self, features: torch.Tensor) -> torch.Tensor:  # pragma: no cover - abstract
        raise NotImplementedError

    def features(self, tracks: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, T, 5) network input and (B, 2) newest observed position (tracks unit)."""
        scale = self.spec.tracking_radius / self.position_scale_m
        m = mask.to(tracks.dtype)
        _, p_last = last_observed(tracks, mask)
        rel = (tracks - p_last[:, None]) * m[..., None] * scale
        both = m[:, 1:] * m[:, :-1]
        step = (tracks[:, 1:] - tracks[:, :-1]) * both[..., None] * (3.0 * scale)
        step = torch.cat([step.new_zeros(step.shape[0], 1, 2), step], 1)
        return torch.cat([rel, step, m[..., None]], -1), p_last

    def _forecast(self, tracks: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        features, p_last = self.features(tracks, mask)
        summary = self._encode(features)
        displacement = self.head(summary).view(-1, self.spec.forecast_horizon, 2)
        return p_last[:, None] + displacement * (self.position_scale_m / self.spec.tracking_radius)


def _rnn(kind: str, n_in: int, hidden: int, layers: int) -> nn.Module:
    cls = {"lstm": nn.LSTM, "gru": nn.GRU}[kind]
    return cls(n_in, hidden, num_layers=layers, batch_first=True)


class GLPPM(LearnedForecaster):
    """The paper's series structure 1: LSTM stack (LEB) -> linear -> Mamba stack (GAB) -> head.

    The head reads the newest GAB output beside the newest LEB output (a skip from the local block).
    """

    name = "glppm"

    def _build(
        self, lstm_hidden: int = 64, lstm_layers: int = 1, d_model: int = 16, mamba_layers: int = 1, d_state: int = 4, **_: Any
    ) -> int:
        self.leb = _rnn("lstm", N_INPUT_CHANNELS, lstm_hidden, lstm_layers)
        self.bridge = nn.Linear(lstm_hidden, d_model)
        self.gab = GlobalAssociationBlock(d_model, mamba_layers, d_state)
        return d_model + lstm_hidden

    def _encode(self, features: torch.Tensor) -> torch.Tensor:
        local, _ = self.leb(features)
        # time-major through the bridge and the GAB: the LSTM's output is (T, B, H) in memory
        glob = self.gab.forward_last(self.bridge(local.transpose(0, 1)), time_major=True)
        return torch.cat([glob, local[:, -1]], -1)


class Series2(LearnedForecaster):
    """Series structure 2: Mamba stack -> linear -> LSTM stack -> head."""

    name = "series2"

    def _build(
        self, lstm_hidden: int = 64, lstm_layers: int = 1, d_model: int = 16, mamba_layers: int = 1, d_state: int = 4, **_: Any
    ) -> int:
        self.embed = nn.Linear(N_INPUT_CHANNELS, d_model)
        self.gab = GlobalAssociationBlock(d_model, mamba_layers, d_state)
        self.bridge = nn.Linear(d_model, d_model)
        self.leb = _rnn("lstm", d_model, lstm_hidden, lstm_layers)
        return lstm_hidden

    def _encode(self, features: torch.Tensor) -> torch.Tensor:
        glob = self.gab(self.embed(features))
        local, _ = self.leb(self.bridge(glob))
        return local[:, -1]


class Parallel(LearnedForecaster):
    """Parallel structure: LSTM stack and Mamba stack side by side on the same input, fused by a linear layer."""

    name = "parallel"

    def _build(
        self, lstm_hidden: int = 64, lstm_layers: int = 1, d_model: int = 16, mamba_layers: int = 1, d_state: int = 4, **_: Any
    ) -> int:
        self.leb = _rnn("lstm", N_INPUT_CHANNELS, lstm_hidden, lstm_layers)
        self.embed = nn.Linear(N_INPUT_CHANNELS, d_model)
        self.gab = GlobalAssociationBlock(d_model, mamba_layers, d_state)
        self.fuse = nn.Sequential(nn.Linear(lstm_hidden + d_model, lstm_hidden), nn.SiLU())
        return lstm_hidden

    def _encode(self, features: torch.Tensor) -> torch.Tensor:
        local, _ = self.leb(features)
        return self.fuse(torch.cat([local[:, -1], self.gab.forward_last(self.embed(features))], -1))


class LSTMForecaster(LearnedForecaster):
    """An LSTM stack alone."""

    name = "lstm"

    def _build(self, lstm_hidden: int = 64, lstm_layers: int = 2, **_: Any) -> int:
        self.leb = _rnn("lstm", N_INPUT_CHANNELS, lstm_hidden, lstm_layers)
        return lstm_hidden

    def _encode(self, features: torch.Tensor) -> torch.Tensor:
        return self.leb(features)[0][:, -1]


class GRUForecaster(LearnedForecaster):
    """A GRU stack (in the spirit of RT-GRU, the paper's Table 5 baseline)."""

    name = "gru"

    def _build(self, gru_hidden: int = 64, gru_layers: int = 2, **_: Any) -> int:
        self.rnn = _rnn("gru", N_INPUT_CHANNELS, gru_hidden, gru_layers)
        return gru_hidden

    def _encode(self, features: torch.Tensor) -> torch.Tensor:
        return self.rnn(features)[0][:, -1]


class MambaForecaster(LearnedForecaster):
    """A Mamba stack alone."""

    name = "mamba"

    def _build(self, d_model: int = 24, mamba_layers: int = 2, d_state: int = 4, **_: Any) -> int:
        self.embed = nn.Linear(N_INPUT_CHANNELS, d_model)
        self.gab = GlobalAssociationBlock(d_model, mamba_layers, d_state)
        return d_model

    def _encode(self, features: torch.Tensor) -> torch.Tensor:
        return self.gab.forward_last(self.embed(features))


LEARNED_CLASSES: dict[str, type[LearnedForecaster]] = {
    cls.name: cls for cls in (GLPPM, Series2, Parallel, LSTMForecaster, MambaForecaster, GRUForecaster)
}


def build_learned(name: str, spec: ForecastSpec | None = None, **arch: Any) -> LearnedForecaster:
    """A freshly initialised learned forecaster ``name`` (``arch`` overrides its sizes)."""
    if name not in LEARNED_CLASSES:
        raise ValueError(f"learned forecaster must be one of {sorted(LEARNED_CLASSES)}, got {name!r}")
    return LEARNED_CLASSES[name](spec, **arch)


def set_parallel_scan(model: nn.Module, enabled: bool) -> None:
    """Switch every Mamba stack inside ``model`` between parallel and sequential scan."""
    for module in model.modules():
        if isinstance(module, GlobalAssociationBlock):
            module.set_parallel_scan(enabled)
