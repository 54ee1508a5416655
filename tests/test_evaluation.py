"""Seeded flight tests and their statistics."""

from __future__ import annotations

import json

import pytest

from sb3_uam.evaluate import main as evaluate_main
from sb3_uam.evaluate import parse_kwargs
from sb3_uam.evaluation import FlightRecord, run_flights, summarise, wilson_interval


def test_wilson_interval_matches_the_closed_form():
    k, n, z = 45, 50, 1.959963984540054
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * (p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(centre - half, abs=1e-9) and hi == pytest.approx(centre + half, abs=1e-9)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == pytest.approx(1.0)


def record(seed, outcome, time_s=10.0, path=110.0, line=100.0, near=0):
    return FlightRecord(seed, outcome, 20, time_s, path, line, 3.0, near, 0.0)


def test_summary_rates_times_and_ratios_use_successes_only():
    flights = [record(0, "goal", 10, 120), record(1, "goal", 20, 110), record(2, "collision", 99, 500, near=2), record(3, "timeout")]
    s = summarise(flights)
    assert s["n"] == 4 and s["success_rate"] == 0.5 and s["collision_rate"] == 0.25 and s["timeout_rate"] == 0.25
    assert s["boundary_rate"] == 0.0
    assert s["mean_time_to_goal_s"] == 15.0
    assert s["path_ratio"] == pytest.approx((1.2 + 1.1) / 2)
    assert s["near_misses_per_flight"] == 0.5
    assert s["success_ci95"][0] < 0.5 < s["success_ci95"][1]
    assert summarise([record(0, "collision")])["path_ratio"] is None


def test_flights_are_reproducible_and_the_same_on_several_workers():
    one = run_flights("straight", 6, seed=100, env_kwargs={"time_limit_steps": 120}, progress=False)
    again = run_flights("straight", 6, seed=100, env_kwargs={"time_limit_steps": 120}, progress=False)
    two = run_flights("straight", 6, seed=100, env_kwargs={"time_limit_steps": 120}, workers=2, progress=False)
    assert [r.to_dict() for r in one] == [r.to_dict() for r in again] == [r.to_dict() for r in two]
    assert [r.seed for r in one] == list(range(100, 106))


def test_cli_writes_the_json_the_protocol_asks_for(tmp_path, capsys):
    out = tmp_path / "out.json"
    evaluate_main(["straight", "--n", "3", "--seed", "0", "--env-kwargs", "density:120", "max_speed:10", "--json", str(out), "--no-progress"])
    data = json.loads(out.read_text())
    for key in ("n", "success_rate", "success_ci95", "collision_rate", "boundary_rate", "timeout_rate", "mean_time_to_goal_s", "path_ratio", "near_misses_per_flight"):
        assert key in data
    assert data["n"] == 3 and data["env_kwargs"] == {"density": 120, "max_speed": 10}
    assert "| straight | 3 |" in capsys.readouterr().out


def test_bad_cli_input_is_a_clear_error(capsys):
    with pytest.raises(SystemExit):
        evaluate_main(["no-such-policy.zip", "--n", "2", "--no-progress"])
    assert "neither a controller name" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        evaluate_main(["straight", "--n", "2", "--env-kwargs", "density:-3", "--no-progress"])
    assert "density must be" in capsys.readouterr().err
    with pytest.raises(ValueError, match="name:value"):
        parse_kwargs(["density=3"])
    with pytest.raises(ValueError, match="n must be"):
        run_flights("straight", 0)


def test_a_model_is_refused_in_an_airspace_of_another_geometry():
    from sb3_uam.d3qn import D3QN
    from sb3_uam.envs.uam_env import UAMEnv
    from sb3_uam.features import fused_policy_kwargs

    model = D3QN("MultiInputPolicy", UAMEnv(), policy_kwargs=fused_policy_kwargs("cv", "fused", [8]), buffer_size=10, learning_starts=0)
    assert len(run_flights(model, 1, 0, {"density": 20, "time_limit_steps": 5}, progress=False)) == 1  # density may vary
    with pytest.raises(ValueError, match="trained with uav_speed_limit=10.0 but the environment has uav_speed_limit=15"):
        run_flights(model, 1, 0, {"max_speed": 15}, progress=False)
