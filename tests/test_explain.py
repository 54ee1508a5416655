"""Deep SHAP explanations: additivity, feature names, decision groups, geometry of the maps, the CLI end to end."""

from __future__ import annotations

import csv
import logging
import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from torch import nn

pytest.importorskip("shap")

from sb3_uam.d3qn import D3QN  # noqa: E402
from sb3_uam.envs import ACTION_NAMES, UAMEnv  # noqa: E402
from sb3_uam.explain import (  # noqa: E402
    DECISION_GROUPS,
    AdditivityError,
    QValueHead,
    collect_states,
    explain_q_values,
    feature_names_of,
    q_value_head,
    verify_additivity,
)
from sb3_uam.explain import shap_values as shap_module  # noqa: E402
from sb3_uam.explain.cli import main as explain_main  # noqa: E402
from sb3_uam.explain.report import parse_steps  # noqa: E402
from sb3_uam.explain.states import SOURCE_EDGE, SOURCE_NONE, SOURCE_TARGET, defining_points  # noqa: E402
from sb3_uam.features import FEATURE_NAMES, fused_policy_kwargs  # noqa: E402

FUSED = (
    "heading", "speed", "goal_bearing", "goal_distance",
    *(f"sector_{i}" for i in range(1, 10)),
    *(f"forecast_sector_{i}" for i in range(1, 10)),
)  # fmt: skip


def tiny_head(n_features: int = 6, n_actions: int = 9, seed: int = 0) -> QValueHead:
    """A dueling head (shared ReLU layer, value and advantage streams) of a stand-in Q-network."""
    torch.manual_seed(seed)
    q_net = SimpleNamespace(
        shared_net=nn.Sequential(nn.Linear(n_features, 12), nn.ReLU(), nn.Linear(12, 8), nn.ReLU()),
        value_net=nn.Sequential(nn.Linear(8, 1)),
        advantage_net=nn.Sequential(nn.Linear(8, n_actions)),
    )
    return QValueHead(q_net)


def tiny_agent(state: str = "fused") -> D3QN:
    return D3QN(
        "MultiInputPolicy", UAMEnv(), policy_kwargs=fused_policy_kwargs(forecaster="cv", state=state, net_arch=[16]),
        buffer_size=100, learning_starts=10, seed=0,
    )  # fmt: skip


@pytest.fixture(scope="module")
def agent() -> D3QN:
    return tiny_agent()


def test_deep_shap_is_additive_and_a_corrupted_expected_value_raises():
    rng = np.random.default_rng(0)
    names = tuple(f"f{i}" for i in range(6))
    head = tiny_head()
    background, states = rng.uniform(0, 1, (40, 6)), rng.uniform(0, 1, (7, 6))
    e = explain_q_values(head, background, states, names, explainer="deep")
    assert e.explainer == "deep" and e.fallback_reason is None
    assert e.shap_values.shape == (7, 6, 9) and e.expected_value.shape == (9,)
    assert e.additivity_error < 1e-9
    with torch.no_grad():
        q = head(torch.as_tensor(states, dtype=torch.float64).float()).double().numpy()
    np.testing.assert_allclose(e.q_values, q, atol=1e-5)  # the head's own output is what is explained
    np.testing.assert_allclose(e.shap_values.sum(1) + e.expected_value, e.q_values, atol=1e-9)
    assert verify_additivity(e.shap_values, e.expected_value, e.q_values, 1e-9) < 1e-9
    with pytest.raises(AdditivityError, match="additivity"):
        verify_additivity(e.shap_values, e.expected_value + 1e-3, e.q_values, e.tolerance)
    corrupted = e.shap_values.copy()
    corrupted[3, 2, 5] += 0.01
    with pytest.raises(AdditivityError, match="state 3, action 5"):
        verify_additivity(corrupted, e.expected_value, e.q_values, e.tolerance)


def test_an_explainer_returning_a_wrong_baseline_fails_loudly(monkeypatch):
    real = shap_module._deep

    def wrong_baseline(*args):
        values, expected, q = real(*args)
        return values, expected + 0.5, q

    monkeypatch.setattr(shap_module, "_deep", wrong_baseline)
    rng = np.random.default_rng(1)
    with pytest.raises(AdditivityError):
        explain_q_values(tiny_head(), rng.uniform(size=(20, 6)), rng.uniform(size=(3, 6)), tuple("abcdef"))


def test_decision_groups_stay_additive_and_partition_the_actions():
    yaw = [DECISION_GROUPS[g] for g in ("turn-left", "straight", "turn-right")]
    speed = [DECISION_GROUPS[g] for g in ("decelerate", "hold-speed", "accelerate")]
    for partition in (yaw, speed):
        assert sorted(a for group in partition for a in group) == list(range(9))
    for a in DECISION_GROUPS["turn-left"]:
        assert ACTION_NAMES[a].startswith("left")
    for a in DECISION_GROUPS["accelerate"]:
        assert ACTION_NAMES[a].endswith("accelerate")
    rng = np.random.default_rng(2)
    e = explain_q_values(tiny_head(), rng.uniform(size=(30, 6)), rng.uniform(size=(5, 6)), tuple("abcdef"))
    for actions in DECISION_GROUPS.values():
        values, expected, output = e.group(actions)
        np.testing.assert_allclose(values.sum(1) + expected, output, atol=1e-9)
        np.testing.assert_allclose(output, e.q_values[:, list(actions)].mean(1))


def test_gradient_fallback_only_with_a_logged_reason(monkeypatch, caplog):
    import shap

    def unsupported(*args, **kwargs):
        raise NotImplementedError("unsupported op in the test")

    monkeypatch.setattr(shap, "DeepExplainer", unsupported)
    rng = np.random.default_rng(3)
    with caplog.at_level(logging.WARNING, logger="sb3_uam.explain.shap_values"):
        e = explain_q_values(
            tiny_head(), rng.uniform(size=(40, 6)), rng.uniform(size=(3, 6)), tuple("abcdef"), gradient_samples=400
        )
    assert e.explainer == "gradient" and "unsupported op in the test" in e.fallback_reason
    assert "falling back to shap.GradientExplainer" in caplog.text
    assert e.additivity_error <= e.tolerance
    with pytest.raises(NotImplementedError):  # "deep" never falls back
        explain_q_values(tiny_head(), rng.uniform(size=(40, 6)), rng.uniform(size=(3, 6)), tuple("abcdef"), explainer="deep")


def test_feature_names_come_from_the_extractor_in_the_fixed_order(agent):
    assert FEATURE_NAMES == FUSED and len(FUSED) == 22
    assert feature_names_of(agent) == FUSED
    current, forecast = feature_names_of(tiny_agent("current")), feature_names_of(tiny_agent("forecast"))
    assert len(current) == len(forecast) == 13
    assert current == FUSED[:13]
    assert forecast == FUSED[:4] + FUSED[13:]


def test_the_head_reproduces_the_q_network_and_the_agents_actions(agent):
    head = q_value_head(agent)
    assert head.dueling
    states = collect_states(agent, head, feature_names_of(agent), n_flights=1, seed=500_000, max_steps=15)
    assert len(states) == 15 and states.features.shape == (15, 22)
    env = UAMEnv()
    obs, _ = env.reset(seed=500_000)
    for step in range(15):
        obs_tensor, _ = agent.policy.obs_to_tensor(obs)
        with torch.no_grad():
            q = agent.q_net(obs_tensor)[0].numpy()
        np.testing.assert_allclose(states.q_values[step], q, rtol=1e-5, atol=1e-6)
        action = int(agent.predict(obs, deterministic=True)[0])
        assert states.actions[step] == action
        obs, *_ = env.step(action)
    with pytest.raises(ValueError, match="validation seeds"):
        collect_states(agent, head, feature_names_of(agent), n_flights=1, seed=0, max_steps=2)


def test_each_sector_map_point_is_the_target_or_edge_point_that_sets_its_distance():
    radius = 100.0
    # body frame: x forward, y left. 10 deg left of the nose is sector 1; 10 deg right is sector 9.
    body = np.array([[50 * math.cos(math.radians(10)), 50 * math.sin(math.radians(10))],
                     [80 * math.cos(math.radians(10)), 80 * math.sin(math.radians(10))],
                     [30 * math.cos(math.radians(-10)), 30 * math.sin(math.radians(-10))]])  # fmt: skip
    values = np.ones(9)
    values[0], values[8], values[4] = 0.5, 0.3, 0.7  # sector 5 (behind) set by the edge
    points, source = defining_points(body, values, radius)
    np.testing.assert_allclose(points[0], body[0])
    np.testing.assert_allclose(points[8], body[2])
    assert source[0] == source[8] == SOURCE_TARGET and source[4] == SOURCE_EDGE
    np.testing.assert_allclose(points[4], [-70.0, 0.0], atol=1e-9)  # on the bisector of sector 5, straight behind
    assert source[2] == SOURCE_NONE and np.isnan(points[2]).all()


def test_parse_steps():
    assert parse_steps(["500003:40", "500000:0"]) == [(500003, 40), (500000, 0)]
    with pytest.raises(ValueError, match="SEED:STEP"):
        parse_steps(["40"])


def test_cli_runs_end_to_end_and_writes_figures_csv_and_summary(tmp_path, agent):
    path = tmp_path / "tiny.zip"
    agent.save(path)
    out = tmp_path / "explain"
    code = explain_main([
        str(path), "--out", str(out), "--flights", "2", "--max-steps", "25", "--n-background", "20",
        "--n-explain", "15", "--n-decisions", "2", "--steps", "500000:3", "500001:10",
    ])  # fmt: skip
    assert code == 0
    for name in ("decision_1_seed500000_step3.png", "decision_2_seed500001_step10.png", "global_sectors.png",
                 "global_forecast_sectors.png", "global_goal.png", "global_importance.png"):  # fmt: skip
        assert (out / name).stat().st_size > 1000, name
    with open(out / "shap_values.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 17  # the two chosen decisions and 15 more
    assert {"action", "action_name", "q_value", *FUSED, *(f"shap_{n}" for n in FUSED)} <= set(rows[0])
    assert (rows[0]["seed"], rows[0]["step"]) == ("500000", "3")
    for row in rows:  # the chosen action's SHAP values add up to its Q-value
        total = float(row["expected_value"]) + sum(float(row[f"shap_{n}"]) for n in FUSED)
        assert total == pytest.approx(float(row["q_value"]), abs=1e-4)
    summary = (out / "summary.md").read_text()
    assert "additivity" in summary and "DeepExplainer" in summary
    for group in DECISION_GROUPS:
        assert f"| {group} |" in summary
    assert "decision_1_seed500000_step3.png" in summary
