"""Baseline controllers: the straight-to-goal floor, the sampling planner and the oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sb3_uam.controllers import SamplingPlanner, StraightToGoal, TrueFutureForecaster, make_controller
from sb3_uam.envs.dynamics import ACTION_NAMES
from sb3_uam.envs.uam_env import UAMEnv


def test_straight_turns_toward_the_goal_at_full_speed():
    policy = StraightToGoal()
    left = {"goal": np.array([0.5, 0.3], np.float32), "ego": np.zeros(2, np.float32)}
    right = {"goal": np.array([-0.5, 0.3], np.float32), "ego": np.zeros(2, np.float32)}
    ahead = {"goal": np.array([0.01, 0.3], np.float32), "ego": np.zeros(2, np.float32)}
    assert ACTION_NAMES[int(policy.predict(left)[0])] == "left-accelerate"
    assert ACTION_NAMES[int(policy.predict(right)[0])] == "right-accelerate"
    assert ACTION_NAMES[int(policy.predict(ahead)[0])] == "straight-accelerate"
    batch = {key: np.stack([left[key], right[key]]) for key in left}
    np.testing.assert_array_equal(policy.predict(batch)[0], [2, 8])


def test_straight_reaches_the_goal_in_an_empty_sky():
    env = UAMEnv(density=0)
    policy = make_controller("straight", env)
    obs, _ = env.reset(seed=0)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(int(policy.predict(obs)[0]))
        done = terminated or truncated
    assert info["outcome"] == "goal"
    assert info["path_length_m"] / info["straight_line_m"] < 1.1


def test_planner_swerves_from_a_target_head_on_and_respects_the_edge():
    env = UAMEnv(density=1)
    env.reset(seed=0)
    env.uav.position, env.uav.heading, env.uav.speed = np.array([500.0, 500.0]), 0.0, 10.0
    env.goal = np.array([900.0, 500.0])
    sw = env.swarm
    sw.position[0], sw.heading[0], sw.speed[0] = [560.0, 500.0], math.pi, 10.0
    sw.acceleration[0], sw.yaw_rate[0], sw.hold_left[0], sw.mode[0] = 0.0, 0.0, 100.0, 0
    obs, *_ = env.step(4)  # observe the target for two steps so the forecast has a velocity
    obs, *_ = env.step(4)
    planner = SamplingPlanner(env)
    scores = planner.scores(obs)
    action = int(planner.predict(obs)[0])
    assert not ACTION_NAMES[action].startswith("straight")
    assert scores["separation_m"][action] > scores["separation_m"][4]
    # near the east edge, flying at it: every path that stays inside ranks first
    env.swarm.position[0] = [100.0, 100.0]
    env.uav.position, env.uav.heading, env.uav.speed = np.array([985.0, 500.0]), 0.0, 10.0
    env.goal = np.array([990.0, 900.0])
    obs, *_ = env.step(4)
    scores = planner.scores(obs)
    action = int(planner.predict(obs)[0])
    assert scores["exit_step"][action] == scores["exit_step"].max()


def test_true_future_forecaster_matches_the_recorded_flight():
    env = UAMEnv()
    obs, _ = env.reset(seed=7)
    for _ in range(5):
        obs, *_ = env.step(4)
    rows = env._last["track_rows"]
    n = len(rows)
    assert n > 0
    forecast = TrueFutureForecaster(env)(obs["tracks"][:n], obs["track_mask"][:n])
    uav_now = env.uav.position.copy()
    ids = env.swarm.track_id[rows].copy()
    for h in range(env.config.forecast_horizon):
        env.step(4)
        still = env.swarm.track_id[rows] == ids  # rows that did not re-enter as new tracks
        truth = (env.swarm.position[rows] - uav_now) / env.config.tracking_radius
        np.testing.assert_allclose(forecast[still, h], truth[still], atol=1e-12)


class ReplayedForecaster:
    """A forecaster that replays a recorded perfect forecast: feeds the planner exactly what the oracle saw."""

    def __init__(self, recorded):
        self.recorded = recorded
        self.step = 0

    def __call__(self, tracks, track_mask):
        out = self.recorded[self.step]
        self.step += 1
        return out


def test_planner_with_a_perfect_forecaster_reproduces_the_oracle():
    env = UAMEnv()
    oracle = make_controller("oracle", env)
    true_future = oracle.forecaster
    recorded, actions = [], []

    def recording(tracks, track_mask):
        out = true_future(tracks, track_mask)
        recorded.append(out.copy())
        return out

    oracle.forecaster = recording
    obs, _ = env.reset(seed=3)
    for _ in range(120):
        action = int(oracle.predict(obs)[0])
        actions.append(action)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    # replay the flight with a planner fed the recorded forecasts (no simulator access for the targets)
    env2 = UAMEnv()
    replayed = SamplingPlanner(env2, forecaster=ReplayedForecaster(recorded))
    obs, _ = env2.reset(seed=3)
    replay_actions = []
    for _ in actions:  # with nothing tracked neither planner calls its forecaster, so the records stay aligned
        replay_actions.append(int(replayed.predict(obs)[0]))
        obs, *_ = env2.step(replay_actions[-1])
    assert replayed.forecaster.step == len(recorded)
    assert replay_actions == actions


def test_make_controller_rejects_unknown_names_and_planner_needs_a_forecaster():
    env = UAMEnv()
    with pytest.raises(ValueError, match="unknown controller"):
        make_controller("autopilot", env)
    with pytest.raises(ValueError, match="planner:NAME needs a forecaster"):
        make_controller("planner:", env)
    with pytest.raises(ValueError, match="must not be 'none'"):
        make_controller("planner:none", env)
    with pytest.raises(ValueError, match="horizon_steps"):
        SamplingPlanner(env, horizon_steps=-1)
    assert make_controller("cv-planner", env).forecaster_name == "cv"


@pytest.mark.parametrize("name", ["straight", "cv-planner", "oracle"])
def test_controllers_fly_seeded_flights_deterministically(name):
    outcomes = []
    for _ in range(2):
        env = UAMEnv(time_limit_steps=80)
        policy = make_controller(name, env)
        obs, _ = env.reset(seed=21)
        trace = []
        for _ in range(80):
            action = int(policy.predict(obs)[0])
            trace.append(action)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        outcomes.append((trace, info.get("outcome")))
    assert outcomes[0] == outcomes[1]
