import json
import math
import shutil

import gymnasium as gym
import numpy as np
import pytest
import torch

import sb3_uam  # noqa: F401  (registers UAM-v0)
from sb3_uam.envs.config import AirspaceConfig
from sb3_uam.envs.targets import INTENT_NAMES
from sb3_uam.prediction import (
    FORECASTER_NAMES,
    LEARNED_FORECASTERS,
    Forecaster,
    ForecastSpec,
    env_forecaster,
    generate_dataset,
    load_forecaster,
)
from sb3_uam.prediction.loading import WEIGHTS_DIR, load_learned_file, save_learned, write_manifest
from sb3_uam.prediction.models import build_learned, set_parallel_scan

T, K = 20, 6
R = 150.0


@pytest.fixture(scope="module")
def forecasters():
    return {name: load_forecaster(name) for name in FORECASTER_NAMES}


def _line(batch: tuple[int, ...], velocity=(0.02, -0.01), acceleration=(0.0, 0.0), steps=T + K):
    """Positions on a polynomial path, history (..., T, 2) and truth (..., K, 2)."""
    t = torch.arange(steps, dtype=torch.float64)[:, None]
    path = torch.tensor([0.1, -0.2], dtype=torch.float64) + torch.tensor(velocity, dtype=torch.float64) * t
    path = path + 0.5 * torch.tensor(acceleration, dtype=torch.float64) * t**2
    path = path.expand(*batch, steps, 2).to(torch.float32)
    return path[..., :T, :].clone(), path[..., T:, :].clone()


def test_names_and_registry():
    assert set(LEARNED_FORECASTERS) <= set(FORECASTER_NAMES)
    assert {"glppm", "series2", "parallel", "lstm", "mamba", "gru", "cv", "ca", "imm"} == set(FORECASTER_NAMES)
    with pytest.raises(ValueError, match="forecaster must be one of"):
        load_forecaster("kalman9000")


@pytest.mark.parametrize("batch", [(), (3,), (2, 5), (1, 1, 4)])
def test_output_shape_and_empty_history(forecasters, batch):
    gen = torch.Generator().manual_seed(0)
    tracks = torch.randn(*batch, T, 2, generator=gen) * 0.3
    mask = (torch.rand(*batch, T, generator=gen) > 0.3).float()
    mask[..., -1] = 1.0
    for name, model in forecasters.items():
        assert isinstance(model, Forecaster)
        out = model(tracks, mask)
        assert out.shape == (*batch, K, 2), name
        assert torch.isfinite(out).all(), name
        # an all-empty history: zeros, never NaN (whatever garbage sits in the unobserved slots)
        empty = model(torch.full((*batch, T, 2), float("nan")), torch.zeros(*batch, T))
        assert torch.equal(empty, torch.zeros(*batch, K, 2)), name


def test_short_and_gappy_histories(forecasters):
    tracks, _ = _line((4,))
    mask = torch.zeros(4, T)
    mask[0, -1] = 1  # one observation
    mask[1, -2:] = 1  # two
    mask[2, [3, 9, 19]] = 1  # gaps
    mask[3, :10] = 1  # stale: lost 10 steps ago
    for name, model in forecasters.items():
        out = model(tracks, mask)
        assert torch.isfinite(out).all(), name
    # a single observation: cv stands still
    out = forecasters["cv"](tracks, mask)
    assert torch.allclose(out[0], tracks[0, -1].expand(K, 2))


def test_cv_and_ca_exact(forecasters):
    tracks, truth = _line((3,), velocity=(0.01, 0.02))
    mask = torch.ones(3, T)
    mask[1, ::2] = 0  # gappy but still a straight line
    assert torch.allclose(forecasters["cv"](tracks, mask), truth, atol=1e-5)
    assert torch.allclose(forecasters["ca"](tracks, mask), truth, atol=1e-5)
    tracks, truth = _line((2,), velocity=(0.01, 0.0), acceleration=(0.0005, -0.0003))
    mask = torch.ones(2, T)
    mask[1, [18, 16]] = 0  # unevenly spaced newest three observations
    assert torch.allclose(forecasters["ca"](tracks, mask), truth, atol=1e-5)
    assert not torch.allclose(forecasters["cv"](tracks, mask), truth, atol=1e-4)


def test_imm_follows_coordinated_turn_better_than_cv(forecasters):
    speed, rate, dt = 8.0, math.radians(20.0), 0.5  # [m/s], [rad/s], [s]
    t = np.arange(T + K) * dt
    phase = rate * t
    path = np.stack([speed / rate * np.sin(phase), speed / rate * (1 - np.cos(phase))], -1) / R
    tracks = torch.tensor(path[:T], dtype=torch.float32)[None]
    truth = torch.tensor(path[T:], dtype=torch.float32)[None]
    mask = torch.ones(1, T)
    err = {n: ((forecasters[n](tracks, mask) - truth).norm(dim=-1)[0, -1] * R).item() for n in ("cv", "imm")}
    assert err["imm"] < 0.5 * err["cv"], err


def test_weights_load_frozen_and_small():
    manifest = json.loads((WEIGHTS_DIR / "manifest.json").read_text())["files"]
    for name in LEARNED_FORECASTERS:
        assert f"{name}.pt" in manifest
        assert (WEIGHTS_DIR / f"{name}.pt").stat().st_size < 1_000_000
        model = load_forecaster(name)
        assert not model.training
        assert all(not p.requires_grad for p in model.parameters())
        assert model.metadata["forecast_horizon"] == K and model.metadata["history_length"] == T


def test_checksum_mismatch_refused(tmp_path):
    shutil.copytree(WEIGHTS_DIR, tmp_path / "weights")
    file = tmp_path / "weights" / "glppm.pt"
    data = bytearray(file.read_bytes())
    data[-10] ^= 0xFF
    file.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="glppm.pt"):
        load_forecaster("glppm", weights_dir=tmp_path / "weights")
    load_forecaster("lstm", weights_dir=tmp_path / "weights")  # the intact files still load


def test_config_mismatch_refused():
    with pytest.raises(ValueError, match="forecast_horizon"):
        load_forecaster("glppm", AirspaceConfig(forecast_horizon=5))
    with pytest.raises(ValueError, match="tracking_radius"):
        env_forecaster("lstm", AirspaceConfig(tracking_radius=200.0))
    with pytest.raises(ValueError, match="history_length"):
        gym.make("UAM-v0", forecaster="glppm", history_length=10)
    model = load_forecaster("glppm")
    with pytest.raises(ValueError, match="dt"):
        model.check_config(ForecastSpec(dt=0.25))
    with pytest.raises(ValueError, match="history_length 20"):
        model(torch.zeros(3, 10, 2), torch.ones(3, 10))
    # classical forecasters are built for the config they are given
    assert load_forecaster("cv", AirspaceConfig(forecast_horizon=4))(torch.zeros(2, T, 2), torch.ones(2, T)).shape == (2, 4, 2)


def test_save_load_roundtrip(tmp_path):
    model = build_learned("glppm").eval()
    save_learned(model, tmp_path / "glppm.pt")
    write_manifest(tmp_path)
    loaded, _ = load_learned_file(tmp_path / "glppm.pt")
    tracks, _ = _line((5,))
    mask = torch.ones(5, T)
    with torch.inference_mode():
        assert torch.allclose(model(tracks, mask), loaded.eval()(tracks, mask), atol=1e-6)


def test_parallel_and_sequential_scan_agree():
    model = build_learned("glppm").eval()
    tracks, _ = _line((4,))
    mask = torch.ones(4, T)
    with torch.inference_mode():
        set_parallel_scan(model, False)
        sequential = model(tracks, mask)
        set_parallel_scan(model, True)
        parallel = model(tracks, mask)
    assert torch.allclose(sequential, parallel, atol=1e-5)


def test_generator_deterministic(tmp_path):
    a = generate_dataset(600, seed=123, cache=False)
    b = generate_dataset(600, seed=123, cache_dir=tmp_path)
    c = generate_dataset(600, seed=123, cache_dir=tmp_path)  # from the cache
    d = generate_dataset(600, seed=124, cache=False)
    assert list(tmp_path.glob("*.npz"))
    for key in a:
        assert np.array_equal(a[key], b[key]) and np.array_equal(a[key], c[key]), key
    assert not np.array_equal(a["tracks"], d["tracks"])
    n = 600
    assert a["tracks"].shape == (n, T, 2) and a["track_mask"].shape == (n, T) and a["future"].shape == (n, K, 2)
    assert set(np.unique(a["mode"])) <= set(range(len(INTENT_NAMES)))
    assert np.array_equal(a["n_observed"], a["track_mask"].sum(1))
    assert (a["tracks"][a["track_mask"] == 0] == 0).all()
    assert (a["track_mask"][:, -1] == 1).all()  # the K rows are targets in range now
    # the truth continues the history: one step moves at most max_speed * dt
    step = np.linalg.norm(a["future"][:, 0] - a["tracks"][:, -1], axis=-1) * R
    assert step.max() <= 10.0 * 0.5 + 1e-3


def test_env_forecaster_inside_env():
    hook = env_forecaster("glppm", AirspaceConfig())
    tracks = np.zeros((16, T, 2), np.float32)
    mask = np.zeros((16, T), np.float32)
    tracks[:3], mask[:3] = np.asarray(_line((3,))[0]), 1.0
    out = hook(tracks, mask)
    assert out.shape == (16, K, 2) and out.dtype == np.float32
    assert (out[3:] == 0).all() and np.isfinite(out).all()

    env = gym.make("UAM-v0", forecaster="glppm")
    obs, _ = env.reset(seed=3)
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.isfinite(reward)
        assert "forecast_threat" in info["reward_terms"]
        if terminated or truncated:
            break
    env.close()


@pytest.mark.parametrize("name", ["glppm", "parallel", "mamba"])
def test_last_position_scan_matches_the_full_mamba_forward(name):
    model = load_forecaster(name)
    x = torch.randn(7, 20, model.gab.config.d_model)
    torch.testing.assert_close(model.gab.forward_last(x), model.gab(x)[:, -1], atol=1e-5, rtol=1e-5)


def test_last_position_scan_gradients_match_the_full_forward():
    """Training runs through ``forward_last``: its gradients must be the full forward's."""
    model = load_forecaster("glppm")
    for p in model.parameters():
        p.requires_grad_(True)
    x = torch.randn(5, 20, model.gab.config.d_model)
    grads = []
    for forward in (model.gab.forward_last, lambda v: model.gab(v)[:, -1]):
        model.zero_grad()
        forward(x).square().sum().backward()
        grads.append([p.grad.clone() for p in model.gab.parameters()])
    for fast, full in zip(*grads, strict=True):
        torch.testing.assert_close(fast, full, atol=1e-4, rtol=1e-4)


def test_imm_kernel_matches_the_batched_torch_reference():
    """The compiled IMM equals its batched-torch reference on gappy, late-starting and empty histories.

    Exact to rounding over a few updates; over 20 updates the covariance update's cancellation (predicted position
    variance >> measurement variance) amplifies float64 rounding, so long histories agree to 1e-3 x the tracking
    radius (0.15 m, against the IMM's 5 m error at t+k).
    """
    from imm_reference import imm_reference_forecast

    from sb3_uam.prediction.classical import IMMForecaster

    imm = IMMForecaster()
    gen = torch.Generator().manual_seed(7)
    B, T = 64, imm.spec.history_length
    steps = torch.randn(B, 1, 2, generator=gen) * 0.03 + torch.randn(B, T, 2, generator=gen) * 0.004
    tracks = (torch.randn(B, 1, 2, generator=gen) * 0.5 + steps.cumsum(1)).double()
    late = torch.rand(B, T, generator=gen) > 0.25
    late[:, :12] = False  # late starts: at most 8 observations
    late[8:12] = False  # no observation at all
    late[12:16, 15] = True  # a single observation
    torch.testing.assert_close(imm._forecast(tracks, late), imm_reference_forecast(imm, tracks, late), atol=1e-9, rtol=1e-7)
    gappy = torch.rand(B, T, generator=gen) > 0.25
    torch.testing.assert_close(imm._forecast(tracks, gappy), imm_reference_forecast(imm, tracks, gappy), atol=1e-3, rtol=0)


def test_last_position_scan_time_major_matches_batch_first():
    model = load_forecaster("mamba")  # two Mamba layers: the earlier ones run whole
    x = torch.randn(6, 20, model.gab.config.d_model)
    torch.testing.assert_close(
        model.gab.forward_last(x.transpose(0, 1).contiguous(), time_major=True), model.gab(x)[:, -1], atol=1e-5, rtol=1e-5
    )
