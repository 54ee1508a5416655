"""Property-based tests (hypothesis): the geometry, kinematics and event detection hold for any input, not just examples.

* sector assignment: every offset lands in exactly one sector, the one its bearing says; rotating the offset
  and the heading together keeps the sector; the 0 / 2 pi seam goes to sector 1 / the last sector;
* kinematics: speed within [uav_min_speed, uav_speed_limit], heading wrapped, positions finite, observations in
  their space, for any action sequence through the environment and any valid airspace;
* closest approach: ``first_contact_time``, ``min_distance_in_step`` and ``exit_time`` agree with a reference that
  samples the straight-line motion at 1000 sub-steps;
* forecast-sector and edge geometry agree with a direct NumPy loop written here, also inside the running env;
* every invalid value of every constructor parameter raises a ``ValueError`` naming it (values generated per
  field type from ``dataclasses.fields(AirspaceConfig)``, not listed by hand).
"""

from __future__ import annotations

import dataclasses
import math
import os
import typing

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from sb3_uam.envs import dynamics, sensing
from sb3_uam.envs.config import AirspaceConfig, RewardWeights
from sb3_uam.envs.uam_env import UAMEnv

TWO_PI = 2.0 * math.pi
MARGIN = 1e-9  # [rad] bearings closer than this to a sector boundary may round either way
# SB3_UAM_PROPERTY_SCALE=20 multiplies every example count, for a deeper search outside CI
SCALE = float(os.environ.get("SB3_UAM_PROPERTY_SCALE", "1"))


def examples(n: int) -> int:
    return max(1, int(n * SCALE))


# database=None: no .hypothesis/ folder in the working tree; a failure prints its example and a reproduce blob
QUICK = dict(deadline=None, database=None, print_blob=True, suppress_health_check=[HealthCheck.too_slow])
FAST = settings(max_examples=examples(60), **QUICK)
ENV_RUNS = settings(max_examples=examples(25), **QUICK)

coordinate = st.floats(-1e4, 1e4, allow_nan=False, allow_subnormal=False)
heading_any = st.floats(-50.0, 50.0, allow_nan=False, allow_subnormal=False)  # several turns either way
n_sectors_any = st.one_of(st.just(9), st.integers(1, 36))


def reference_sector(dx: float, dy: float, heading: float, n_sectors: int) -> tuple[int, float]:
    """Sector of an offset by the definition (bearing counter-clockwise from the nose, width 2 pi / n) and the
    bearing's distance [rad] to the nearest sector boundary (the 0 / 2 pi seam included)."""
    bearing = (math.atan2(dy, dx) - heading) % TWO_PI
    width = TWO_PI / n_sectors
    index = min(int(bearing // width), n_sectors - 1)
    margin = min(bearing - index * width, (index + 1) * width - bearing, bearing, TWO_PI - bearing)
    return index, abs(margin)


def neighbours(index: int, n_sectors: int) -> set[int]:
    return {(index - 1) % n_sectors, index, (index + 1) % n_sectors}


# ---- sector assignment -----------------------------------------------------------------------------------------
@FAST
@given(dx=coordinate, dy=coordinate, heading=heading_any, n_sectors=n_sectors_any, radius=st.floats(1.0, 2e4))
def test_each_target_in_exactly_one_sector_the_one_its_bearing_says(dx, dy, heading, n_sectors, radius):
    assume(math.hypot(dx, dy) > 1e-6)
    index = int(sensing.sector_index(np.array([[dx, dy]]), np.array(heading), n_sectors)[0])
    assert 0 <= index < n_sectors
    expected, margin = reference_sector(dx, dy, heading, n_sectors)
    assert index == expected if margin > MARGIN else index in neighbours(expected, n_sectors)
    distances = sensing.sector_distances(np.array([[dx, dy]]), np.array([True]), np.array(heading), radius, n_sectors)
    d = math.hypot(dx, dy) / radius
    if d < 1.0:
        assert np.count_nonzero(distances < 1.0) == 1
        assert distances[index] == pytest.approx(d, rel=1e-12)
    else:
        assert np.all(distances == 1.0)  # out of range: no sector sees it


@FAST
@given(dx=coordinate, dy=coordinate, heading=heading_any, angle=heading_any, n_sectors=n_sectors_any)
def test_rotating_offset_and_heading_together_keeps_the_sector(dx, dy, heading, angle, n_sectors):
    assume(math.hypot(dx, dy) > 1e-3)
    c, s = math.cos(angle), math.sin(angle)
    rotated = np.array([[c * dx - s * dy, s * dx + c * dy]])
    before = int(sensing.sector_index(np.array([[dx, dy]]), np.array(heading), n_sectors)[0])
    after = int(sensing.sector_index(rotated, np.array(heading + angle), n_sectors)[0])
    _, margin = reference_sector(dx, dy, heading, n_sectors)
    assert after == before if margin > MARGIN else after in neighbours(before, n_sectors)


@FAST
@given(
    heading=heading_any,
    eps=st.floats(1e-10, 0.1) | st.floats(-0.1, -1e-10),
    distance=st.floats(1.0, 99.0),
    n_sectors=n_sectors_any,
)
def test_zero_two_pi_seam(heading, eps, distance, n_sectors):
    """Just counter-clockwise of the nose is sector 1 (index 0); just clockwise of it is the last sector."""
    assume(abs(eps) < TWO_PI / n_sectors - 1e-9)
    offset = np.array([[distance * math.cos(heading + eps), distance * math.sin(heading + eps)]])
    index = int(sensing.sector_index(offset, np.array(heading), n_sectors)[0])
    assert index == (0 if eps > 0 else n_sectors - 1)
    # the same heading written another way round the circle sees the same sector
    for other in (heading + TWO_PI, heading - TWO_PI, heading + 4 * TWO_PI):
        assert int(sensing.sector_index(offset, np.array(other), n_sectors)[0]) == index


def test_seam_exact_values():
    nose = np.array([[10.0, 0.0]])
    assert sensing.sector_index(nose, np.array(0.0))[0] == 0  # bearing exactly 0
    below = np.array([[10.0, -1e-300]])  # bearing a hair below 2 pi rounds to 2 pi
    assert sensing.sector_index(below, np.array(0.0))[0] == 8
    for h in (math.pi, -math.pi, np.nextafter(math.pi, 0.0), np.nextafter(-math.pi, 0.0)):
        behind = np.array([[-10.0, 0.0]])  # straight behind a UAV heading +-pi is its nose
        assert sensing.sector_index(behind, np.array(h))[0] in (0, 8)


@FAST
@given(
    rel=st.lists(st.tuples(coordinate, coordinate), min_size=1, max_size=12),
    heading=heading_any,
    radius=st.floats(1.0, 2e4),
)
def test_torch_and_numpy_sector_geometry_agree(rel, heading, radius):
    torch = pytest.importorskip("torch")
    rel_np = np.array(rel)
    valid = np.ones(len(rel), bool)
    expected = sensing.sector_distances(rel_np, valid, np.array(heading), radius)
    # float64 throughout (torch.tensor of a Python float would be float32 and round tiny headings to 0)
    heading_t = torch.tensor(heading, dtype=torch.float64)
    got = sensing.sector_distances(torch.tensor(rel_np), torch.tensor(valid), heading_t, radius)
    np.testing.assert_array_equal(got.numpy(), expected)


# ---- kinematics ----------------------------------------------------------------------------------------------
@FAST
@given(
    heading=heading_any,
    min_speed=st.floats(0.0, 20.0),
    span=st.floats(0.0, 30.0),
    speed_fraction=st.floats(0.0, 1.0),
    yaw_rate=st.floats(-10.0, 10.0),
    acceleration=st.floats(-50.0, 50.0),
    dt=st.floats(1e-3, 10.0),
)
def test_apply_command_keeps_speed_bounds_and_wraps_heading(heading, min_speed, span, speed_fraction, yaw_rate, acceleration, dt):
    max_speed = min_speed + span
    state = dynamics.UAVState(np.array([500.0, 500.0]), heading, min_speed + speed_fraction * span)
    start = dynamics.apply_command(state, yaw_rate, acceleration, dt, min_speed, max_speed)
    assert min_speed <= state.speed <= max_speed
    # [-pi, pi]: the wrap can land exactly on +pi (see test_heading_wrap_excludes_pi, an expected failure)
    assert -math.pi <= state.heading <= math.pi
    turned = heading + yaw_rate * dt
    assert math.cos(state.heading) == pytest.approx(math.cos(turned), abs=1e-9)
    assert math.sin(state.heading) == pytest.approx(math.sin(turned), abs=1e-9)
    np.testing.assert_allclose(
        state.position, start + state.speed * dt * np.array([math.cos(turned), math.sin(turned)]), atol=1e-6
    )


# The heading wrap ``(h + pi) % (2 pi) - pi`` returns +pi when ``h + pi`` is a tiny negative number: Python's float
# modulo rounds ``2 pi - 4e-16`` up to ``2 pi``. These headings were found by search; the fix belongs in
# sb3_uam/envs/dynamics.py (apply_command) and sb3_uam/envs/targets.py (wrap_angle, _advance_targets).
def test_heading_wrap_excludes_pi():
    state = dynamics.UAVState(np.zeros(2), -2.879793265790644, 5.0)
    dynamics.apply_command(state, -math.radians(30.0), 0.0, 0.5, 2.0, 10.0)
    assert -math.pi <= state.heading < math.pi, state.heading


def test_target_wrap_angle_excludes_pi():
    from sb3_uam.envs.targets import wrap_angle

    angle = float(np.nextafter(-math.pi, -4.0))
    assert -math.pi <= wrap_angle(angle) < math.pi, wrap_angle(angle)


@st.composite
def valid_airspace(draw) -> dict:
    """A random valid airspace: the parameters that shape the kinematics and the scene, kept consistent."""
    size = draw(st.floats(200.0, 3000.0))
    margin = draw(st.floats(1.0, size / 4))
    max_speed = draw(st.floats(0.5, 40.0))
    perception = draw(st.floats(5.0, size))
    return dict(
        airspace_size_m=size,
        boundary_margin=margin,
        min_start_goal_distance=draw(st.floats(0.0, 0.6)) * 0.9 * math.sqrt(2.0) * (size - 2 * margin),
        dt=draw(st.floats(0.05, 3.0)),
        max_speed=max_speed,
        uav_min_speed=draw(st.floats(0.0, 1.0)) * max_speed,
        target_min_speed=draw(st.floats(0.0, 1.0)) * max_speed,
        yaw_rate_deg=draw(st.floats(0.0, 360.0)),
        acceleration=draw(st.floats(0.0, 20.0)),
        density=draw(st.sampled_from([0.0, 1.0, 80.0, 300.0])),
        perception_radius=perception,
        tracking_radius=perception * draw(st.floats(1.0, 3.0)),
        n_sectors=draw(st.integers(1, 24)),
        history_length=draw(st.integers(2, 12)),
        forecast_horizon=draw(st.integers(1, 8)),
        max_tracks=draw(st.integers(1, 20)),
        sense_boundary=draw(st.booleans()),
        time_limit_steps=draw(st.integers(1, 120)),
    )


@ENV_RUNS
@given(
    airspace=valid_airspace(),
    seed=st.integers(0, 2**31 - 1),
    actions=st.lists(st.integers(0, 8), min_size=1, max_size=120),
)
def test_any_action_sequence_keeps_the_state_valid(airspace, seed, actions):
    env = UAMEnv(**airspace)
    cfg = env.config
    obs, _ = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        uav = env.uav
        assert cfg.uav_min_speed <= uav.speed <= cfg.uav_speed_limit
        assert -math.pi <= uav.heading <= math.pi
        assert np.all(np.isfinite(uav.position)) and np.all(np.isfinite(env.swarm.position))
        assert np.all(np.isfinite(env.swarm.speed)) and np.all(env.swarm.speed <= cfg.target_speed_limit + 1e-12)
        assert math.isfinite(reward) and all(math.isfinite(v) for v in info["reward_terms"].values())
        assert env.observation_space.contains(obs), {k: (v.min(), v.max()) for k, v in obs.items()}
        if terminated or truncated:
            assert info["outcome"] in ("goal", "collision", "boundary", "timeout")
            assert truncated == (info["outcome"] == "timeout")
            break
    env.close()


# ---- closest approach against a fine-step reference ------------------------------------------------------------
SUBSTEPS = 1000
position = st.floats(-200.0, 200.0, allow_subnormal=False)
velocity = st.one_of(st.just(0.0), st.floats(-50.0, 50.0, allow_subnormal=False))


@settings(max_examples=examples(150), **QUICK)
@given(px=position, py=position, vx=velocity, vy=velocity, radius=st.floats(0.1, 30.0), duration=st.floats(0.05, 2.0))
def test_closest_approach_matches_1000_substep_reference(px, py, vx, vy, radius, duration):
    p, v = np.array([[px, py]]), np.array([[vx, vy]])
    t = np.linspace(0.0, duration, SUBSTEPS + 1)
    d = np.hypot(px + vx * t, py + vy * t)
    h = duration / SUBSTEPS
    slack = math.hypot(vx, vy) * h / 2 + 1e-9  # the distance is |v|-Lipschitz in time: how far below a sample it can dip

    minimum = dynamics.min_distance_in_step(p, v, duration)[0]
    assert minimum <= d.min() + 1e-9
    assert d.min() - minimum <= slack

    contact = dynamics.first_contact_time(p, v, radius, duration)[0]
    inside = d <= radius
    if radius - d.min() > 1e-9:  # clearly inside at some sample (a hair inside is a tangent: either answer is right)
        # {t : distance <= radius} is one interval (the squared distance is convex): contact starts in (t[i-1], t[i]]
        i = int(np.argmax(inside))
        assert contact <= t[i] + 1e-6  # 1e-6 s: a tangent contact's time is ill-conditioned
        assert i == 0 or contact >= t[i - 1] - 1e-6
        if d[0] < radius - 1e-9:
            assert contact == 0.0  # already in contact at the step's start
        if i > 0:
            assert math.hypot(px + vx * contact, py + vy * contact) == pytest.approx(radius, rel=1e-6, abs=1e-6)
    elif math.isfinite(contact):
        assert d.min() - radius <= slack  # a graze between two sub-steps
    if abs(minimum - radius) > 1e-7:
        assert math.isfinite(contact) == (minimum < radius)  # the two functions tell the same story


@settings(max_examples=examples(150), **QUICK)
@given(
    size=st.floats(100.0, 2000.0),
    fx=st.floats(0.0, 1.0),
    fy=st.floats(0.0, 1.0),
    vx=velocity,
    vy=velocity,
    duration=st.floats(0.05, 2.0),
)
def test_exit_time_matches_1000_substep_reference(size, fx, fy, vx, vy, duration):
    start = np.array([fx * size, fy * size])
    v = np.array([vx, vy])
    t = np.linspace(0.0, duration, SUBSTEPS + 1)
    x, y = start[0] + vx * t, start[1] + vy * t
    outside = (x < 0) | (x > size) | (y < 0) | (y > size)
    exit_t = dynamics.exit_time(start, v, size, duration)
    outward_speed = 0.0  # [m/s] through the edge the flight leaves by
    if math.isfinite(exit_t):  # leaving means: on an edge at exit_t, moving outward through it
        x_e, y_e, tol = start[0] + vx * exit_t, start[1] + vy * exit_t, 1e-9 * size
        through = [abs(vx)] if (abs(x_e) <= tol and vx < 0) or (abs(x_e - size) <= tol and vx > 0) else []
        through += [abs(vy)] if (abs(y_e) <= tol and vy < 0) or (abs(y_e - size) <= tol and vy > 0) else []
        assert through, (x_e, y_e)
        outward_speed = max(through)
        if outward_speed * duration < 1e-9 * size:
            return  # sitting on an edge, drifting out by less than a float can show: a real exit no sample sees
    if outside.any():
        i = int(np.argmax(outside))  # the square is convex: one exit, in (t[i-1], t[i]]
        assert t[i - 1] - 1e-9 <= exit_t <= t[i] + 1e-9
    elif math.isfinite(exit_t):
        assert exit_t >= duration - duration / SUBSTEPS - 1e-9  # no sample outside: the exit is after the last-but-one


# ---- forecast-sector and edge geometry against a direct computation --------------------------------------------
def reference_forecast_sectors(forecast_rel, valid, heading, uav_velocity, lead_time, radius, n_sectors, edge=None):
    """The design's forecast sector state, written out: each valid target's forecast offset from the UAV's own
    constant-velocity extrapolation, binned by bearing in the current body frame, nearest per sector."""
    out = np.ones(n_sectors)
    worst_margin = math.inf
    for m in range(forecast_rel.shape[0]):
        if not valid[m]:
            continue
        ox = forecast_rel[m, 0] - uav_velocity[0] * lead_time
        oy = forecast_rel[m, 1] - uav_velocity[1] * lead_time
        distance = math.hypot(ox, oy) / radius
        worst_margin = min(worst_margin, abs(distance - 1.0))  # at the perception radius either side is right
        if distance >= 1.0:
            continue
        index, margin = reference_sector(ox, oy, heading, n_sectors)
        worst_margin = min(worst_margin, margin)
        out[index] = min(out[index], distance)
    if edge is not None:
        out = np.minimum(out, edge)
    return out, worst_margin


def reference_edge_distances(x, y, heading, size, radius, n_sectors):
    """Distance along each sector bisector to where it leaves the square [0, size]^2, / radius, clipped to 1.

    Written as ray-wall intersections: the ray leaves through a wall it meets within the wall's extent while
    heading outward (the wall's outward normal n has d . n > 0).
    """
    out = np.zeros(n_sectors)
    if not (0 <= x <= size and 0 <= y <= size):
        return out
    walls = (((0.0, 0.0), (-1.0, 0.0)), ((size, 0.0), (1.0, 0.0)), ((0.0, 0.0), (0.0, -1.0)), ((0.0, size), (0.0, 1.0)))
    for s in range(n_sectors):
        # the bisector as the package writes it: on an edge, a ray along it is one ulp from leaving or not
        angle = heading + (s + 0.5) * (TWO_PI / n_sectors)
        d = np.array([math.cos(angle), math.sin(angle)])
        hits = []
        for point, normal in walls:
            outward = d @ np.array(normal)
            if outward > 0.0:
                t = (np.array(point) - np.array([x, y])) @ np.array(normal) / outward
                hit = np.array([x, y]) + t * d
                if t >= 0 and np.all(hit >= -1e-6 * size) and np.all(hit <= size * (1 + 1e-6)):
                    hits.append(t)
        out[s] = min(min(hits) / radius, 1.0)
    return out


@FAST
@given(
    targets=st.lists(st.tuples(st.floats(-300.0, 300.0), st.floats(-300.0, 300.0), st.booleans()), min_size=1, max_size=16),
    heading=heading_any,
    vx=st.floats(-20.0, 20.0),
    vy=st.floats(-20.0, 20.0),
    lead_time=st.floats(0.0, 5.0),
    radius=st.floats(10.0, 200.0),
    n_sectors=n_sectors_any,
    with_edge=st.booleans(),
)
def test_forecast_sectors_match_direct_loop(targets, heading, vx, vy, lead_time, radius, n_sectors, with_edge):
    rel = np.array([t[:2] for t in targets], dtype=float).reshape(-1, 2)
    valid = np.array([t[2] for t in targets], dtype=bool)
    velocity = np.array([vx, vy])
    edge = np.linspace(0.2, 1.0, n_sectors)[::-1].copy() if with_edge else None
    expected, margin = reference_forecast_sectors(rel, valid, heading, velocity, lead_time, radius, n_sectors, edge)
    assume(margin > MARGIN)
    got = sensing.forecast_sector_distances(rel, valid, np.array(heading), velocity, lead_time, radius, n_sectors, edge)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
    # the environment's compiled hot path (offsets in tracking-radius units) computes the same thing
    scale = 150.0
    kernel, _ = sensing._forecast_state_kernel(
        np.ascontiguousarray(rel[valid] / scale), scale, velocity, lead_time, heading, radius, n_sectors,
        edge if edge is not None else np.ones(n_sectors),
    )  # fmt: skip
    np.testing.assert_allclose(kernel, expected, rtol=1e-9, atol=1e-9)


# ``_batched`` reshapes (0, 2) offsets to (-1, 0, 2), which NumPy cannot infer: no target at all crashes the public
# geometry functions (the env's own hot path calls the kernels directly and is not affected).
def test_sector_geometry_with_no_targets():
    empty = np.zeros((0, 2))
    assert np.all(sensing.sector_distances(empty, np.zeros(0, bool), np.array(0.3), 100.0) == 1.0)
    assert np.all(sensing.forecast_sector_distances(empty, np.zeros(0, bool), np.array(0.3), np.zeros(2), 3.0, 100.0) == 1.0)
    assert sensing.sector_index(empty, np.array(0.3)).shape == (0,)


@FAST
@given(
    size=st.floats(100.0, 5000.0),
    fx=st.floats(0.0, 1.0),
    fy=st.floats(0.0, 1.0),
    heading=heading_any,
    radius=st.floats(5.0, 500.0),
    n_sectors=n_sectors_any,
)
def test_edge_distances_match_direct_computation(size, fx, fy, heading, radius, n_sectors):
    x, y = fx * size, fy * size
    got = sensing.edge_distances(np.array([x, y]), np.array(heading), size, radius, n_sectors)
    expected = reference_edge_distances(x, y, heading, size, radius, n_sectors)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)


def reference_cv_final(tracks: np.ndarray, mask: np.ndarray, horizon: int) -> np.ndarray:
    """Constant velocity from the two newest observations of each track, extrapolated ``horizon`` steps past the newest slot."""
    T = tracks.shape[1]
    out = np.zeros((tracks.shape[0], 2))
    for k in range(tracks.shape[0]):
        seen = np.flatnonzero(mask[k] > 0.5)
        last = seen[-1]
        step = (tracks[k, last] - tracks[k, seen[-2]]) / (last - seen[-2]) if seen.size > 1 else np.zeros(2)
        out[k] = tracks[k, last] + step * (T - 1 - last + horizon)
    return out


@ENV_RUNS
@given(
    seed=st.integers(0, 2**31 - 1),
    actions=st.lists(st.integers(0, 8), min_size=1, max_size=40),
    density=st.sampled_from([40.0, 120.0, 300.0]),
)
def test_env_sector_states_match_direct_computation(seed, actions, density):
    env = UAMEnv(density=density)
    cfg = env.config
    env.reset(seed=seed)
    for action in actions:
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    uav = env.uav
    # current sectors: every target from the true positions, nearer of it and the edge
    rel = env.swarm.position - uav.position
    sectors, margin = reference_forecast_sectors(
        rel, np.ones(len(rel), bool), uav.heading, np.zeros(2), 0.0, cfg.perception_radius, cfg.n_sectors, obs["edge"]
    )
    assume(margin > MARGIN)
    np.testing.assert_allclose(obs["sectors"], sectors, atol=1e-6)
    lead = cfg.dt * cfg.forecast_horizon
    edge_future = reference_edge_distances(
        *(uav.position + uav.velocity * lead), uav.heading, cfg.airspace_size_m, cfg.perception_radius, cfg.n_sectors
    )
    np.testing.assert_allclose(obs["forecast_edge"], edge_future, atol=1e-6)
    # forecast sectors: constant-velocity forecasts of the observed tracks, against the UAV's own extrapolation
    tracked = obs["track_mask"].any(axis=1)
    final = reference_cv_final(obs["tracks"][tracked].astype(float), obs["track_mask"][tracked], cfg.forecast_horizon)
    expected, margin = reference_forecast_sectors(
        final * cfg.tracking_radius, np.ones(len(final), bool), uav.heading, uav.velocity, lead,
        cfg.perception_radius, cfg.n_sectors, edge_future,
    )  # fmt: skip
    assume(margin > MARGIN)
    np.testing.assert_allclose(env._last["forecast_sectors"], expected, atol=1e-6)


# ---- every invalid constructor value raises a ValueError naming the parameter -----------------------------------
negative = st.one_of(st.floats(max_value=-1e-9, allow_nan=False, allow_infinity=False), st.integers(max_value=-1))
non_finite = st.sampled_from([math.nan, math.inf, -math.inf, np.float64(math.nan), np.float32(math.inf)])
huge_float = st.floats(min_value=1e8, max_value=1e300)
wrong_type = st.one_of(
    st.booleans(),
    st.text(max_size=6),
    st.lists(st.floats(0, 1), max_size=2),
    st.builds(dict),
    st.complex_numbers(max_magnitude=10, allow_nan=False).filter(lambda z: z.imag != 0),
    st.just(object()),
)


def bad_values(annotation: typing.Any) -> st.SearchStrategy:
    """Out-of-range and wrong-typed values for a field of this type (a new type must be taught here)."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    optional = type(None) in args
    if optional:  # ``X | None``: None is valid, everything bad for X is still bad
        (annotation,) = [a for a in args if a is not type(None)]
        origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    none = st.nothing() if optional else st.none()
    if annotation is float:
        return st.one_of(negative, non_finite, huge_float, wrong_type, none)
    if annotation is int:
        non_integral = st.floats(allow_nan=False, allow_infinity=False).filter(lambda x: x != int(x))
        return st.one_of(
            negative, st.just(0), st.integers(min_value=10**8), non_integral, st.floats(0, 100), non_finite, wrong_type, none
        )
    if annotation is bool:
        return st.one_of(
            st.integers(0, 1), st.floats(allow_nan=True), st.text(max_size=6), none, st.lists(st.booleans(), max_size=1)
        )
    if origin is tuple:  # a probability vector
        probability = st.floats(0.0, 1.0)
        return st.one_of(
            st.lists(probability, max_size=6).filter(lambda p: len(p) != len(args)),
            st.tuples(*[probability] * len(args)).filter(lambda p: abs(sum(p) - 1.0) > 1e-5),
            st.tuples(negative, st.floats(0.0, 2.0), st.floats(0.0, 2.0)),
            st.tuples(non_finite, probability, probability),
            st.tuples(st.just(True), st.just(False), st.just(False)),
            st.text(max_size=6),
            none,
        )
    if annotation is RewardWeights:
        weight_names = [f.name for f in dataclasses.fields(RewardWeights)]
        bad_weight = st.one_of(negative, non_finite, wrong_type, st.none())
        return st.one_of(
            st.builds(lambda k, v: {k: v}, st.sampled_from(weight_names), bad_weight),
            st.builds(lambda v: {"heading_tolerance_deg": v}, st.floats(180.001, 1e6)),
            st.text(max_size=6),
            st.integers(),
            st.lists(st.floats(0, 1), max_size=3),
            none,
        )
    raise AssertionError(f"no invalid-value generator for field type {annotation!r}: teach bad_values() about it")


HINTS = typing.get_type_hints(AirspaceConfig)
FIELDS = [f.name for f in dataclasses.fields(AirspaceConfig)]


def test_every_field_has_an_invalid_value_generator():
    assert len(FIELDS) >= 20
    for name in FIELDS:
        bad_values(HINTS[name])  # raises for a field type nobody taught the test


@pytest.mark.parametrize("name", FIELDS)
@settings(
    max_examples=examples(20), **{**QUICK, "suppress_health_check": [HealthCheck.too_slow, HealthCheck.function_scoped_fixture]}
)
@given(data=st.data())
def test_invalid_constructor_value_raises_value_error_naming_it(name, data):
    bad = data.draw(bad_values(HINTS[name]), label=name)
    with pytest.raises(ValueError) as excinfo:
        UAMEnv(**{name: bad})
    assert name in str(excinfo.value), str(excinfo.value)


@FAST
@given(
    render_mode=st.one_of(st.text(max_size=8), st.integers(), st.booleans()).filter(lambda m: m not in ("human", "rgb_array")),
)
def test_invalid_render_mode_raises_value_error_naming_it(render_mode):
    with pytest.raises(ValueError, match="render_mode"):
        UAMEnv(render_mode=render_mode, density=0.0)


@settings(max_examples=examples(20), **QUICK)
@given(forecaster=st.one_of(st.integers(), st.floats(), st.booleans(), st.lists(st.integers(), max_size=2)))
def test_invalid_forecaster_raises_value_error_naming_it(forecaster):
    with pytest.raises(ValueError, match="forecaster"):
        UAMEnv(forecaster=forecaster, density=0.0)


@settings(max_examples=examples(20), **QUICK)
@given(name=st.from_regex(r"\A[a-z][a-z_]{2,12}\Z").filter(lambda n: n not in FIELDS and n not in ("render_mode", "forecaster")))
def test_unknown_parameter_raises_value_error_naming_it(name):
    with pytest.raises(ValueError, match=name):
        UAMEnv(**{name: 1.0})


def test_valid_values_are_accepted():
    """The generators above are not vacuous: the defaults and the edges of the ranges construct."""
    UAMEnv()
    UAMEnv(density=0.0, uav_min_speed=0.0, acceleration=0.0, yaw_rate_deg=360.0, n_sectors=1, time_limit_steps=1)
    UAMEnv(uav_max_speed=None, target_max_speed=None, intent_mix=[1.0, 0.0, 0.0], reward_weights={"crash": 0.0})
