"""Explain a trained agent end to end: fly it, explain its Q-values, write figures, CSV files and ``summary.md``."""

from __future__ import annotations

import csv
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sb3_uam.envs.config import make_config
from sb3_uam.evaluation.runner import VALIDATION_SEED
from sb3_uam.explain import plots
from sb3_uam.explain.shap_values import DECISION_GROUPS, Explanation, explain_q_values, feature_names_of, q_value_head
from sb3_uam.explain.states import SOURCE_TARGET, DecisionStates, collect_states

logger = logging.getLogger(__name__)

CLOSE = 0.5  # a sector feature below this (/ perception radius) counts as a close target in the summary's table
TOP_FEATURES = 5


@dataclass
class ExplainResult:
    """What :func:`explain_agent` computed and wrote."""

    explanation: Explanation
    states: DecisionStates
    explained: np.ndarray  # (N_explained,) rows of ``states`` explained, in the order of ``explanation``
    background: np.ndarray  # rows of ``states`` used as background
    decisions: np.ndarray  # rows of ``explanation`` (not of ``states``) shown as local explanations
    files: dict[str, Path] = field(default_factory=dict)


def load_agent(spec: str | Any, algo: str = "d3qn", env_kwargs: dict[str, Any] | None = None) -> Any:
    """The model ``spec`` names (a zip path or ``pretrained:NAME``), or ``spec`` itself when it is already a model.

    Raises:
        ValueError: the model cannot be loaded or has no Q-network to explain.
    """
    if not isinstance(spec, str):
        model = spec
    else:
        from sb3_uam.envs.uam_env import UAMEnv
        from sb3_uam.evaluation.policies import PRETRAINED_PREFIX, load_model, make_policy

        if spec.startswith(PRETRAINED_PREFIX):
            try:
                model = make_policy(spec, UAMEnv(**(env_kwargs or {})), algo=algo)
            except ImportError as error:
                raise ValueError(f"cannot load {spec!r}: the shipped agents are not available ({error})") from error
        else:
            model = load_model(spec, algo=algo)
    if getattr(model, "q_net", None) is None:
        raise ValueError(f"MODEL must be a D3QN or DQN agent with a Q-network to explain, got {type(model).__name__}")
    return model


def parse_steps(items: list[str] | None) -> list[tuple[int, int]]:
    """``["500003:40"]`` -> ``[(500003, 40)]``: decisions chosen as flight seed and step.

    Raises:
        ValueError: an item not of the form SEED:STEP.
    """
    result = []
    for item in items or []:
        seed, sep, step = item.partition(":")
        try:
            if not sep:
                raise ValueError
            result.append((int(seed), int(step)))
        except ValueError:
            raise ValueError(f"--steps items must look like SEED:STEP (flight seed, decision step), got {item!r}") from None
    return result


def _pick_decisions(states: DecisionStates, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` decisions, preferring those with a target inside the perception radius (the interesting ones)."""
    busy = np.array([bool((scene.sector_source == SOURCE_TARGET).any()) for scene in states.scenes])
    pool = np.flatnonzero(busy) if busy.sum() >= n else np.arange(len(states))
    return np.sort(rng.choice(pool, size=min(n, len(pool)), replace=False))


def _sector_columns(names: tuple[str, ...], prefix: str, n: int) -> list[int] | None:
    index = {name: i for i, name in enumerate(names)}
    columns = [index.get(f"{prefix}{s + 1}") for s in range(n)]
    return None if any(c is None for c in columns) else columns


def write_csv(path: Path, explanation: Explanation, states: DecisionStates, rows: np.ndarray) -> Path:
    """One row per explained state: flight, step, action, Q-value, the feature values, the chosen action's SHAP values."""
    names = explanation.feature_names
    actions = states.actions[rows]
    chosen = explanation.chosen(actions)
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            ["seed", "step", "action", "action_name", "q_value", "expected_value", *names, *(f"shap_{n}" for n in names)]
        )
        for i, row in enumerate(rows):
            a = int(actions[i])
            writer.writerow(
                [int(states.seeds[row]), int(states.steps[row]), a, explanation.action_names[a],
                 f"{explanation.q_values[i, a]:.6g}", f"{explanation.expected_value[a]:.6g}",
                 *(f"{v:.6g}" for v in states.features[row]), *(f"{v:.6g}" for v in chosen[i])]
            )  # fmt: skip
    return path


def _markdown_table(header: list[str], rows: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "| " + " | ".join("---" for _ in header) + " |",
        *("| " + " | ".join(r) + " |" for r in rows),
    ]


def write_summary(path: Path, result: ExplainResult, model_name: str, settings: dict[str, Any]) -> Path:
    """``summary.md``: settings, additivity, top features per decision group, close-target table, local decisions."""
    e, states = result.explanation, result.states
    names = e.feature_names
    groups = e.groups()
    outcomes: dict[str, int] = {}
    for outcome in states.outcomes.values():
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
    lines = [
        f"# SHAP explanation of `{model_name}`",
        "",
        f"- features ({len(names)}): {', '.join(f'`{n}`' for n in names)}",
        f"- flights: {len(states.outcomes)} on validation seeds {min(states.outcomes)}..{max(states.outcomes)} "
        f"({', '.join(f'{k} {v}' for k, v in sorted(outcomes.items()))}); {len(states)} decisions recorded",
        f"- background: {len(result.background)} states; explained: {len(result.explained)} states",
        f"- explainer: `shap.{'DeepExplainer' if e.explainer == 'deep' else 'GradientExplainer'}` on the Q-network after "
        "the features extractor (shared layers and both dueling streams)",
    ]
    if e.fallback_reason:
        lines.append(f"- **fallback**: {e.fallback_reason}")
    lines += [
        f"- additivity: max |sum of SHAP values + expected value - Q| = {e.additivity_error:.3g} (tolerance {e.tolerance:.3g}) "
        "over every explained state and action",
        f"- settings: {', '.join(f'{k}={v}' for k, v in settings.items())}",
        "",
        "Expected Q-value (mean over the background) per action: "
        + ", ".join(f"{e.action_names[a]} {e.expected_value[a]:.4g}" for a in range(len(e.expected_value))),
        "",
        "## Top features per decision group",
        "",
        "A group's SHAP value is the mean over its actions' Q-value SHAP values (the SHAP value of the group's mean Q).",
        "",
    ]
    rows = []
    for group, values in groups.items():
        importance = np.abs(values).mean(0)
        top = np.argsort(-importance)[:TOP_FEATURES]
        rows.append([group, ", ".join(f"`{names[i]}` {importance[i]:.3g} ({values[:, i].mean():+.3g})" for i in top)])
    lines += _markdown_table(["group", f"top {TOP_FEATURES} features: mean abs SHAP (mean signed SHAP)"], rows)
    n = make_config(**settings.get("env_kwargs", {})).n_sectors
    for prefix, label in (("sector_", "current"), ("forecast_sector_", "forecast")):
        columns = _sector_columns(names, prefix, n)
        if columns is None:
            continue
        features = states.features[result.explained]
        lines += [
            "",
            f"## Close {label} targets: mean SHAP per group when the sector is closer than {CLOSE:g} x perception radius",
            "",
            "A negative value means a close target in that sector lowers the group's Q-value. Every group shares the "
            "value stream, so the preference shows in the differences: `left - right` < 0 means the close target pushes "
            "the agent to turn right rather than left (away from a target in the left sectors 1-4).",
            "",
        ]
        table = []
        for s, column in enumerate(columns):
            close = features[:, column] < CLOSE
            means = {g: float(groups[g][close, column].mean()) if close.any() else math.nan for g in DECISION_GROUPS}
            means["left - right"] = means["turn-left"] - means["turn-right"]
            means["accelerate - decelerate"] = means["accelerate"] - means["decelerate"]
            cells = [f"{v:+.3g}" if math.isfinite(v) else "-" for v in means.values()]
            table.append([f"{prefix}{s + 1}", str(int(close.sum())), *cells])
        lines += _markdown_table(["feature", "states", *DECISION_GROUPS, "left - right", "accelerate - decelerate"], table)
    lines += ["", "## Local explanations (chosen action)", ""]
    for k, i in enumerate(result.decisions):
        row = result.explained[i]
        a = int(states.actions[row])
        values = e.shap_values[i, :, a]
        figure = result.files.get(f"decision_{k + 1}")
        lines += [
            f"### Decision {k + 1}: flight {int(states.seeds[row])}, step {int(states.steps[row])}: `{e.action_names[a]}` "
            f"(Q {e.q_values[i, a]:.4g}, expected {e.expected_value[a]:.4g})",
            "",
        ]
        if figure is not None:
            lines += [f"![decision {k + 1}]({figure.name})", ""]
        lines += _markdown_table(
            ["feature", "value", "SHAP"],
            [[f"`{names[f]}`", f"{states.features[row, f]:.3f}", f"{values[f]:+.4g}"] for f in range(len(names))],
        )
        lines.append("")
    lines += ["## Figures", ""]
    lines += [f"- [{key}]({p.name})" for key, p in result.files.items() if p.suffix == ".png" and not key.startswith("decision")]
    path.write_text("\n".join(lines) + "\n")
    return path


def explain_agent(
    model: str | Any,
    out: str | Path,
    n_background: int = 200,
    n_decisions: int = 6,
    n_flights: int = 20,
    seed: int = VALIDATION_SEED,
    env_kwargs: dict[str, Any] | None = None,
    steps: list[tuple[int, int]] | None = None,
    n_explain: int = 300,
    explainer: str = "auto",
    algo: str = "d3qn",
    max_steps: int | None = None,
) -> ExplainResult:
    """Fly ``model`` on validation seeds, explain its Q-values with Deep SHAP and write every output into ``out``.

    Args:
        model: a zip path, ``pretrained:NAME`` or a loaded D3QN / DQN.
        out: output folder (created).
        n_background: background states (the expected value's sample), drawn from the recorded decisions.
        n_decisions: decisions shown as local explanations, drawn among those with a target in range (ignored
            when ``steps`` is given).
        n_flights: flights on seeds ``seed .. seed + n_flights - 1``.
        seed: first flight seed (>= 500000, validation seeds); also seeds the sampling.
        env_kwargs: :class:`~sb3_uam.envs.UAMEnv` parameters.
        steps: chosen decisions as (flight seed, step).
        n_explain: states explained for the global maps (besides the local decisions).
        explainer: ``auto``, ``deep`` or ``gradient`` (see :func:`~sb3_uam.explain.explain_q_values`).
        algo: algorithm of a zip path.
        max_steps: cap on each flight's decisions (default: to the flight's end).

    Raises:
        ValueError: an argument out of range, a model without a Q-network, a chosen step not recorded.
        AdditivityError: the SHAP values do not add up to the Q-values.
    """
    for name, value, low in (
        ("n_background", n_background, 1),
        ("n_decisions", n_decisions, 0),
        ("n_flights", n_flights, 1),
        ("n_explain", n_explain, 0),
    ):
        if not isinstance(value, int) or value < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    env_kwargs = dict(env_kwargs or {})
    config = make_config(**env_kwargs)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    agent = load_agent(model, algo=algo, env_kwargs=env_kwargs)
    names = feature_names_of(agent)
    head = q_value_head(agent)
    logger.info("flying %d flights from seed %d", n_flights, seed)
    states = collect_states(agent, head, names, n_flights, seed=seed, env_kwargs=env_kwargs, max_steps=max_steps)
    rng = np.random.default_rng(seed)
    background = np.sort(rng.choice(len(states), size=min(n_background, len(states)), replace=False))
    if steps:
        decision_rows = np.array([states.index_of(s, t) for s, t in steps], dtype=np.int64)
    else:
        decision_rows = _pick_decisions(states, n_decisions, rng)
    others = np.setdiff1d(np.arange(len(states)), decision_rows)
    sample = rng.choice(others, size=min(n_explain, len(others)), replace=False) if len(others) else np.zeros(0, np.int64)
    explained = np.concatenate([decision_rows, np.sort(sample)]).astype(np.int64)
    logger.info("explaining %d states against %d background states", len(explained), len(background))
    explanation = explain_q_values(
        head, states.features[background], states.features[explained], names, explainer=explainer, seed=seed
    )
    logger.info("additivity error %.3g (tolerance %.3g)", explanation.additivity_error, explanation.tolerance)
    result = ExplainResult(explanation, states, explained, background, np.arange(len(decision_rows)))

    files = result.files
    files["shap_values.csv"] = write_csv(out / "shap_values.csv", explanation, states, explained)
    np.savez_compressed(
        out / "shap_values.npz", shap_values=explanation.shap_values, expected_value=explanation.expected_value,
        q_values=explanation.q_values, features=states.features[explained], actions=states.actions[explained],
        seeds=states.seeds[explained], steps=states.steps[explained], feature_names=np.array(names),
    )  # fmt: skip
    files["shap_values.npz"] = out / "shap_values.npz"
    for k, i in enumerate(result.decisions):
        row = explained[i]
        a = int(states.actions[row])
        values = explanation.shap_values[i, :, a]
        title = (f"flight {int(states.seeds[row])}, step {int(states.steps[row])}: {explanation.action_names[a]} "
                 f"(Q {explanation.q_values[i, a]:.3g}, expected {explanation.expected_value[a]:.3g})")  # fmt: skip
        path = out / f"decision_{k + 1}_seed{int(states.seeds[row])}_step{int(states.steps[row])}.png"
        files[f"decision_{k + 1}"] = plots.plot_decision(
            states.scenes[row],
            states.features[row],
            values,
            names,
            title,
            path,
            config.perception_radius,
            config.tracking_radius,
            config.n_sectors,
        )
    groups = explanation.groups()
    scenes = [states.scenes[row] for row in explained]
    for prefix, key, points_of, source_of, label in (
        ("sector_", "global_sectors", "sector_points", "sector_source", "current sector"),
        ("forecast_sector_", "global_forecast_sectors", "forecast_points", "forecast_source", "forecast sector (t+k)"),
    ):
        columns = _sector_columns(names, prefix, config.n_sectors)
        if columns is None:
            continue
        points = np.stack([getattr(scene, points_of) for scene in scenes])
        sources = np.stack([getattr(scene, source_of) for scene in scenes])
        files[key] = plots.plot_sector_maps(
            {g: v[:, columns] for g, v in groups.items()}, points, sources,
            f"SHAP value of each {label} feature at the position of that sector's nearest target (nose up)",
            out / f"{key}.png", config.perception_radius, config.n_sectors,
        )  # fmt: skip
    goal_columns = [names.index(n) for n in ("goal_bearing", "goal_distance") if n in names]
    if goal_columns:
        goals = np.stack([scene.goal for scene in scenes])
        files["global_goal"] = plots.plot_goal_maps(
            {g: v[:, goal_columns].sum(-1) for g, v in groups.items()}, goals,
            "SHAP value of the goal (goal_bearing + goal_distance) at the goal's body-frame position (nose up)",
            out / "global_goal.png",
        )  # fmt: skip
    files["global_importance"] = plots.plot_importance(
        groups, names, "mean |SHAP| per feature and decision group", out / "global_importance.png"
    )
    model_name = model if isinstance(model, str) else type(model).__name__
    settings = {"n_background": n_background, "n_decisions": len(decision_rows), "flights": n_flights, "seed": seed,
                "n_explain": n_explain, "explainer": explainer, "env_kwargs": env_kwargs}  # fmt: skip
    files["summary.md"] = write_summary(out / "summary.md", result, str(model_name), settings)
    return result


__all__ = ["ExplainResult", "explain_agent", "load_agent", "parse_steps", "write_csv", "write_summary"]
