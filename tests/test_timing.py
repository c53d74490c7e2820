"""Timing: spline path, time-optimal parameterization and the windowed retimer.

Checks against independent computations: analytic bang-bang and trapezoid durations, finite
differences, a dense 1 kHz re-check of the joint limits, IPOPT on the same discretized problem.
Tolerances: limits hold to 1e-9 (relative) at grid points; between grid points velocity and
acceleration may overshoot by O(Delta^2): DENSE_TOLERANCE, the README's "within 2 %", at the default
20 intervals per segment (measured worst cases 1.6 % velocity and 1.1 % acceleration over 200 random
paths of ``random_path``).
"""

from __future__ import annotations

import numpy as np
import pytest

from evoplan_cli.errors import InputError
from evoplan_cli.timing import JointPath, Retimer, path_grid, time_parameterize
from evoplan_cli.timing.actions import PAPER_ACTIONS

RATE = 1000.0  # Hz, the executor's sampling
EXACT = 1e-9
DENSE_TOLERANCE = 0.02  # README: the limits hold "within 2 %" between grid points on a 1 kHz re-check
ACTION_SCALES = PAPER_ACTIONS.scales


def random_path(seed: int, n_waypoints: int = 30) -> tuple[JointPath, np.ndarray, np.ndarray]:
    """A smooth random 6-axis path (a random walk through joint space) and random joint limits."""
    rng = np.random.default_rng(seed)
    waypoints = np.cumsum(rng.normal(scale=0.3, size=(n_waypoints, 6)), axis=0)
    return JointPath(waypoints), rng.uniform(1.0, 3.2, 6), rng.uniform(4.0, 12.0, 6)


def straight_line(distance: float, n_waypoints: int = 5, joint: int = 2) -> JointPath:
    """Collinear waypoints moving one joint by ``distance`` rad."""
    waypoints = np.zeros((n_waypoints, 6))
    waypoints[:, joint] = np.linspace(0.0, distance, n_waypoints)
    return JointPath(waypoints)


def dense_ratios(trajectory, velocity_limit, acceleration_limit) -> tuple[float, float]:
    """Peak |qd|/v and |qdd|/a over every joint on the 1 kHz ticks (end point included)."""
    times = np.append(np.arange(0.0, trajectory.duration, 1.0 / RATE), trajectory.duration)
    _, qd, qdd = trajectory.sample(times)
    return float(np.max(np.abs(qd) / velocity_limit)), float(np.max(np.abs(qdd) / acceleration_limit))


def grid_acceleration_ratio(trajectory, acceleration_limit, scale=1.0) -> float:
    """Peak |qdd| / (scale a) at both end points of every grid interval, with that interval's u."""
    _, dq, d2q = trajectory.path.evaluate(trajectory.s_grid)
    u, x = trajectory.u_grid[:, None], trajectory.x_grid[:, None]
    limit = np.broadcast_to(np.asarray(scale, dtype=float), u.shape[:1])[:, None] * acceleration_limit
    start = np.abs(dq[:-1] * u + d2q[:-1] * x[:-1]) / limit
    end = np.abs(dq[1:] * u + d2q[1:] * x[1:]) / limit
    return float(max(start.max(), end.max()))


# --- the path ----------------------------------------------------------------------------------


def test_path_interpolates_waypoints_with_c2_continuity_and_natural_ends():
    path, _, _ = random_path(0)
    q, dq, d2q = path.evaluate(path.knots)
    np.testing.assert_allclose(q, path.waypoints, atol=1e-12)
    np.testing.assert_allclose(d2q[[0, -1]], 0.0, atol=1e-12)
    eps = 1e-7  # left limits at the interior knots: the neighbouring cubic, evaluated just before the knot
    q_left, dq_left, d2q_left = path.evaluate(path.knots[1:-1] - eps)
    np.testing.assert_allclose(q_left + eps * dq_left, q[1:-1], atol=1e-11)
    np.testing.assert_allclose(dq_left + eps * d2q_left, dq[1:-1], atol=1e-9)
    np.testing.assert_allclose(d2q_left, d2q[1:-1], atol=1e-5)
    np.testing.assert_allclose(path.knots[1:], np.cumsum(np.linalg.norm(np.diff(path.waypoints, axis=0), axis=1)))


def test_path_derivatives_match_finite_differences():
    path, _, _ = random_path(1)
    s = np.linspace(0.0, path.length, 997)[1:-1]
    h = 1e-5
    q_plus, dq_plus, _ = path.evaluate(s + h)
    q_minus, dq_minus, _ = path.evaluate(s - h)
    _, dq, d2q = path.evaluate(s)
    np.testing.assert_allclose((q_plus - q_minus) / (2 * h), dq, atol=1e-7)
    np.testing.assert_allclose((dq_plus - dq_minus) / (2 * h), d2q, atol=1e-5)


def test_collinear_waypoints_give_the_straight_line_at_unit_speed():
    path = straight_line(2.0)
    s = np.linspace(0.0, 2.0, 101)
    q, dq, d2q = path.evaluate(s)
    np.testing.assert_allclose(q[:, 2], s, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(dq, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(d2q, 0.0, atol=1e-12)


BAD_WAYPOINTS = [np.zeros((1, 6)), np.array([[0.0, 1.0], [0.0, 1.0], [1.0, 1.0]]), np.full((3, 2), np.nan)]


@pytest.mark.parametrize("waypoints", BAD_WAYPOINTS)
def test_bad_waypoints_are_rejected_by_name(waypoints):
    with pytest.raises(InputError, match="waypoints"):
        JointPath(waypoints)


# --- time parameterization: analytic cases ------------------------------------------------------


def test_bang_bang_duration_and_peak_velocity():
    """Distance D, no velocity limit: T = 2 sqrt(D / a), peak sdot = sqrt(a D) at D / 2."""
    path, a = straight_line(2.0), 1.5
    trajectory = time_parameterize(path, np.full(6, 100.0), np.full(6, a))
    assert trajectory.duration == pytest.approx(2.0 * np.sqrt(2.0 / a), rel=1e-12)
    assert trajectory.sdot_grid.max() == pytest.approx(np.sqrt(a * 2.0), rel=1e-12)
    _, qd, qdd = trajectory.sample([0.25 * trajectory.duration, 0.75 * trajectory.duration])
    np.testing.assert_allclose(qdd[:, 2], [a, -a], rtol=1e-12)
    np.testing.assert_allclose(qd[:, 2], [0.25 * trajectory.duration * a] * 2, rtol=1e-9)


def test_trapezoid_duration_with_velocity_scaling():
    """D > v^2 / a: T = D / v + v / a; velocity_scaling 0.5 of 2 rad/s is a 1 rad/s limit."""
    path, v, a = straight_line(2.0), 1.0, 1.0
    trajectory = time_parameterize(path, np.full(6, 2.0 * v), np.full(6, a), velocity_scaling=0.5)
    assert trajectory.duration == pytest.approx(2.0 / v + v / a, rel=1e-12)
    _, qd, _ = trajectory.sample([trajectory.duration / 2])
    assert qd[0, 2] == pytest.approx(v, rel=1e-12)


def test_acceleration_scaling_quarter_doubles_a_bang_bang_duration():
    path = straight_line(2.0)
    fast = time_parameterize(path, np.full(6, 100.0), np.full(6, 2.0))
    slow = time_parameterize(path, np.full(6, 100.0), np.full(6, 2.0), acceleration_scaling=0.25)
    assert slow.duration == pytest.approx(2.0 * fast.duration, rel=1e-12)


def test_per_interval_acceleration_scaling_matches_the_scalar():
    path, v, a = random_path(2)
    n = path_grid(path).n_intervals
    scalar = time_parameterize(path, v, a, acceleration_scaling=0.6)
    array = time_parameterize(path, v, a, acceleration_scaling=np.full(n, 0.6))
    np.testing.assert_array_equal(scalar.x_grid, array.x_grid)
    with pytest.raises(InputError, match="acceleration_scaling"):
        time_parameterize(path, v, a, acceleration_scaling=np.full(n - 1, 0.6))
    with pytest.raises(InputError, match="velocity_scaling"):
        time_parameterize(path, v, a, velocity_scaling=1.5)
    with pytest.raises(InputError, match="acceleration_limit"):
        time_parameterize(path, v, -a)


# --- time parameterization: random paths ------------------------------------------------------


@pytest.mark.parametrize("seed", range(4))
def test_limits_hold_on_grid_and_on_a_dense_1khz_recheck(seed):
    path, v, a = random_path(seed, n_waypoints=20 + 10 * seed)
    trajectory = time_parameterize(path, v, a)
    assert grid_acceleration_ratio(trajectory, a) <= 1.0 + EXACT
    _, dq, _ = path.evaluate(trajectory.s_grid)
    assert np.max(np.abs(dq) * trajectory.sdot_grid[:, None] / v) <= 1.0 + EXACT
    velocity, acceleration = dense_ratios(trajectory, v, a)
    assert velocity <= 1.0 + DENSE_TOLERANCE
    assert acceleration <= 1.0 + DENSE_TOLERANCE
    assert velocity > 0.5 and acceleration > 0.99  # time-optimal: the limits are reached
    assert trajectory.x_grid[0] == 0.0 and trajectory.x_grid[-1] == 0.0


def test_sampling_is_consistent_with_finite_differences():
    path, v, a = random_path(5)
    trajectory = time_parameterize(path, v, a)
    dt = np.diff(trajectory.t_grid)
    middle = trajectory.t_grid[:-1] + 0.5 * dt  # away from the steps of u at the grid times
    h = 1e-3 * dt.min()
    q_plus, qd_plus, _ = trajectory.sample(middle + h)
    q_minus, qd_minus, _ = trajectory.sample(middle - h)
    _, qd, qdd = trajectory.sample(middle)
    np.testing.assert_allclose((q_plus - q_minus) / (2 * h), qd, atol=1e-6)
    np.testing.assert_allclose((qd_plus - qd_minus) / (2 * h), qdd, atol=1e-4)
    _, qd_before, _ = trajectory.sample(trajectory.t_grid[1:-1] - 1e-9)  # qd continuous at the grid times
    _, qd_at, _ = trajectory.sample(trajectory.t_grid[1:-1])
    np.testing.assert_allclose(qd_before, qd_at, atol=1e-7)


def test_waypoints_are_the_samples_at_the_knot_times():
    path, v, a = random_path(6)
    trajectory = time_parameterize(path, v, a)
    t, q, qd, qdd = trajectory.waypoints()
    assert t.shape == (len(path.knots),) and np.all(np.diff(t) > 0) and t[-1] == trajectory.duration
    np.testing.assert_array_equal(q, path.waypoints)
    np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-12)
    q_s, qd_s, qdd_s = trajectory.sample(t)
    np.testing.assert_allclose(q_s, q, atol=1e-9)
    np.testing.assert_allclose(qd_s, qd, atol=1e-9)
    np.testing.assert_allclose(qdd_s, qdd, atol=1e-6)


def test_duration_is_within_one_percent_of_ipopt_on_the_same_grid():
    """The greedy forward pass against the optimum of the same discretized problem: minimise
    sum 2 Delta / (sdot_i + sdot_{i+1}) with the velocity limit at the grid points and the
    acceleration of each interval at both its end points (CasADi/IPOPT)."""
    casadi = pytest.importorskip("casadi")
    path, v, a = random_path(7, n_waypoints=10)
    trajectory = time_parameterize(path, v, a)
    grid = path_grid(path)
    n, delta = grid.n_intervals, grid.delta
    x = casadi.MX.sym("x", n + 1)
    u = (x[1:] - x[:-1]) / (2.0 * delta)
    acceleration = [
        casadi.repmat(u, 1, 6) * grid.dq_ds[ends] + casadi.repmat(x_ends, 1, 6) * grid.d2q_ds2[ends]
        for ends, x_ends in ((slice(0, n), x[:-1]), (slice(1, n + 1), x[1:]))
    ]
    ratio = casadi.vertcat(*(casadi.vec(acc / np.tile(a, (n, 1))) for acc in acceleration))
    time = casadi.sum1(2.0 * delta / (casadi.sqrt(x[:-1] + 1e-12) + casadi.sqrt(x[1:] + 1e-12)))
    upper = np.min((v / np.abs(grid.dq_ds)) ** 2, axis=1)
    upper[[0, -1]] = 0.0
    solver = casadi.nlpsol("topp", "ipopt", {"x": x, "f": time, "g": ratio}, {"ipopt.print_level": 0, "print_time": 0})
    optimum = solver(x0=0.9 * trajectory.x_grid, lbx=0.0, ubx=upper, lbg=-1.0, ubg=1.0)
    optimal_duration = float(optimum["f"])
    assert optimal_duration <= trajectory.duration * (1.0 + 1e-6)
    assert trajectory.duration <= 1.01 * optimal_duration


# --- the retimer --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def retimed():
    path, v, a = random_path(8, n_waypoints=40)
    return Retimer(path, v, a), v, a


def test_full_scale_reproduces_the_original_exactly(retimed):
    retimer, v, a = retimed
    original = time_parameterize(retimer.path, v, a)
    np.testing.assert_array_equal(retimer.original.x_grid, original.x_grid)
    np.testing.assert_allclose(retimer.run(np.ones(retimer.n_segments)).x_grid, original.x_grid, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("scale", [0.5, 0.75])
def test_uniform_scale_equals_acceleration_scaling(retimed, scale):
    retimer, v, a = retimed
    uniform = time_parameterize(retimer.path, v, a, acceleration_scaling=scale)
    retimed_uniform = retimer.run(np.full(retimer.n_segments, scale))
    np.testing.assert_allclose(retimed_uniform.x_grid, uniform.x_grid, rtol=1e-12, atol=1e-12)
    assert grid_acceleration_ratio(retimed_uniform, a, scale) <= 1.0 + EXACT


@pytest.mark.parametrize("seed", range(3))
def test_random_reductions_are_slower_feasible_and_stop_at_the_end(retimed, seed):
    retimer, v, a = retimed
    scales = np.random.default_rng(seed).choice(ACTION_SCALES, retimer.n_segments)
    trajectory = retimer.run(scales)
    assert trajectory.duration >= retimer.original.duration
    assert trajectory.x_grid[-1] == 0.0
    assert np.all(trajectory.x_grid <= retimer.controllable(1.0) * (1.0 + EXACT))
    assert grid_acceleration_ratio(trajectory, a) <= 1.0 + EXACT
    velocity, acceleration = dense_ratios(trajectory, v, a)
    assert velocity <= 1.0 + DENSE_TOLERANCE and acceleration <= 1.0 + DENSE_TOLERANCE
    times = np.arange(0.0, trajectory.duration, 1.0 / RATE)  # velocity continuous: steps bounded by qdd dt
    _, qd, _ = trajectory.sample(times)
    assert np.max(np.abs(np.diff(qd, axis=0)) / a) <= (1.0 + DENSE_TOLERANCE) / RATE


def test_streamed_segments_honour_their_scale_and_chain_into_run(retimed):
    retimer, _, a = retimed
    scales = np.random.default_rng(3).choice(ACTION_SCALES, retimer.n_segments)
    whole = retimer.run(scales)
    sdot, t_knot = 0.0, 0.0
    for k, scale in enumerate(scales):
        segment = retimer.segment(k, sdot, scale)
        start = retimer.grid.knot_index[k]
        expected = whole.x_grid[start : start + len(segment.x_grid)]
        np.testing.assert_allclose(segment.x_grid, expected, rtol=1e-12, atol=1e-12)
        assert grid_acceleration_ratio(segment, a, segment.applied_scale) <= 1.0 + EXACT
        assert np.all(segment.applied_scale >= scale) and np.all(segment.applied_scale <= 1.0)
        tau = np.linspace(0.0, segment.duration, 8)[1:-1]  # qdd steps at the knots: compare inside
        for mine, theirs in zip(segment.sample(tau), whole.sample(t_knot + tau)):
            np.testing.assert_allclose(mine, theirs, atol=1e-8)
        sdot, t_knot = segment.sdot_end, t_knot + segment.duration
    assert t_knot == pytest.approx(whole.duration, rel=1e-12)


def test_too_fast_for_the_reduced_scale_falls_back_and_recovers(retimed):
    """Full speed up to a knot above the half-scale controllable curve, then scale 0.5."""
    retimer, _, a = retimed
    knots = retimer.grid.knot_index
    original_x = retimer.original.x_grid[knots]
    too_fast = np.flatnonzero(original_x[:-1] > 1.05 * retimer.controllable(0.5)[knots[:-1]])
    assert len(too_fast) > 0
    k = int(too_fast[len(too_fast) // 2])
    segment = retimer.segment(k, np.sqrt(original_x[k]), 0.5)
    assert segment.fallback and segment.applied_scale.max() > 0.5
    assert grid_acceleration_ratio(segment, a, segment.applied_scale) <= 1.0 + EXACT
    scales = np.where(np.arange(retimer.n_segments) < k, 1.0, 0.5)
    trajectory = retimer.run(scales)
    assert trajectory.x_grid[-1] == 0.0 and grid_acceleration_ratio(trajectory, a) <= 1.0 + EXACT
    back = np.flatnonzero(trajectory.x_grid <= retimer.controllable(0.5) * (1.0 + EXACT))
    assert back[back > knots[k]].size > 0  # it returns under the half-scale curve and stays there
    first = back[back > knots[k]][0]
    assert np.all(trajectory.x_grid[first:] <= retimer.controllable(0.5)[first:] * (1.0 + EXACT))


def test_segment_rejects_bad_requests(retimed):
    retimer, _, _ = retimed
    x_max = retimer.controllable(1.0)[retimer.grid.knot_index[3]]
    with pytest.raises(ValueError, match="controllable"):
        retimer.segment(3, 1.01 * np.sqrt(x_max), 1.0)
    with pytest.raises(ValueError, match="segment"):
        retimer.segment(retimer.n_segments, 0.0, 1.0)
    with pytest.raises(ValueError, match="scale"):
        retimer.segment(0, 0.0, 0.0)
    with pytest.raises(ValueError, match="scales"):
        retimer.run(np.ones(3))


def test_the_paper_action_space() -> None:
    """DESIGN.md: action k reduces the acceleration by 10 k %, scale 1.0 ... 0.5."""
    actions = PAPER_ACTIONS
    assert len(actions) == 6 and actions.scales.tolist() == [1.0, 0.9, 0.8, 0.7, 0.6, 0.5]
    assert [actions.label(k) for k in (0, 1, 5)] == ["0 %", "−10 %", "−50 %"]
    assert [actions.percent(k) for k in range(6)] == [100, 90, 80, 70, 60, 50]
    np.testing.assert_array_equal(actions.index(actions.scales[[3, 0, 5, 5]]), [3, 0, 5, 5])
    with pytest.raises(ValueError, match="action scales"):
        type(actions)(np.array([1.0, 1.5]))
