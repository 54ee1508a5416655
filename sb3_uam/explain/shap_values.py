"""Deep SHAP on the Q-network after the features extractor: fused state features -> Q-values.

The explained function is the part of a D3QN's ``q_net`` that follows its features extractor (the shared layers
and both dueling streams, aggregated as ``V + A - mean A``): its inputs are the named fused-state features, so each
SHAP value says how much one feature moved one action's Q-value away from its mean over the background states.
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn

from sb3_uam.envs.dynamics import ACTION_NAMES

logger = logging.getLogger(__name__)

#: decision groups of the paper's global explanations: the nine actions grouped by yaw and by acceleration
#: (action = 3 * yaw_index + accel_index, yaw in {left, straight, right}, accel in {decelerate, hold, accelerate})
DECISION_GROUPS: dict[str, tuple[int, ...]] = {
    "turn-left": (0, 1, 2),
    "straight": (3, 4, 5),
    "turn-right": (6, 7, 8),
    "decelerate": (0, 3, 6),
    "hold-speed": (1, 4, 7),
    "accelerate": (2, 5, 8),
}

EXPLAINERS: tuple[str, ...] = ("auto", "deep", "gradient")
DEEP_RTOL = 1e-6  # Deep SHAP (DeepLIFT rescale on a ReLU MLP, float64) is additive to rounding error
GRADIENT_RTOL = 0.05  # expected gradients are additive only in expectation over their samples


class AdditivityError(RuntimeError):
    """SHAP values summed with the expected value do not reproduce the model's output."""


class QValueHead(nn.Module):
    """The layers of a Q-network after its features extractor: ``(B, n_features) -> (B, n_actions)`` Q-values.

    A private copy of the layers, so explaining never touches the agent (SHAP registers hooks on the modules).

    :param q_net: a :class:`~sb3_uam.d3qn.policies.DuelingQNetwork` (shared layers, value and advantage streams)
        or a plain SB3 ``QNetwork`` (one MLP)

    Raises:
        ValueError: ``q_net`` is neither.
    """

    def __init__(self, q_net: nn.Module) -> None:
        super().__init__()
        self.dueling = all(hasattr(q_net, name) for name in ("shared_net", "value_net", "advantage_net"))
        if self.dueling:
            self.shared_net = copy.deepcopy(q_net.shared_net)
            self.value_net = copy.deepcopy(q_net.value_net)
            self.advantage_net = copy.deepcopy(q_net.advantage_net)
        elif isinstance(getattr(q_net, "q_net", None), nn.Module):
            self.q_net = copy.deepcopy(q_net.q_net)
        else:
            raise ValueError(
                f"q_net must be a DuelingQNetwork (shared_net, value_net, advantage_net) or an SB3 QNetwork (q_net), "
                f"got {type(q_net).__name__}"
            )
        self.eval()
        for parameter in self.parameters():
            parameter.requires_grad_(False)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        if not self.dueling:
            return self.q_net(features)
        latent = self.shared_net(features)
        values, advantages = self.value_net(latent), self.advantage_net(latent)
        return values + advantages - advantages.mean(dim=1, keepdim=True)


def q_value_head(model: Any) -> QValueHead:
    """The :class:`QValueHead` of a DQN-family model (``model.q_net``), in float32 on the CPU.

    Raises:
        ValueError: the model has no ``q_net`` (not a DQN / D3QN).
    """
    q_net = getattr(model, "q_net", None)
    if q_net is None:
        raise ValueError(f"the model must be a D3QN or DQN (it needs a q_net), got {type(model).__name__}")
    return QValueHead(q_net).to("cpu", torch.float32)


def feature_names_of(model: Any) -> tuple[str, ...]:
    """The names of the features the model's extractor outputs, in order.

    The extractor's own ``feature_names`` (:class:`~sb3_uam.features.FusedSectorExtractor` has them); for any other
    extractor ``feature_1 .. feature_n``.
    """
    extractor = model.q_net.features_extractor
    names = getattr(extractor, "feature_names", None)
    if names is not None:
        names = tuple(str(name) for name in names)
        if len(names) != extractor.features_dim:
            raise ValueError(f"the extractor names {len(names)} features but outputs {extractor.features_dim}")
        return names
    return tuple(f"feature_{i + 1}" for i in range(extractor.features_dim))


@dataclass
class Explanation:
    """SHAP values of every action's Q-value over the explained states.

    Attributes:
        shap_values: (N, F, A) contribution of feature f to the Q-value of action a in state n.
        expected_value: (A,) mean Q-value over the background states (the baseline the values add to).
        q_values: (N, A) the head's output on the explained states.
        feature_names: (F,) names.
        explainer: ``"deep"`` or ``"gradient"``.
        fallback_reason: why Deep SHAP was not used (``None`` when it was).
        additivity_error: max |sum_f shap + expected - Q| over states and actions.
        tolerance: the error the verification allowed.
    """

    shap_values: np.ndarray
    expected_value: np.ndarray
    q_values: np.ndarray
    feature_names: tuple[str, ...]
    explainer: str
    additivity_error: float
    tolerance: float
    fallback_reason: str | None = None
    action_names: tuple[str, ...] = field(default=ACTION_NAMES)

    def group(self, actions: tuple[int, ...] | list[int]) -> tuple[np.ndarray, float, np.ndarray]:
        """SHAP values (N, F), expected value and output (N,) of the mean Q-value over ``actions``.

        The mean is linear, so the group's values are the mean of its actions' values and stay additive.
        """
        index = list(actions)
        return (
            self.shap_values[:, :, index].mean(-1),
            float(self.expected_value[index].mean()),
            self.q_values[:, index].mean(-1),
        )

    def groups(self) -> dict[str, np.ndarray]:
        """(N, F) SHAP values of each of :data:`DECISION_GROUPS`."""
        return {name: self.group(actions)[0] for name, actions in DECISION_GROUPS.items()}

    def chosen(self, actions: np.ndarray) -> np.ndarray:
        """(N, F) SHAP values of the Q-value of ``actions`` (N,), one action per state."""
        actions = np.asarray(actions, dtype=np.int64)
        return self.shap_values[np.arange(len(actions)), :, actions]


def additivity_tolerance(q_values: np.ndarray, rtol: float) -> float:
    """The error allowed: ``rtol`` times the Q-values' scale (at least 1), so rewards of any magnitude work."""
    return float(rtol * max(1.0, float(np.max(np.abs(q_values))) if np.size(q_values) else 1.0))


def verify_additivity(shap_values: np.ndarray, expected_value: np.ndarray, q_values: np.ndarray, tolerance: float) -> float:
    """Check ``sum_f shap[n, f, a] + expected[a] == Q[n, a]`` for every state and action; return the max error.

    Args:
        shap_values: (N, F, A).
        expected_value: (A,).
        q_values: (N, A) the model's output on the explained states.
        tolerance: the largest absolute error allowed.

    Raises:
        AdditivityError: the error exceeds ``tolerance`` (the message gives the worst state and action).
    """
    shap_values, expected_value, q_values = np.asarray(shap_values), np.asarray(expected_value), np.asarray(q_values)
    if shap_values.ndim != 3 or shap_values.shape[0] != q_values.shape[0] or shap_values.shape[2] != q_values.shape[1]:
        raise ValueError(f"shap_values must be (N, F, A) matching q_values (N, A), got {shap_values.shape} and {q_values.shape}")
    if expected_value.shape != (q_values.shape[1],):
        raise ValueError(f"expected_value must be ({q_values.shape[1]},), got {expected_value.shape}")
    residual = np.abs(shap_values.sum(axis=1) + expected_value[None, :] - q_values)
    error = float(residual.max()) if residual.size else 0.0
    if not np.isfinite(error) or error > tolerance:
        n, a = np.unravel_index(int(np.nanargmax(residual)), residual.shape)
        raise AdditivityError(
            f"SHAP additivity fails: sum of SHAP values + expected value differs from the Q-value by {error:.3g} "
            f"(tolerance {tolerance:.3g}) at explained state {n}, action {a}; the explainer does not support an "
            "operation of this network (see the warnings shap printed), so these values cannot be trusted"
        )
    return error


def _as_array(values: Any, n_outputs: int) -> np.ndarray:
    """shap's output as (N, F, A): a list of A arrays (old shap) or one array (N, F, A)."""
    if isinstance(values, list):
        return np.stack([np.asarray(v) for v in values], axis=-1)
    array = np.asarray(values)
    if array.ndim == 2 and n_outputs == 1:
        array = array[..., None]
    return array


def _deep(head: QValueHead, background: np.ndarray, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    import shap

    model = copy.deepcopy(head).double()  # float64: additivity to rounding error
    bg = torch.as_tensor(background, dtype=torch.float64)
    x = torch.as_tensor(states, dtype=torch.float64)
    explainer = shap.DeepExplainer(model, bg)
    with torch.no_grad():
        q_values = model(x).numpy()
    values = _as_array(explainer.shap_values(x, check_additivity=False), q_values.shape[1])
    return values, np.asarray(explainer.expected_value, dtype=np.float64).reshape(-1), q_values


def _gradient(
    head: QValueHead, background: np.ndarray, states: np.ndarray, n_samples: int, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    import shap

    model = copy.deepcopy(head).float()  # shap's GradientExplainer draws float32 samples
    bg = torch.as_tensor(background, dtype=torch.float32)
    x = torch.as_tensor(states, dtype=torch.float32)
    explainer = shap.GradientExplainer(model, bg)
    with torch.no_grad():
        q_values = model(x).double().numpy()
        expected = model(bg).double().mean(0).numpy()
    values = _as_array(explainer.shap_values(x, nsamples=n_samples, rseed=seed), q_values.shape[1])
    return values.astype(np.float64), expected, q_values


def explain_q_values(
    head: QValueHead,
    background: np.ndarray,
    states: np.ndarray,
    feature_names: tuple[str, ...] | list[str],
    explainer: str = "auto",
    rtol: float | None = None,
    gradient_samples: int = 500,
    seed: int = 0,
) -> Explanation:
    """SHAP values of every Q-value of ``head`` on ``states`` against ``background``, verified additive.

    Args:
        head: features -> Q-values (see :func:`q_value_head`).
        background: (B, F) fused states the expected value is taken over.
        states: (N, F) fused states to explain.
        feature_names: (F,) names, in the features' order.
        explainer: ``"deep"`` (``shap.DeepExplainer``), ``"gradient"`` (``shap.GradientExplainer``) or ``"auto"``
            (Deep SHAP, falling back to expected gradients with a logged reason when DeepExplainer raises).
        rtol: allowed additivity error relative to max |Q| (default 1e-6 for Deep SHAP, 0.05 for expected gradients).
        gradient_samples: samples per explained state for the gradient explainer.
        seed: seed of the gradient explainer's sampling.

    Raises:
        ValueError: an argument out of range, or shapes that disagree.
        AdditivityError: the values do not add up to the Q-values within the tolerance.
    """
    if explainer not in EXPLAINERS:
        raise ValueError(f"explainer must be one of {list(EXPLAINERS)}, got {explainer!r}")
    background, states = np.asarray(background, np.float64), np.asarray(states, np.float64)
    n_features = len(feature_names)
    for name, array in (("background", background), ("states", states)):
        if array.ndim != 2 or array.shape[1] != n_features or len(array) == 0:
            raise ValueError(f"{name} must be a non-empty (N, {n_features}) array of fused states, got shape {array.shape}")
    fallback_reason = None
    used = explainer
    if explainer in ("auto", "deep"):
        try:
            values, expected, q_values = _deep(head, background, states)
            used = "deep"
        except Exception as error:  # shap raises assorted types on an op it cannot handle
            if explainer == "deep":
                raise
            fallback_reason = f"shap.DeepExplainer raised {type(error).__name__}: {error}"
            logger.warning("%s; falling back to shap.GradientExplainer (expected gradients)", fallback_reason)
            used = "gradient"
    if used == "gradient":
        values, expected, q_values = _gradient(head, background, states, gradient_samples, seed)
    if rtol is None:
        rtol = DEEP_RTOL if used == "deep" else GRADIENT_RTOL
    if values.shape != (len(states), n_features, q_values.shape[1]):
        raise ValueError(f"shap returned values of shape {values.shape}, expected {(len(states), n_features, q_values.shape[1])}")
    tolerance = additivity_tolerance(q_values, rtol)
    error = verify_additivity(values, expected, q_values, tolerance)
    names = ACTION_NAMES if q_values.shape[1] == len(ACTION_NAMES) else tuple(f"action_{a}" for a in range(q_values.shape[1]))
    return Explanation(
        shap_values=values,
        expected_value=expected,
        q_values=q_values,
        feature_names=tuple(feature_names),
        explainer=used,
        additivity_error=error,
        tolerance=tolerance,
        fallback_reason=fallback_reason,
        action_names=names,
    )


__all__ = [
    "DECISION_GROUPS",
    "EXPLAINERS",
    "AdditivityError",
    "Explanation",
    "QValueHead",
    "additivity_tolerance",
    "explain_q_values",
    "feature_names_of",
    "q_value_head",
    "verify_additivity",
]
