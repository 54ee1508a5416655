"""Sector geometry, edge ranging, the constant-velocity forecast and track histories."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sb3_uam.envs import sensing


def offset(bearing_deg: float, distance: float, heading: float = 0.0) -> np.ndarray:
    angle = heading + math.radians(bearing_deg)
    return np.array([[distance * math.cos(angle), distance * math.sin(angle)]])


@pytest.mark.parametrize(
    ("bearing_deg", "sector"),
    [(0.5, 1), (20, 1), (39.9, 1), (40.1, 2), (100, 3), (170, 5), (180, 5), (199, 5), (250, 7), (300, 8), (330, 9), (359.9, 9)],
)
@pytest.mark.parametrize("heading", [0.0, 1.0, -2.5, math.pi])
def test_target_at_known_bearing_lands_in_its_sector(bearing_deg, sector, heading):
    rel = offset(bearing_deg, 50.0, heading)
    assert sensing.sector_index(rel, np.array(heading))[0] == sector - 1
    distances = sensing.sector_distances(rel, np.array([True]), np.array(heading), 100.0)
    expected = np.ones(9)
    expected[sector - 1] = 0.5
    np.testing.assert_allclose(distances, expected, atol=1e-12)


def test_nearest_target_per_sector_and_range_and_validity():
    rel = np.concatenate([offset(20, 80), offset(25, 30), offset(200, 99.9), offset(200, 100.1), offset(300, 10)])
    valid = np.array([True, True, True, True, False])
    distances = sensing.sector_distances(rel, valid, np.array(0.0), 100.0)
    assert distances[0] == pytest.approx(0.3)  # the nearer of two in sector 1
    assert distances[5] == pytest.approx(0.999)  # 100.1 m is out of range
    assert distances[7] == 1.0  # invalid offset ignored
    assert np.count_nonzero(distances < 1) == 2


def test_seam_at_zero_and_360_degrees():
    tiny = 1e-12
    just_left = np.array([[10.0, tiny]])
    just_right = np.array([[10.0, -tiny]])
    assert sensing.sector_index(just_left, np.array(0.0))[0] == 0
    assert sensing.sector_index(just_right, np.array(0.0))[0] == 8


def test_batched_numpy_and_torch_agree():
    rng = np.random.default_rng(0)
    rel = rng.uniform(-150, 150, (4, 3, 12, 2))
    valid = rng.random((4, 3, 12)) < 0.8
    heading = rng.uniform(-math.pi, math.pi, (4, 3))
    out = sensing.sector_distances(rel, valid, heading, 100.0)
    assert out.shape == (4, 3, 9)
    for i in range(4):
        for j in range(3):
            np.testing.assert_array_equal(out[i, j], sensing.sector_distances(rel[i, j], valid[i, j], heading[i, j], 100.0))
    torch_out = sensing.sector_distances(
        torch.tensor(rel, dtype=torch.float32), torch.tensor(valid), torch.tensor(heading), 100.0
    )
    assert isinstance(torch_out, torch.Tensor) and torch_out.dtype == torch.float32
    np.testing.assert_allclose(torch_out.numpy(), out, atol=1e-5)


def test_edge_distances_along_bisectors():
    # facing +x, 50 m from the east edge: sector 1's bisector is 20 deg left of the nose
    edge = sensing.edge_distances(np.array([950.0, 500.0]), np.array(0.0), 1000.0, 100.0)
    assert edge[0] == pytest.approx(50 / math.cos(math.radians(20)) / 100)
    assert edge[8] == pytest.approx(edge[0])  # mirror image
    assert edge[4] == 1.0  # behind: 950 m of airspace
    corner = sensing.edge_distances(np.array([10.0, 10.0]), np.array(math.pi), 1000.0, 100.0)
    assert corner.min() < 0.2
    outside = sensing.edge_distances(np.array([-1.0, 500.0]), np.array(0.0), 1000.0, 100.0)
    assert np.all(outside == 0)


def test_forecast_sectors_use_the_uav_extrapolation_in_the_current_body_frame():
    # a target 50 m ahead standing still; the UAV flies at it at 10 m/s: in 3 s it is 20 m ahead
    forecast = np.array([[50.0, 0.0]])
    out = sensing.forecast_sector_distances(forecast, np.array([True]), np.array(0.0), np.array([10.0, 0.0]), 3.0, 100.0)
    assert out[0] == pytest.approx(0.2) or out[8] == pytest.approx(0.2)
    edge = np.full(9, 0.1)
    out = sensing.forecast_sector_distances(
        forecast, np.array([True]), np.array(0.0), np.array([10.0, 0.0]), 3.0, 100.0, forecast_edge=edge
    )
    assert np.all(out <= 0.1)


def test_constant_velocity_forecast_is_exact_on_lines_and_handles_gaps():
    T = 20
    t = np.arange(T, dtype=float)
    tracks = np.stack([0.1 + 0.01 * t, -0.2 + 0.02 * t], -1)[None]
    mask = np.ones((1, T))
    forecast, valid = sensing.constant_velocity_forecast(tracks, mask, 6)
    expected = np.stack([0.1 + 0.01 * (T - 1 + np.arange(1, 7)), -0.2 + 0.02 * (T - 1 + np.arange(1, 7))], -1)
    np.testing.assert_allclose(forecast[0], expected, atol=1e-12)
    assert valid[0]
    gappy = mask.copy()
    gappy[0, [18, 19, 10]] = 0  # newest two missing: the last observation is stale by two steps
    forecast_gappy, _ = sensing.constant_velocity_forecast(tracks * gappy[..., None], gappy, 6)
    np.testing.assert_allclose(forecast_gappy[0], expected, atol=1e-12)
    empty, valid = sensing.constant_velocity_forecast(np.zeros((3, T, 2)), np.zeros((3, T)), 6)
    assert np.all(empty == 0) and not valid.any()
    torch_forecast, _ = sensing.constant_velocity_forecast(torch.tensor(tracks), torch.tensor(mask), 6)
    np.testing.assert_allclose(torch_forecast.numpy(), forecast)


def test_track_history_orders_oldest_first_and_clears_new_tracks():
    history = sensing.TrackHistory(2, 3)
    for step in range(4):
        history.record(np.array([[step, 0.0], [100.0 + step, 0.0]]), np.array([0.0, 0.0]), 50.0)
    window, seen = history.window(np.array([0, 1]))
    np.testing.assert_array_equal(window[0, :, 0], [1, 2, 3])
    assert seen[0].all() and not seen[1].any()  # the second target is beyond 50 m
    history.record(np.array([[4.0, 0.0], [5.0, 0.0]]), np.array([0.0, 0.0]), 50.0, new_track=np.array([True, False]))
    _, seen = history.window(np.array([0]))
    np.testing.assert_array_equal(seen[0], [False, False, True])
