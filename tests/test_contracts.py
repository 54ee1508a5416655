"""Environment contracts beyond Gymnasium's and SB3's checkers, tested the way Gymnasium tests its own environments.

* a pickled (or deep-copied) env, mid-episode, continues identically to the original, across resets too;
* ``SubprocVecEnv`` with the ``forkserver`` and ``spawn`` start methods flies the same flights as ``DummyVecEnv``
  (same seeds, same actions: observations, rewards, dones and infos equal bit for bit);
* ``VecCheckNan`` stays silent over a long random rollout at densities 0 to 300 (and no warning is issued);
* returned observations and infos are fresh objects every call, reset included: writing into them changes
  nothing in the environment's future.
"""

from __future__ import annotations

import copy
import functools
import math
import multiprocessing
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecCheckNan

import sb3_uam  # noqa: F401  (registers UAM-v0)
from sb3_uam.envs.uam_env import UAMEnv


def assert_same(a, b, where: str = "") -> None:
    """``a`` and ``b`` equal to the bit: same keys, same dtypes and shapes, same values (NaN equal to NaN)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and sorted(a) == sorted(b), f"{where}: keys {sorted(a)} != {sorted(b)}"
        for key in a:
            assert_same(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape, f"{where}: {a.dtype}{a.shape} vs {b!r}"
        assert a.tobytes() == b.tobytes(), f"{where}: arrays differ"
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), where
    else:
        assert type(a) is type(b) and a == b, f"{where}: {a!r} != {b!r}"


def actions_for(n: int, seed: int, n_envs: int | None = None) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.integers(0, 9, n if n_envs is None else (n, n_envs))


def run(env: gym.Env, actions: np.ndarray) -> list[tuple]:
    """Step through ``actions``, resetting (without a seed: the env's own stream continues) when an episode ends."""
    transcript = []
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(int(action))
        transcript.append((obs, reward, terminated, truncated, info))
        if terminated or truncated:
            transcript.append(env.reset())
    return transcript


# ---- pickling -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("maker", ["class", "gym.make"])
@pytest.mark.parametrize("clone", ["pickle", "deepcopy"])
def test_cloned_env_continues_identically(maker, clone):
    def make():
        kwargs = dict(density=150.0, time_limit_steps=70)
        return UAMEnv(**kwargs) if maker == "class" else gym.make("UAM-v0", **kwargs)

    env = make()
    env.reset(seed=11)
    run(env, actions_for(25, 0))  # mid-episode
    twin = pickle.loads(pickle.dumps(env)) if clone == "pickle" else copy.deepcopy(env)
    future = actions_for(300, 1)  # several episodes, through resets
    original, cloned = run(env, future), run(twin, future)
    assert sum(1 for step in original if len(step) == 2) >= 2, "the comparison should cross resets"
    assert_same(original, cloned, "transcript")


def test_same_seed_same_flight_other_seed_other_flight():
    a, b, c = UAMEnv(), UAMEnv(), UAMEnv()
    assert_same(a.reset(seed=5), b.reset(seed=5))
    c.reset(seed=6)
    actions = actions_for(80, 2)
    first, second, other = run(a, actions), run(b, actions), run(c, actions)
    assert_same(first, second)
    assert not np.array_equal(first[0][0]["goal"], other[0][0]["goal"])


# ---- vectorised environments: every start method flies the same flights --------------------------------------
def flights(vec_env, actions: np.ndarray, seed: int) -> list:
    vec_env.seed(seed)
    transcript = [(vec_env.reset(), copy.deepcopy(list(vec_env.reset_infos)))]
    for step_actions in actions:
        obs, rewards, dones, infos = vec_env.step(step_actions)
        transcript.append((obs, rewards, dones, list(infos)))
    vec_env.close()
    return transcript


@pytest.mark.parametrize("start_method", ["forkserver", "spawn"])
def test_subproc_vec_env_matches_dummy_vec_env(start_method):
    if start_method not in multiprocessing.get_all_start_methods():
        pytest.skip(f"{start_method} not available on this platform")
    # functools.partial of the env class, not a lambda of this module: spawned workers can import it
    env_fns = [functools.partial(UAMEnv, density=d, time_limit_steps=50) for d in (80.0, 300.0)]
    actions = actions_for(150, 3, n_envs=len(env_fns))
    if start_method == "forkserver":
        # the fork server imports SB3 and the env once; its workers fork from it instead of importing torch each
        multiprocessing.set_forkserver_preload(["stable_baselines3.common.vec_env.subproc_vec_env", "sb3_uam"])
    reference = flights(DummyVecEnv(env_fns), actions, seed=123)
    subproc = flights(SubprocVecEnv(env_fns, start_method=start_method), actions, seed=123)
    assert any(d.any() for _, _, d, _ in reference[1:]), "the comparison should cross auto-resets"
    assert_same(reference[0], subproc[0], f"{start_method} reset")
    for t, ((obs_a, rew_a, done_a, info_a), (obs_b, rew_b, done_b, info_b)) in enumerate(
        zip(reference[1:], subproc[1:], strict=True)
    ):
        assert_same((obs_a, done_a, info_a), (obs_b, done_b, info_b), f"{start_method} step {t}")
        # DummyVecEnv keeps rewards in a float32 buffer, SubprocVecEnv stacks the float64 ones (SB3's own choice):
        # equal to the bit once both are float32
        assert rew_a.dtype == np.float32 and rew_a.tobytes() == rew_b.astype(np.float32).tobytes(), f"step {t}"


# ---- NaN watch over a long rollout at every density -------------------------------------------------------------
def test_vec_check_nan_silent_over_long_rollout_densities_0_to_300():
    densities = (0.0, 40.0, 80.0, 150.0, 220.0, 300.0)
    venv = VecCheckNan(
        DummyVecEnv([functools.partial(UAMEnv, density=d) for d in densities]), raise_exception=True, check_inf=True
    )
    space = venv.observation_space
    venv.seed(0)
    rng = np.random.default_rng(0)
    steps, episodes = 600, 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a warning anywhere in the rollout fails the test
        obs = venv.reset()
        for _ in range(steps):
            obs, rewards, dones, infos = venv.step(rng.integers(0, 9, len(densities)))
            assert np.all(np.isfinite(rewards))
            for i in range(len(densities)):
                assert space.contains({k: v[i] for k, v in obs.items()})
                assert all(math.isfinite(v) for v in infos[i]["reward_terms"].values())
            episodes += int(dones.sum())
    venv.close()
    assert steps * len(densities) >= 3000 and episodes >= len(densities)


# ---- fresh objects on every call ------------------------------------------------------------------------------
def _arrays(obs: dict) -> list[np.ndarray]:
    return [obs[k] for k in sorted(obs)]


def test_observations_and_infos_are_never_reused_objects():
    env = UAMEnv(density=120.0, time_limit_steps=40)
    kept_obs, kept_infos = [], []  # kept alive so that no id can be recycled
    obs, info = env.reset(seed=0)
    kept_obs.append(obs)
    kept_infos.append(info)
    for action in actions_for(130, 4):
        obs, _, terminated, truncated, info = env.step(int(action))
        kept_obs.append(obs)
        kept_infos.append(info)
        if terminated or truncated:
            obs, info = env.reset()
            kept_obs.append(obs)
            kept_infos.append(info)
    assert len(kept_obs) > 132, "the check should cross resets"
    objects = [o for obs in kept_obs for o in (obs, *_arrays(obs))] + kept_infos
    objects += [info["reward_terms"] for info in kept_infos if "reward_terms" in info]
    assert len({id(o) for o in objects}) == len(objects)
    for previous, current in zip(kept_obs, kept_obs[1:], strict=False):
        for a in _arrays(previous):
            assert not any(np.may_share_memory(a, b) for b in _arrays(current))


def test_writing_into_returned_objects_changes_nothing():
    env = UAMEnv(density=120.0, time_limit_steps=40)
    env.reset(seed=1)
    twin = pickle.loads(pickle.dumps(env))

    def vandalise(obs: dict, info: dict) -> None:
        for array in obs.values():
            array.fill(np.nan)
        for value in info.values():
            if isinstance(value, dict):
                value.clear()
        info.clear()

    for action in actions_for(130, 5):
        step_a = env.step(int(action))
        step_b = twin.step(int(action))
        assert_same(step_a, step_b)
        vandalise(step_a[0], step_a[4])
        if step_b[2] or step_b[3]:
            reset_a, reset_b = env.reset(), twin.reset()
            assert_same(reset_a, reset_b)
            vandalise(*reset_a)
