"""The fast forecaster runners of the vec-env wrapper give the module's forecasts, and the batched sector kernel
gives :func:`forecast_sector_distances`' numbers."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sb3_uam.envs.sensing import batch_forecast_sector_distances, forecast_sector_distances
from sb3_uam.features import FORECAST_KEY, ForecastSectorsVecEnv, make_uam_vec_env
from sb3_uam.prediction import ForecastSpec, generate_dataset, load_forecaster
from sb3_uam.prediction.inference import GLPPMRunner, ModuleRunner, _network_input_kernel, final_position_runner
from sb3_uam.prediction.models import build_learned

# 1e-5 of the tracking radius is 1.5 mm: float32 rounding of sums taken in another order, nothing more
ATOL = 1e-5


@pytest.fixture(scope="module")
def histories() -> tuple[np.ndarray, np.ndarray]:
    """Real environment histories (gappy, late-starting) plus an empty one and one with a single observation."""
    data = generate_dataset(300, seed=123, cache=False)
    tracks, observed = data["tracks"].astype(np.float32), data["track_mask"] > 0.5
    single = np.zeros_like(observed[:1])
    single[0, 7] = True
    observed = np.concatenate([observed, np.zeros_like(observed[:1]), single])
    tracks = np.concatenate([tracks, np.full_like(tracks[:1], 0.3), tracks[:1]]) * observed[..., None]
    return tracks, observed


def module_final(model: torch.nn.Module, tracks: np.ndarray, observed: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return model(torch.from_numpy(tracks), torch.from_numpy(observed.astype(np.float32)))[:, -1].numpy()


def frozen(model: torch.nn.Module) -> torch.nn.Module:
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model


def test_network_input_kernel_is_the_modules_encoding_bit_for_bit(histories):
    tracks, observed = histories
    model = load_forecaster("glppm")
    runner = GLPPMRunner(model)
    features, newest = _network_input_kernel(tracks, observed, runner.scale, runner.step_scale)
    expected, expected_newest = model.features(torch.from_numpy(tracks), torch.from_numpy(observed))
    np.testing.assert_array_equal(features, expected.numpy())
    np.testing.assert_array_equal(newest, expected_newest.numpy())


def test_glppm_runner_matches_the_shipped_module(histories):
    tracks, observed = histories
    model = load_forecaster("glppm")
    runner = final_position_runner(model)
    assert isinstance(runner, GLPPMRunner)
    expected = module_final(model, tracks, observed)
    got = runner(tracks, observed)
    assert got.shape == (len(tracks), 2) and got.dtype == np.float32
    np.testing.assert_allclose(got, expected, atol=ATOL, rtol=0)
    np.testing.assert_array_equal(got[-2], 0.0)  # no observation forecasts 0, as Forecaster.forward does
    for size in (1, 7):  # single rows and odd batches take the same path
        np.testing.assert_allclose(runner(tracks[:size], observed[:size]), expected[:size], atol=ATOL, rtol=0)
    assert runner(tracks[:0], observed[:0]).shape == (0, 2)


def test_glppm_runner_matches_other_sizes_and_biases(histories):
    """Untrained GLPPMs of other widths (weights drawn, biases non-zero) exercise every index of the kernels."""
    tracks, observed = histories
    torch.manual_seed(3)
    model = frozen(build_learned("glppm", ForecastSpec(), lstm_hidden=24, d_model=8, d_state=3, head_hidden=16))
    with torch.no_grad():
        for p in model.parameters():
            p.add_(torch.randn_like(p) * 0.2)
    np.testing.assert_allclose(GLPPMRunner(model)(tracks, observed), module_final(model, tracks, observed), atol=ATOL, rtol=0)


def test_other_forecasters_run_as_their_module_exactly(histories):
    tracks, observed = histories
    for name in ("parallel", "cv"):
        model = load_forecaster(name)
        assert not GLPPMRunner.supports(model)
        runner = final_position_runner(model)
        assert isinstance(runner, ModuleRunner)
        np.testing.assert_array_equal(runner(tracks, observed), module_final(model, tracks, observed))
    with pytest.raises(ValueError, match="GLPPMRunner needs a GLPPM"):
        GLPPMRunner(load_forecaster("mamba"))


def test_batch_sector_kernel_equals_forecast_sector_distances():
    rng = np.random.default_rng(0)
    n_obs, k, n = 5, 6, 9
    final = (rng.normal(size=(n_obs, k, 2)) * 0.5).astype(np.float32)
    valid = rng.random((n_obs, k)) > 0.3
    ego = np.stack([rng.uniform(-1, 1, n_obs), rng.uniform(0, 1, n_obs)], -1).astype(np.float32)
    edge = rng.uniform(0, 1, (n_obs, n)).astype(np.float32)
    radius, tracking, limit, lead = 100.0, 150.0, 20.0, 3.0
    heading = ego[:, 0].astype(np.float64) * np.pi
    speed = ego[:, 1].astype(np.float64) * limit
    velocity = np.stack([speed * np.cos(heading), speed * np.sin(heading)], -1)
    expected = forecast_sector_distances(final * tracking, valid, heading, velocity, lead, radius, n, edge.astype(np.float64))
    batch, track = valid.nonzero()
    got = batch_forecast_sector_distances(final[batch, track], batch, ego, edge, tracking, limit, lead, radius)
    assert got.dtype == np.float32 and got.shape == (n_obs, n)
    np.testing.assert_allclose(got, expected.astype(np.float32), atol=1e-6, rtol=0)
    assert (got < 1).any() and (got == edge).any()  # both a target and an edge decided some sector


def test_wrapper_fast_path_gives_the_modules_forecast_sectors():
    fast = make_uam_vec_env(2, forecaster="glppm", seed=4)
    slow = ForecastSectorsVecEnv(make_uam_vec_env(2, forecaster="none", seed=4), "glppm", fast=False)
    assert isinstance(fast._runner, GLPPMRunner) and isinstance(slow._runner, ModuleRunner)
    a, b = fast.reset(), slow.reset()
    informative = 0
    for _ in range(25):
        np.testing.assert_allclose(a[FORECAST_KEY], b[FORECAST_KEY], atol=1e-5, rtol=0)
        informative += int((a[FORECAST_KEY] < 1).sum())
        actions = np.zeros(2, dtype=np.int64)
        a, _, _, _ = fast.step(actions)
        b, _, _, _ = slow.step(actions)
    assert informative > 0
