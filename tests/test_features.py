"""FusedSectorExtractor, the forecast-once vec env wrapper and their D3QN round trip."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

import sb3_uam  # noqa: F401  (registers UAM-v0)
from sb3_uam.d3qn import D3QN
from sb3_uam.envs.uam_env import UAMEnv
from sb3_uam.evaluation.runner import fly
from sb3_uam.features import (
    FEATURE_NAMES,
    FORECAST_KEY,
    ForecastSectorsVecEnv,
    FusedSectorExtractor,
    feature_names,
    fused_policy_kwargs,
    make_uam_vec_env,
    wrap_env_for,
)

SHORT = {"time_limit_steps": 40}  # short episodes: resets and terminal observations within a few hundred steps


def learned_forecaster() -> torch.nn.Module:
    """A small learned forecaster: the shipped LSTM if present, else the same architecture untrained (frozen)."""
    from sb3_uam.prediction import ForecastSpec, load_forecaster
    from sb3_uam.prediction.loading import WEIGHTS_DIR
    from sb3_uam.prediction.models import build_learned

    if (WEIGHTS_DIR / "lstm.pt").exists():
        return load_forecaster("lstm")
    torch.manual_seed(0)
    model = build_learned("lstm", ForecastSpec()).eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model


def tensors(obs: dict) -> dict[str, torch.Tensor]:
    return {key: torch.as_tensor(np.asarray(value))[None] for key, value in obs.items()}


def small_d3qn(env, forecaster, state: str = "fused", **kwargs) -> D3QN:
    return D3QN(
        "MultiInputPolicy",
        env,
        policy_kwargs=fused_policy_kwargs(forecaster=forecaster, state=state, net_arch=[32, 32]),
        learning_starts=64,
        batch_size=16,
        train_freq=4,
        buffer_size=2000,
        target_update_interval=100,
        seed=0,
        device="cpu",
        **kwargs,
    )


class CountingForward:
    """Counts calls of a module's forward (installed as an instance attribute)."""

    def __init__(self, module: torch.nn.Module) -> None:
        self.calls = 0
        self._forward = module.forward
        module.forward = self

    def __call__(self, *args, **kwargs):
        self.calls += 1
        return self._forward(*args, **kwargs)


@pytest.mark.parametrize("state, n", [("fused", 22), ("forecast", 13), ("current", 13)])
def test_states_have_their_features_and_names(state, n):
    env = UAMEnv()
    extractor = FusedSectorExtractor(env.observation_space, forecaster="cv", state=state)
    obs, _ = env.reset(seed=0)
    features = extractor(tensors(obs))
    assert features.shape == (1, n) and extractor.features_dim == n
    assert extractor.feature_names == feature_names(state) and len(feature_names(state)) == n
    assert features.dtype == torch.float32
    names = feature_names(state)
    assert names[:4] == ("heading", "speed", "goal_bearing", "goal_distance")
    assert ("sector_1" in names) == (state != "forecast") and ("forecast_sector_9" in names) == (state != "current")
    np.testing.assert_array_equal(features[0, :2].numpy(), obs["ego"])
    assert extractor.forecaster is None if state == "current" else extractor.forecaster is not None


def test_feature_names_constant():
    assert len(FEATURE_NAMES) == 22
    assert FEATURE_NAMES[4] == "sector_1" and FEATURE_NAMES[12] == "sector_9"
    assert FEATURE_NAMES[13] == "forecast_sector_1" and FEATURE_NAMES[-1] == "forecast_sector_9"
    with pytest.raises(ValueError, match="state"):
        feature_names("both")


def test_fused_features_match_the_environments_forecast_sectors():
    env = gym.make("UAM-v0", forecaster="cv", **SHORT)
    extractor = FusedSectorExtractor(env.observation_space, forecaster="cv")
    wrapped = ForecastSectorsVecEnv(
        make_uam_vec_env(1, forecaster="none", env_kwargs={"forecaster": "cv", **SHORT}, seed=3), "cv"
    )
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    vec_obs = wrapped.reset()
    checked = 0
    for _ in range(120):
        features = extractor(tensors(obs))[0].numpy()
        reference = env.unwrapped._last["forecast_sectors"]
        np.testing.assert_allclose(features[13:], reference, atol=1e-6, rtol=0)
        np.testing.assert_array_equal(features[4:13], obs["sectors"])
        np.testing.assert_allclose(vec_obs[FORECAST_KEY][0], reference, atol=1e-6, rtol=0)  # the wrapper agrees
        checked += int((reference < 1).any())
        action = int(rng.integers(9))
        obs, _, terminated, truncated, _ = env.step(action)
        vec_obs, _, _, _ = wrapped.step(np.array([action]))
        if terminated or truncated:
            obs, _ = env.reset()
    assert checked > 20  # the forecast sectors were not all empty


def test_wrapper_space_and_terminal_observations():
    venv = make_uam_vec_env(2, forecaster="cv", env_kwargs={"time_limit_steps": 3}, seed=0)
    assert isinstance(venv, ForecastSectorsVecEnv)
    assert venv.observation_space[FORECAST_KEY] == spaces.Box(0.0, 1.0, (9,), np.float32)
    assert venv.observation_space.airspace_config == venv.venv.observation_space.airspace_config
    obs = venv.reset()
    assert obs[FORECAST_KEY].shape == (2, 9)
    for _ in range(3):
        obs, _, dones, infos = venv.step(np.zeros(2, dtype=np.int64))
    assert dones.all()
    for info in infos:
        terminal = info["terminal_observation"]
        assert terminal[FORECAST_KEY].shape == (9,) and venv.observation_space.contains(
            {**terminal, FORECAST_KEY: terminal[FORECAST_KEY].astype(np.float32)}
        )


def test_forecaster_frozen_runs_once_per_step_and_never_in_training_batches():
    forecaster = learned_forecaster()
    venv = make_uam_vec_env(2, forecaster="none", env_kwargs=SHORT, seed=0)
    venv = ForecastSectorsVecEnv(venv, forecaster, fast=False)
    model = small_d3qn(venv, forecaster)
    extractors = [model.q_net.features_extractor, model.q_net_target.features_extractor]
    assert extractors[0].forecaster is not extractors[1].forecaster  # private copies (Polyak updates in place)
    before = [{k: v.clone() for k, v in e.forecaster.state_dict().items()} for e in extractors]
    in_extractors = [CountingForward(e.forecaster) for e in extractors]
    in_wrapper = CountingForward(venv.forecaster)
    steps = 160
    model.learn(steps)
    assert model.num_timesteps == steps
    assert sum(c.calls for c in in_extractors) == 0  # collection and training batches read the stored forecast
    vec_steps = steps // venv.num_envs
    assert vec_steps * 0.9 <= in_wrapper.calls <= vec_steps + 1  # once per vectorised step (+ reset), skipped if no tracks
    model.policy.set_training_mode(True)
    assert extractors[0].training  # the online network trains; its forecaster does not
    for extractor, state in zip(extractors, before, strict=True):
        assert not extractor.forecaster.training
        assert all(not p.requires_grad for p in extractor.forecaster.parameters())
        for key, value in extractor.forecaster.state_dict().items():
            assert torch.equal(value, state[key]), key


def test_save_load_needs_no_weights_file_and_deploys_on_a_raw_env(tmp_path, monkeypatch):
    forecaster = learned_forecaster()
    venv = make_uam_vec_env(2, forecaster=forecaster, env_kwargs=SHORT, seed=1)
    model = small_d3qn(venv, forecaster)
    model.learn(100)
    path = tmp_path / "fused.zip"
    model.save(path)

    import sb3_uam.prediction as prediction
    import sb3_uam.prediction.loading as loading

    def unavailable(*args, **kwargs):
        raise AssertionError("loading a saved agent must not read a weights file")

    for module, name in ((prediction, "load_forecaster"), (loading, "load_forecaster"), (loading, "load_learned_file")):
        monkeypatch.setattr(module, name, unavailable)
    loaded = D3QN.load(path, device="cpu", custom_objects={"buffer_size": 1})
    assert not loaded.q_net.features_extractor.forecaster.training
    for key, value in model.q_net.features_extractor.forecaster.state_dict().items():
        assert torch.equal(loaded.q_net.features_extractor.forecaster.state_dict()[key], value)

    env = UAMEnv(**SHORT)
    obs, _ = env.reset(seed=5)
    for _ in range(15):
        a, _ = model.predict(obs, deterministic=True)
        b, _ = loaded.predict(obs, deterministic=True)
        assert int(a) == int(b)
        obs, _, terminated, truncated, _ = env.step(int(a))
        if terminated or truncated:
            break

    # deployment: a raw single env (the extractor forecasts itself) gives the same actions as the wrapper
    raw_actions = []
    raw = UAMEnv(**SHORT)
    original_predict = loaded.predict

    def recording_predict(observation, *args, **kwargs):
        action, state = original_predict(observation, *args, **kwargs)
        raw_actions.append(int(np.asarray(action).reshape(-1)[0]))
        return action, state

    loaded.predict = recording_predict
    record = fly(loaded, raw, seed=7)
    assert record.steps == len(raw_actions)
    del loaded.predict
    wrapped = wrap_env_for(loaded, UAMEnv(**SHORT))
    assert FORECAST_KEY in wrapped.observation_space.spaces
    wrapped.seed(7)
    obs = wrapped.reset()
    wrapped_actions = []
    for _ in range(record.steps):
        action, _ = loaded.predict(obs, deterministic=True)
        wrapped_actions.append(int(action[0]))
        obs, _, dones, _ = wrapped.step(action)
    assert wrapped_actions == raw_actions


def test_geometry_comes_from_the_space_and_mismatches_raise():
    env = UAMEnv(dt=0.25)
    assert FusedSectorExtractor(env.observation_space, forecaster="cv", dt=0.25).geometry.dt == 0.25
    with pytest.raises(ValueError, match="dt"):
        FusedSectorExtractor(env.observation_space, forecaster="cv", dt=0.5)
    with pytest.raises(ValueError, match="perception_radius"):
        FusedSectorExtractor(env.observation_space, forecaster="cv", perception_radius=50.0)
    plain = spaces.Dict(dict(env.observation_space.spaces))  # no airspace_config
    with pytest.raises(ValueError, match="airspace_config"):
        FusedSectorExtractor(plain, forecaster="cv")
    cfg = env.config
    explicit = {
        "dt": cfg.dt,
        "forecast_horizon": cfg.forecast_horizon,
        "history_length": cfg.history_length,
        "perception_radius": cfg.perception_radius,
        "tracking_radius": cfg.tracking_radius,
        "uav_speed_limit": cfg.uav_speed_limit,
        "n_sectors": cfg.n_sectors,
    }
    extractor = FusedSectorExtractor(plain, forecaster="cv", **explicit)
    reference = FusedSectorExtractor(env.observation_space, forecaster="cv")
    obs, _ = env.reset(seed=2)
    torch.testing.assert_close(extractor(tensors(obs)), reference(tensors(obs)), rtol=0, atol=0)
    with pytest.raises(ValueError, match="forecaster"):
        FusedSectorExtractor(env.observation_space, forecaster="none", state="fused")
    with pytest.raises(ValueError, match="state"):
        FusedSectorExtractor(env.observation_space, forecaster="cv", state="both")


def test_current_state_without_forecaster_learns():
    venv = make_uam_vec_env(2, forecaster="none", env_kwargs=SHORT, seed=0)
    assert FORECAST_KEY not in venv.observation_space.spaces
    kwargs = fused_policy_kwargs(forecaster="none", state="current")
    assert kwargs["features_extractor_kwargs"]["forecaster"] == "none"
    model = small_d3qn(venv, "none", state="current")
    assert model.q_net.features_extractor.features_dim == 13
    model.learn(128)
    action, _ = model.predict(UAMEnv().reset(seed=0)[0], deterministic=True)
    assert 0 <= int(action) < 9
