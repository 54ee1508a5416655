"""Fast CPU inference of a frozen forecaster's position at t+k, for the small batches of one vectorised step.

The fused sector state needs one position per track, the forecast at t+k, for the ~25 valid tracks of a vectorised
step. At that size PyTorch's cost is per operator, not arithmetic: a traced GLPPM call is ~130 small ATen ops at
3-15 us each in a training loop (the LSTM, one op, is a third of it). A :class:`FinalPositionRunner` answers the
same question in fewer steps:

* :class:`GLPPMRunner` (GLPPM with one Mamba layer, the shipped architecture): the network input is one compiled
  kernel, the LSTM PyTorch's own (oneDNN) op, and the bridge, the Mamba block at the last position (the closed form
  of :meth:`~sb3_uam.prediction.models.GlobalAssociationBlock.forward_last`) and the head are four compiled kernels
  around PyTorch's vectorised SiLU, softplus and exp, applied in place to the kernels' arrays (numba's own exp is
  scalar, ~10x slower). About 10 steps a call; equal to the module's forecast to float32 rounding (tested), not bit
  for bit (the sums run in another order).
* :class:`ModuleRunner` (every other forecaster): the module itself, as a TorchScript trace where the trace
  reproduces it bit for bit.

:func:`final_position_runner` picks one. Both take and return NumPy arrays.
"""

from __future__ import annotations

import warnings

import numpy as np
import torch
from numba import njit
from torch import nn

from sb3_uam.prediction.models import GLPPM, LearnedForecaster

__all__ = ["FinalPositionRunner", "GLPPMRunner", "ModuleRunner", "final_position_runner"]


class FinalPositionRunner:
    """``runner(tracks (M, T, 2) float32, observed (M, T) bool) -> (M, 2) float32``: each track's forecast at t+k.

    Same frame and unit as the forecaster (relative to the UAV now, / tracking radius); a track without any
    observation forecasts 0, as :class:`~sb3_uam.prediction.Forecaster` does.
    """

    def __call__(self, tracks: np.ndarray, observed: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


def _probe(batch: int, history_length: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Random gappy histories (newest slot observed) for checking a trace against its module."""
    tracks = torch.randn(batch, history_length, 2, generator=generator) * 0.3
    mask = (torch.rand(batch, history_length, generator=generator) > 0.2).float()
    mask[:, -1] = 1.0
    return tracks * mask[..., None], mask


def traced_for_inference(forecaster: nn.Module, history_length: int) -> nn.Module:
    """A TorchScript trace of a frozen learned forecaster (no Python dispatch per op), or the module itself.

    The trace is kept only when it reproduces the module bit for bit on probe batches of several sizes; classical
    forecasters (which leave torch for NumPy) and anything that fails to trace stay as they are.
    """
    if not getattr(forecaster, "learned", False):
        return forecaster
    generator = torch.Generator().manual_seed(0)
    try:
        with warnings.catch_warnings(), torch.no_grad():
            warnings.simplefilter("ignore")  # tracer and deprecation chatter
            traced = torch.jit.freeze(
                torch.jit.trace(forecaster, _probe(24, history_length, generator), check_trace=False).eval()
            )
            for batch in (1, 7, 40):
                tracks, mask = _probe(batch, history_length, generator)
                if not torch.equal(traced(tracks, mask), forecaster(tracks, mask)):
                    return forecaster
    except Exception:  # noqa: BLE001 - any tracing failure just means the eager module runs
        return forecaster
    return traced


class ModuleRunner(FinalPositionRunner):
    """Any forecaster module, traced where exact (see :func:`traced_for_inference`); the last forecast step."""

    def __init__(self, forecaster: nn.Module, trace: bool = True) -> None:
        self.forecaster = forecaster
        history_length = int(forecaster.spec.history_length) if hasattr(forecaster, "spec") else 0
        self._run = traced_for_inference(forecaster, history_length) if trace and history_length else forecaster

    def __call__(self, tracks: np.ndarray, observed: np.ndarray) -> np.ndarray:
        parameter = next(self.forecaster.parameters(), None)
        device = parameter.device if parameter is not None else torch.device("cpu")
        inputs = (torch.from_numpy(tracks).to(device), torch.from_numpy(observed.astype(np.float32)).to(device))
        # no TorchScript re-optimisation per new batch size (it changes every step); the trace alone saves the dispatch
        with torch.no_grad(), torch.jit.optimized_execution(False):
            forecast = self._run(*inputs)
        return forecast[:, -1].cpu().numpy()


@njit(cache=True)
def _network_input_kernel(
    tracks: np.ndarray, observed: np.ndarray, scale: np.float32, step_scale: np.float32
) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`LearnedForecaster.features` of (M, T, 2) histories, in float32 as PyTorch computes it.

    Returns the (M, T, 5) input ``rel_xy, step_xy, mask`` and the (M, 2) newest observed position (0 if none).
    """
    m, length = observed.shape
    features = np.zeros((m, length, 5), np.float32)
    newest = np.zeros((m, 2), np.float32)
    for i in range(m):
        for t in range(length - 1, -1, -1):
            if observed[i, t]:
                newest[i, 0] = tracks[i, t, 0]
                newest[i, 1] = tracks[i, t, 1]
                break
        for t in range(length):
            if not observed[i, t]:
                continue
            features[i, t, 4] = np.float32(1.0)
            for c in range(2):
                features[i, t, c] = (tracks[i, t, c] - newest[i, c]) * scale
                if t > 0 and observed[i, t - 1]:
                    features[i, t, 2 + c] = (tracks[i, t, c] - tracks[i, t - 1, c]) * step_scale
    return features, newest


def _numpy(tensor: torch.Tensor | None, size: int = 0) -> np.ndarray:
    """A float32 copy of a parameter; ``None`` (a layer without bias) as ``size`` zeros."""
    if tensor is None:
        return np.zeros(size, np.float32)
    return np.ascontiguousarray(tensor.detach().cpu().numpy(), dtype=np.float32).copy()


# ---- GLPPM after its LSTM, in four compiled stages around PyTorch's vectorised SiLU, softplus and exp ----------
@njit(cache=True)
def _rms_rows(x: np.ndarray, weight: np.ndarray, eps: float) -> np.ndarray:
    """mambapy's RMSNorm over the last axis of a 2-D array (float32 out)."""
    out = np.empty_like(x)
    width = x.shape[1]
    for i in range(x.shape[0]):
        total = 0.0
        for j in range(width):
            total += np.float64(x[i, j]) * x[i, j]
        inverse = 1.0 / np.sqrt(total / width + eps)
        for j in range(width):
            out[i, j] = x[i, j] * inverse * weight[j]
    return out


@njit(cache=True)
def _silu_scalar(v: float) -> float:
    return v / (1.0 + np.exp(-v)) if v > -80.0 else 0.0


@njit(cache=True)
def _gab_input_kernel(local, bridge_w, bridge_b, norm_w, norm_eps, in_x_w, in_x_b, conv_w, conv_b):
    """Bridge, the block's RMS norm, ``in_proj`` (x half) and the causal depthwise convolution, time-major.

    ``local`` (T, M, H) -> the convolution's output (T, M, ED) before its SiLU, the bridge output at the last step
    (M, d) (the residual) and the normalised one (M, d) (``in_proj``'s z half reads it).
    """
    length, m, hidden = local.shape
    x = np.dot(local.reshape(length * m, hidden), bridge_w)
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            x[i, j] += bridge_b[j]
    xn = _rms_rows(x, norm_w, norm_eps)
    xs = np.dot(xn, in_x_w)
    inner = xs.shape[1]
    for i in range(xs.shape[0]):
        for e in range(inner):
            xs[i, e] += in_x_b[e]
    taps = conv_w.shape[0]
    conv = np.empty((length, m, inner), np.float32)
    for t in range(length):
        for i in range(m):
            for e in range(inner):
                conv[t, i, e] = conv_b[e]
        for j in range(taps):
            source = t - taps + 1 + j  # tap K-1 is the current step; earlier steps are zero padding
            if source < 0:
                continue
            for i in range(m):
                for e in range(inner):
                    conv[t, i, e] += conv_w[j, e] * xs[source * m + i, e]
    last = (length - 1) * m
    return conv, x[last:].copy(), xn[last:].copy()


@njit(cache=True)
def _selection_kernel(xs, x_proj_w, dt_w, dt_b, rank, n_state):
    """``x_proj`` and ``dt_proj``: (T, M, ED) -> step sizes before softplus (T, M, ED), B_t (T, M, N), C_L (M, N)."""
    length, m, inner = xs.shape
    projected = np.dot(xs.reshape(length * m, inner), x_proj_w)
    delta = np.empty((length, m, inner), np.float32)
    b = np.empty((length, m, n_state), np.float32)
    for t in range(length):
        for i in range(m):
            row = t * m + i
            for e in range(inner):
                delta[t, i, e] = dt_b[e]
            for r in range(rank):
                p = projected[row, r]
                for e in range(inner):
                    delta[t, i, e] += p * dt_w[r, e]
            for k in range(n_state):
                b[t, i, k] = projected[row, rank + k]
    c_last = projected[(length - 1) * m :, rank + n_state :].copy()
    return delta, b, c_last


@njit(cache=True)
def _decay_argument_kernel(delta, rate):
    """``A_n (S_L - S_t)`` for every step: (T, M, ED), (N, ED) -> (T, M, N, ED), summing the later steps' sizes."""
    length, m, inner = delta.shape
    n_state = rate.shape[0]
    out = np.empty((length, m, n_state, inner), np.float32)
    later = np.zeros((m, inner), np.float32)  # S_L - S_t = sum of delta_s over s > t
    for t in range(length - 1, -1, -1):
        for i in range(m):
            for k in range(n_state):
                for e in range(inner):
                    out[t, i, k, e] = -rate[k, e] * later[i, e]
            for e in range(inner):
                later[i, e] += delta[t, i, e]
    return out


@njit(cache=True)
def _readout_head_kernel(
    decay,
    b,
    c_last,
    delta,
    xs,
    d,
    xn_last,
    in_z_w,
    in_z_b,
    out_w,
    out_b,
    x_last,
    norm_w,
    norm_eps,
    local_last,
    head1_w,
    head1_b,
    head2_w,
    head2_b,
    newest,
    unscale,
):
    """The scan's output at the last step, ``out_proj``, the residual, the final norm and the head: (M, 2) at t+k."""
    length, m, n_state, inner = decay.shape
    acc = np.zeros((m, inner), np.float32)
    mixed = np.empty(inner, np.float32)
    for t in range(length):
        for i in range(m):
            mixed[:] = 0.0
            for k in range(n_state):
                readout = b[t, i, k] * c_last[i, k]  # B_t C_L
                for e in range(inner):
                    mixed[e] += decay[t, i, k, e] * readout
            for e in range(inner):
                acc[i, e] += mixed[e] * (delta[t, i, e] * xs[t, i, e])
    z = np.dot(xn_last, in_z_w)
    gated = np.empty((m, inner), np.float32)
    for i in range(m):
        for e in range(inner):
            y = acc[i, e] + d[e] * xs[length - 1, i, e]
            gated[i, e] = y * _silu_scalar(z[i, e] + in_z_b[e])
    out = np.dot(gated, out_w)
    for i in range(m):
        for j in range(out.shape[1]):
            out[i, j] += out_b[j] + x_last[i, j]
    glob = _rms_rows(out, norm_w, norm_eps)
    width = glob.shape[1]
    summary = np.empty((m, width + local_last.shape[1]), np.float32)
    summary[:, :width] = glob
    summary[:, width:] = local_last
    hidden = np.dot(summary, head1_w)
    for i in range(m):
        for j in range(hidden.shape[1]):
            hidden[i, j] = _silu_scalar(hidden[i, j] + head1_b[j])
    displacement = np.dot(hidden, head2_w)
    final = np.empty((m, 2), np.float32)
    for i in range(m):
        for c in range(2):
            final[i, c] = newest[i, c] + (displacement[i, c] + head2_b[c]) * unscale
    return final


class GLPPMRunner(FinalPositionRunner):
    """A frozen :class:`~sb3_uam.prediction.models.GLPPM` (one Mamba layer) in a few compiled stages.

    The network input is one kernel, the LSTM PyTorch's own (oneDNN) op, the rest of the network four kernels
    around PyTorch's vectorised SiLU, softplus and exp (applied in place to the kernels' arrays), so a call is ~10
    steps instead of ~130 operators. The weights are copied out once: rebuild the runner if the module changes.

    Raises:
        ValueError: the module is not a GLPPM of the supported shape (see :meth:`supports`).
    """

    def __init__(self, model: GLPPM) -> None:
        if not self.supports(model):
            raise ValueError("GLPPMRunner needs a GLPPM with one Mamba layer, no inner layer norms and RMS-norm gains")
        self.spec = model.spec
        scale = model.spec.tracking_radius / model.position_scale_m  # float32 of the same doubles as features() uses
        self.scale, self.step_scale = np.float32(scale), np.float32(3.0 * scale)
        self.unscale = float(np.float32(model.position_scale_m / model.spec.tracking_radius))
        with warnings.catch_warnings(), torch.no_grad():
            warnings.simplefilter("ignore")
            probe = torch.zeros(3, model.spec.history_length, 5)
            self._lstm = torch.jit.freeze(torch.jit.trace(model.leb.eval(), probe, check_trace=False).eval())
        block = model.gab.layers[0]
        mixer, cfg = block.mixer, block.mixer.config
        inner = cfg.d_inner
        self.rank, self.n_state = int(cfg.dt_rank), int(cfg.d_state)
        self.bridge_w, self.bridge_b = _numpy(model.bridge.weight).T.copy(), _numpy(model.bridge.bias, cfg.d_model)
        self.norm_w, self.norm_eps = _numpy(block.norm.weight), float(block.norm.eps)
        in_w, in_b = _numpy(mixer.in_proj.weight), _numpy(mixer.in_proj.bias, 2 * inner)
        self.in_x_w, self.in_z_w = in_w[:inner].T.copy(), in_w[inner:].T.copy()
        self.in_x_b, self.in_z_b = in_b[:inner].copy(), in_b[inner:].copy()
        self.conv_w = _numpy(mixer.conv1d.weight)[:, 0].T.copy()  # (K, ED), newest tap last
        self.conv_b = _numpy(mixer.conv1d.bias, inner)
        self.x_proj_w = _numpy(mixer.x_proj.weight).T.copy()  # (ED, rank + 2N)
        self.dt_w, self.dt_b = _numpy(mixer.dt_proj.weight).T.copy(), _numpy(mixer.dt_proj.bias, inner)  # (rank, ED)
        self.rate = np.exp(_numpy(mixer.A_log)).T.copy()  # (N, ED): -A
        self.d = _numpy(mixer.D)
        self.out_w, self.out_b = _numpy(mixer.out_proj.weight).T.copy(), _numpy(mixer.out_proj.bias, cfg.d_model)
        self.final_norm_w, self.final_norm_eps = _numpy(model.gab.norm.weight), float(model.gab.norm.eps)
        first, last = model.head[0], model.head[2]
        self.head1_w, self.head1_b = _numpy(first.weight).T.copy(), _numpy(first.bias, first.out_features)
        self.head2_w = _numpy(last.weight)[-2:].T.copy()  # the step t+k only
        self.head2_b = _numpy(last.bias, last.out_features)[-2:].copy()

    @staticmethod
    def supports(model: nn.Module) -> bool:
        """Whether ``model`` is a GLPPM this runner reproduces: one Mamba layer, plain RMS norms, SiLU head."""
        if not isinstance(model, GLPPM) or len(model.gab.layers) != 1:
            return False
        cfg = model.gab.layers[0].mixer.config
        head = list(model.head)
        return (
            not cfg.inner_layernorms
            and not cfg.mup
            and len(head) == 3
            and isinstance(head[1], nn.SiLU)
            and getattr(model.gab.norm, "weight", None) is not None
        )

    def __call__(self, tracks: np.ndarray, observed: np.ndarray) -> np.ndarray:
        if tracks.shape[0] == 0:
            return np.zeros((0, 2), np.float32)
        observed = np.ascontiguousarray(observed, np.bool_)
        features, newest = _network_input_kernel(np.ascontiguousarray(tracks, np.float32), observed, self.scale, self.step_scale)
        with torch.no_grad(), torch.jit.optimized_execution(False):
            local = self._lstm(torch.from_numpy(features))[0]
        local = np.ascontiguousarray(local.transpose(0, 1).numpy())  # (T, M, H): the LSTM's own layout, no copy
        conv, x_last, xn_last = _gab_input_kernel(
            local, self.bridge_w, self.bridge_b, self.norm_w, self.norm_eps, self.in_x_w, self.in_x_b, self.conv_w, self.conv_b
        )
        xs = conv
        torch.nn.functional.silu(torch.from_numpy(conv), inplace=True)  # PyTorch's own kernels, in place on NumPy memory
        delta, b, c_last = _selection_kernel(xs, self.x_proj_w, self.dt_w, self.dt_b, self.rank, self.n_state)
        delta_t = torch.from_numpy(delta)
        delta_t.copy_(torch.nn.functional.softplus(delta_t))
        decay = _decay_argument_kernel(delta, self.rate)
        torch.from_numpy(decay).exp_()
        final = _readout_head_kernel(
            decay,
            b,
            c_last,
            delta,
            xs,
            self.d,
            xn_last,
            self.in_z_w,
            self.in_z_b,
            self.out_w,
            self.out_b,
            x_last,
            self.final_norm_w,
            self.final_norm_eps,
            np.ascontiguousarray(local[-1]),
            self.head1_w,
            self.head1_b,
            self.head2_w,
            self.head2_b,
            newest,
            self.unscale,
        )
        if not np.isfinite(final).all():  # as Forecaster.forward: NaN and inf become 0
            final = np.nan_to_num(final, nan=0.0, posinf=0.0, neginf=0.0)
        empty = ~observed.any(axis=1)
        if empty.any():
            final[empty] = 0.0
        return final


def final_position_runner(forecaster: nn.Module, trace: bool = True) -> FinalPositionRunner:
    """The fastest exact-to-rounding runner for ``forecaster``: :class:`GLPPMRunner` where supported, else
    :class:`ModuleRunner` (traced when ``trace``)."""
    if isinstance(forecaster, LearnedForecaster) and GLPPMRunner.supports(forecaster):
        return GLPPMRunner(forecaster)
    return ModuleRunner(forecaster, trace=trace)
