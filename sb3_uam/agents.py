"""The paper's agents as configurations of one D3QN: which state, which forecaster, which reward.

The forecast reward terms use the environment's cheap constant-velocity forecaster for every forecasting
agent (the frozen predictor runs at most once per transition: inside the state), and none for the baseline,
whose reward is the paper's baseline reward.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class AgentSpec:
    """One agent of the experiments."""

    name: str
    state: str  # "current", "forecast" or "fused" (FusedSectorExtractor)
    forecaster: str  # forecaster inside the state ("none" for the baseline)
    reward_forecaster: str  # the environment's forecaster for the forecast reward terms
    table: str  # where the paper reports it

    @property
    def env_kwargs(self) -> dict[str, str]:
        return {"forecaster": self.reward_forecaster}


AGENTS: dict[str, AgentSpec] = {
    spec.name: spec
    for spec in (
        AgentSpec("d3qn-baseline", "current", "none", "none", "ablation (Table 6)"),
        AgentSpec("glppm-forecast", "forecast", "glppm", "cv", "ablation (Table 6)"),
        AgentSpec("glppm-fused", "fused", "glppm", "cv", "ablation (Table 6), the method"),
        AgentSpec("series2-fused", "fused", "series2", "cv", "architectures (Table 4)"),
        AgentSpec("parallel-fused", "fused", "parallel", "cv", "architectures (Table 4)"),
        AgentSpec("lstm-fused", "fused", "lstm", "cv", "architectures (Table 4)"),
        AgentSpec("mamba-fused", "fused", "mamba", "cv", "architectures (Table 4)"),
        AgentSpec("gru-fused", "fused", "gru", "cv", "predictors (Table 5)"),
        AgentSpec("imm-fused", "fused", "imm", "cv", "predictors (Table 5)"),
        AgentSpec("cv-fused", "fused", "cv", "cv", "predictors (Table 5)"),
    )
}

TRAINING_ORDER = tuple(AGENTS)  # ablation first, then Table 4, then Table 5 (what is cut when the budget runs out)
