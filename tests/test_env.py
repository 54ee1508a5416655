"""UAM-v0: registration, API contracts, seeding, events within a step, bad input and extremes."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_uam
from sb3_uam.envs import register_envs
from sb3_uam.envs.reward import TERM_NAMES
from sb3_uam.envs.targets import WANDER
from sb3_uam.envs.uam_env import UAMEnv


def rollout(env: gym.Env, seed: int, steps: int = 200, action_seed: int = 0):
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(int(rng.integers(9)))
        trace.append((obs, reward, terminated, truncated, info))
        if terminated or truncated:
            obs, _ = env.reset()
            trace.append(obs)
    return trace


def assert_same(a, b) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            assert_same(a[key], b[key])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_same(x, y)
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b)
    else:
        assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))


def test_import_registers_and_registration_is_idempotent():
    assert sb3_uam.ENV_ID in gym.registry
    register_envs()
    register_envs()
    env = gym.make("UAM-v0", density=120, max_speed=15)
    assert env.unwrapped.config.density == 120
    assert env.unwrapped.config.n_targets == 120
    assert env.unwrapped.config.uav_speed_limit == env.unwrapped.config.target_speed_limit == 15


def test_make_with_module_prefix_in_fresh_process():
    code = "import gymnasium as g; e = g.make('sb3_uam:UAM-v0'); o, _ = e.reset(seed=1); print(sorted(o))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "sectors" in out and "tracks" in out


# SB3's checker guesses image or flat-vector policies from shapes. The design fixes `tracks` (K, T, 2) and
# `track_mask` (K, T), read by FusedSectorExtractor, not by CNN or MLP policies: these four notes are expected.
SB3_ALLOWED = (
    "Your observation track_mask has an unconventional shape",
    "It seems that your observation tracks is an image but its `dtype` is (float32)",
    "It seems that your observation space tracks is an image but the upper and lower bounds are not in [0, 255]",
    "The minimal resolution for an image is 36x36",
)


def test_gymnasium_and_sb3_env_checkers_pass():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(UAMEnv(), skip_render_check=True)
    assert [str(w.message) for w in caught if issubclass(w.category, UserWarning)] == []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(UAMEnv(), warn=True)
    unexpected = [str(w.message) for w in caught if issubclass(w.category, UserWarning)]
    unexpected = [m for m in unexpected if not m.startswith(SB3_ALLOWED)]
    assert unexpected == []


def test_observation_layout_matches_design():
    env = UAMEnv()
    obs, _ = env.reset(seed=3)
    shapes = {key: value.shape for key, value in obs.items()}
    assert shapes == {
        "ego": (2,),
        "goal": (2,),
        "sectors": (9,),
        "edge": (9,),
        "forecast_edge": (9,),
        "tracks": (16, 20, 2),
        "track_mask": (16, 20),
    }
    assert env.observation_space.contains(obs)
    cfg = env.config
    assert obs["ego"][0] == pytest.approx(env.uav.heading / math.pi)
    assert obs["ego"][1] == pytest.approx(env.uav.speed / cfg.max_speed)
    assert obs["goal"][1] == pytest.approx(np.hypot(*(env.goal - env.uav.position)) / (math.sqrt(2) * 1000), rel=1e-5)
    # masked slots are zero, observed slots hold real offsets
    assert np.all(obs["tracks"][obs["track_mask"] == 0] == 0)


def test_seeded_rollouts_of_two_instances_are_identical():
    assert_same(rollout(UAMEnv(), seed=11), rollout(UAMEnv(), seed=11))
    first, other = rollout(UAMEnv(), seed=11, steps=30), rollout(UAMEnv(), seed=12, steps=30)
    assert not np.array_equal(first[0]["sectors"], other[0]["sectors"]) or not np.array_equal(first[0]["goal"], other[0]["goal"])


def test_reset_respects_start_goal_and_clearance():
    env = UAMEnv()
    for seed in range(30):
        env.reset(seed=seed)
        start, goal = env.uav.position, env.goal
        assert np.all((start >= 50) & (start <= 950)) and np.all((goal >= 50) & (goal <= 950))
        assert np.hypot(*(goal - start)) >= 300
        assert np.min(np.hypot(*(env.swarm.position - start).T)) >= 50
        assert 2.0 <= env.uav.speed <= 10.0


def test_step_info_contract_and_reward_is_sum_of_terms():
    env = UAMEnv(time_limit_steps=40)
    env.reset(seed=0)
    for _ in range(40):
        obs, reward, terminated, truncated, info = env.step(4)
        assert set(info["reward_terms"]) == set(TERM_NAMES)
        assert reward == pytest.approx(sum(info["reward_terms"].values()))
        assert info["min_separation"] >= 0
        if terminated or truncated:
            assert info["outcome"] in ("goal", "collision", "boundary", "timeout")
            assert info["is_success"] == (info["outcome"] == "goal")
            assert truncated == (info["outcome"] == "timeout")
            break
        assert info["is_success"] is False and "outcome" not in info
    assert terminated or truncated


def test_reward_scale_multiplies_the_reward_but_not_the_terms():
    plain, scaled = UAMEnv(), UAMEnv(reward_scale=0.01)
    plain.reset(seed=5)
    scaled.reset(seed=5)
    for _ in range(20):
        _, r1, *_, info1 = plain.step(4)
        _, r2, *_, info2 = scaled.step(4)
        assert info1["reward_terms"] == info2["reward_terms"]
        assert r2 == pytest.approx(0.01 * r1)


def test_observations_and_infos_are_fresh_objects():
    env = UAMEnv()
    first, info0 = env.reset(seed=0)
    second, _, _, _, info1 = env.step(4)
    for key in first:
        assert first[key] is not second[key]
        assert not np.shares_memory(first[key], second[key])
    assert info0 is not info1


def place_crossing_target(env: UAMEnv) -> None:
    """UAV at (500, 500) flying +x at 30 m/s; one target crossing its path at 30 m/s mid-step."""
    env.uav.position = np.array([500.0, 500.0])
    env.uav.heading, env.uav.speed = 0.0, 30.0
    env.goal = np.array([900.0, 900.0])
    sw = env.swarm
    sw.position[0] = [507.5, 492.5]
    sw.heading[0], sw.speed[0], sw.mode[0] = math.pi / 2, 30.0, WANDER
    sw.acceleration[0], sw.yaw_rate[0], sw.hold_left[0] = 0.0, 0.0, 100.0


def test_target_crossing_between_step_ends_is_a_collision():
    env = UAMEnv(density=1, max_speed=30)  # one target
    env.reset(seed=0)
    place_crossing_target(env)
    _, reward, terminated, _, info = env.step(4)  # straight, hold speed
    # at both step ends the target is 10.6 m away, yet the paths meet at t = 0.25 s
    assert np.hypot(*(env.swarm.position[0] - env.uav.position)) > 10
    assert terminated and info["outcome"] == "collision"
    assert info["min_separation"] == pytest.approx(0.0, abs=1e-9)
    assert info["reward_terms"]["terminal"] == -env.config.reward_weights.crash


def test_goal_reached_mid_step_and_boundary_violation():
    env = UAMEnv(density=0, max_speed=30)
    env.reset(seed=0)
    env.uav.position, env.uav.heading, env.uav.speed = np.array([500.0, 500.0]), 0.0, 30.0
    env.goal = np.array([512.0, 500.0])  # the UAV passes within 10 m of it during the step and leaves again
    *_, terminated, _, info = env.step(4)
    assert terminated and info["outcome"] == "goal" and info["is_success"]
    env.reset(seed=0)
    env.uav.position, env.uav.heading, env.uav.speed = np.array([995.0, 500.0]), 0.0, 20.0
    *_, terminated, _, info = env.step(4)
    assert terminated and info["outcome"] == "boundary"


def test_timeout_truncates_with_outcome():
    env = UAMEnv(density=0, time_limit_steps=1)
    env.reset(seed=0)
    *_, terminated, truncated, info = env.step(4)
    assert truncated and not terminated and info["outcome"] == "timeout" and info["is_success"] is False


@pytest.mark.parametrize(
    "kwargs",
    [{"density": 0}, {"density": 300}, {"max_speed": 1, "uav_min_speed": 0.5}, {"max_speed": 30}, {"time_limit_steps": 1}],
)
def test_extremes_run_without_nan(kwargs):
    env = UAMEnv(**kwargs)
    for obs, *rest in [(o,) if isinstance(o, dict) else o for o in rollout(env, seed=5, steps=150)]:
        for value in obs.values():
            assert np.all(np.isfinite(value))
        if rest:
            reward, _, _, info = rest
            assert math.isfinite(reward) and all(math.isfinite(v) for v in info["reward_terms"].values())


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"density": -5}, "density"),
        ({"density": 1e6}, "density"),
        ({"density": "many"}, "density"),
        ({"max_speed": 0}, "max_speed"),
        ({"max_speed": float("nan")}, "max_speed"),
        ({"dt": 0}, "dt"),
        ({"time_limit_steps": 0}, "time_limit_steps"),
        ({"time_limit_steps": 2.5}, "time_limit_steps"),
        ({"max_tracks": 0}, "max_tracks"),
        ({"history_length": 1}, "history_length"),
        ({"n_sectors": 0}, "n_sectors"),
        ({"perception_radius": -1}, "perception_radius"),
        ({"tracking_radius": 50}, "tracking_radius"),
        ({"intent_mix": (0.5, 0.5, 0.5)}, "intent_mix"),
        ({"sense_boundary": "yes"}, "sense_boundary"),
        ({"uav_min_speed": 20}, "uav_min_speed"),
        ({"safe_distance": 1}, "safe_distance"),
        ({"reward_scale": 0}, "reward_scale"),
        ({"reward_weights": {"crash": -1}}, "reward_weights.crash"),
        ({"reward_weights": {"bogus": 1}}, "reward weight"),
        ({"wingspan": 3}, "unknown airspace parameter"),
        ({"render_mode": "video"}, "render_mode"),
        ({"forecaster": 42}, "forecaster"),
    ],
)
def test_bad_parameters_raise_clear_errors(kwargs, name):
    with pytest.raises(ValueError, match=name.replace(".", r"\.")) as error:
        UAMEnv(**kwargs)
    assert "must" in str(error.value) or "unknown" in str(error.value)


@pytest.mark.parametrize("action", [-1, 9, 2.0, "left", None, np.array([1, 2]), True])
def test_actions_outside_the_space_raise(action):
    env = UAMEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be an integer in \[0, 8\]"):
        env.step(action)


def test_numpy_integer_actions_are_accepted():
    env = UAMEnv()
    env.reset(seed=0)
    env.step(np.int64(3))
    env.step(np.array(5))


def test_forecaster_none_drops_forecast_terms_and_callable_is_used():
    env = UAMEnv(forecaster="none")
    for item in rollout(env, seed=2, steps=50):
        if isinstance(item, tuple):
            terms = item[4]["reward_terms"]
            assert terms["forecast_trend"] == terms["forecast_threat"] == terms["forecast_proximity"] == 0.0
    calls = []

    def standing_still(tracks, mask):
        calls.append(tracks.shape)
        return np.repeat(tracks[:, -1:], 6, axis=1)

    env = UAMEnv(forecaster=standing_still)
    env.reset(seed=2)
    env.step(4)
    assert calls and all(shape[1:] == (20, 2) for shape in calls)


def test_sense_boundary_off_gives_all_ones_edge():
    env = UAMEnv(sense_boundary=False)
    obs, _ = env.reset(seed=0)
    env.uav.position = np.array([990.0, 500.0])
    obs, *_ = env.step(4)
    assert np.all(obs["edge"] == 1) and np.all(obs["forecast_edge"] == 1)
    env = UAMEnv(sense_boundary=True, density=0)
    env.reset(seed=0)
    env.uav.position, env.uav.heading = np.array([960.0, 500.0]), 0.0
    obs, *_ = env.step(4)
    assert obs["sectors"].min() < 1 and np.array_equal(obs["sectors"], obs["edge"])


def test_rgb_array_frames_show_the_scene():
    env = UAMEnv(render_mode="rgb_array")
    env.reset(seed=0)
    env.step(4)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 20  # more than a blank canvas
    env.close()
    with pytest.warns(UserWarning, match="render_mode"):
        assert UAMEnv().render() is None


def test_targets_keep_density_speed_limits_and_reenter_inward():
    env = UAMEnv(density=150)
    env.reset(seed=4)
    ids = env.swarm.track_id.copy()
    for _ in range(600):
        env.swarm.step(env.config.dt)  # the targets alone: they never react to the UAV
        sw = env.swarm
        assert sw.n == 150
        assert np.all((sw.speed >= 1.0 - 1e-12) & (sw.speed <= 10.0 + 1e-12))
        assert np.all((sw.position >= 0) & (sw.position <= 1000))
        assert np.all((sw.heading >= -math.pi) & (sw.heading < math.pi))
    assert (env.swarm.track_id != ids).any()  # some re-entered as new tracks
    assert env.swarm.track_id.max() >= 150
