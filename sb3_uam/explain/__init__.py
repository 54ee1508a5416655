"""Deep SHAP explanations of a D3QN agent's Q-values over the named fused-state features, with plots.

The paper's interpretability analysis as a tool for any trained agent:

* :func:`explain_q_values`: SHAP values of every Q-value of the network after the features extractor, verified
  additive (:func:`verify_additivity` raises :class:`AdditivityError` otherwise);
* :func:`collect_states`: the agent's own decisions on seeded validation flights (fused states and scenes);
* :func:`explain_agent`: all of it, writing local figures (sector diagram beside the SHAP bars), global maps per
  decision group, ``shap_values.csv`` and ``summary.md``; ``python -m sb3_uam.explain`` is its CLI.

shap is an optional dependency (``pip install sb3-uam[explain]``); it is imported only when explaining.
"""

from sb3_uam.explain.report import ExplainResult, explain_agent, load_agent, parse_steps
from sb3_uam.explain.shap_values import (
    DECISION_GROUPS,
    EXPLAINERS,
    AdditivityError,
    Explanation,
    QValueHead,
    explain_q_values,
    feature_names_of,
    q_value_head,
    verify_additivity,
)
from sb3_uam.explain.states import DecisionStates, Scene, collect_states

__all__ = [
    "DECISION_GROUPS",
    "EXPLAINERS",
    "AdditivityError",
    "DecisionStates",
    "ExplainResult",
    "Explanation",
    "QValueHead",
    "Scene",
    "collect_states",
    "explain_agent",
    "explain_q_values",
    "feature_names_of",
    "load_agent",
    "parse_steps",
    "q_value_head",
    "verify_additivity",
]
