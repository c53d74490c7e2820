"""`oracle-compliant` against independent computations: the closed-form response of one spring-damper
mode, the FMU's executed force on the same timing, the FMU run of its own optimum, and known feasible
timings; `jerk-limited` re-checked on a fine grid by finite differences."""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from evoplan_run import evoplan

from evoplan_cli.baselines.compliant_oracle import (
    COMPLIANT_MARGIN,
    CompliantPath,
    CupModel,
    Modes,
    compliant_oracle_trajectory,
    cup_response,
    mode_transition,
)
from evoplan_cli.baselines.jerk_limited import JerkTrajectory, jerk_limited_trajectory, jerk_slowdown
from evoplan_cli.baselines.oracle import oracle_trajectory
from evoplan_cli.cell import Cell
from evoplan_cli.errors import InputError
from evoplan_cli.fmu import build_fmu
from evoplan_cli.plant import Payload
from evoplan_cli.recipe import PlantSection, load_recipe
from evoplan_cli.simulation.executor import FixedTiming, execute
from evoplan_cli.suite.frozen import read_suite
from evoplan_cli.timing.parameterize import Trajectory, path_grid
from evoplan_cli.timing.transfer import Transfer

LIMIT_N = 15.0


@pytest.fixture(scope="module")
def cell(tiny_recipe: Path) -> Cell:
    """The tiny recipe's 4-point meander (60 grid intervals) on the UR5, at the paper's meander limits."""
    return Cell.from_recipe(load_recipe(tiny_recipe))


@pytest.fixture(scope="module")
def fmu_section(tmp_path_factory: pytest.TempPathFactory) -> PlantSection:
    target = build_fmu("fmus/suction_gripper", tmp_path_factory.mktemp("fmu") / "suction_gripper.fmu")
    return PlantSection(kind="fmu", fmu=target, parameters={"force_noise_std": 0.0})


def _step(omega: float, zeta: float, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return tuple(np.array(v) for v in mode_transition(ca.DM(h), ca.DM(omega), ca.DM(zeta), zeta < 1.0))


@pytest.mark.parametrize("damping", [100.0, 2.0e3])  # under- and overdamped at 2.5 kg on 4e4 N/m
def test_one_mode_driven_by_a_base_acceleration_ramp_matches_the_closed_form(damping: float) -> None:
    """m z'' + c z' + k z = -m a(t), a = r t from rest: z = z_p + homogeneous part, z_p = -(m r / k)(t - c / k).
    The cup force k z + c z' of the discretized mode, in uneven steps, equals the closed form."""
    m, k, r = 2.5, 4.0e4, 120.0  # base acceleration ramps at 120 m/s^3
    omega, zeta = math.sqrt(k / m), damping / (2.0 * math.sqrt(k * m))
    roots = np.roots([m, damping, k]).astype(complex)
    z0, v0 = m * r / k * (-damping / k), m * r / k  # the homogeneous part cancels z_p(0), z_p'(0)
    coeff = np.linalg.solve(np.array([[1, 1], roots]), np.array([z0, v0]))

    def exact(t: np.ndarray) -> np.ndarray:
        z = -(m * r / k) * (t - damping / k) + (coeff[None, :] * np.exp(np.outer(t, roots))).sum(axis=1).real
        v = -(m * r / k) + (coeff[None, :] * roots * np.exp(np.outer(t, roots))).sum(axis=1).real
        return k * z + damping * v

    times = np.cumsum(np.r_[0.0, np.random.default_rng(0).uniform(0.0005, 0.02, 40)])
    y, force = np.zeros((2, 1)), [0.0]
    for a, b in zip(times[:-1], times[1:]):
        phi, g_a, g_b = _step(omega, zeta, b - a)
        y = phi @ y + g_a * (-m * r * a) + g_b * (-m * r * b)
        force.append(y[0, 0] + 2.0 * zeta * y[1, 0])
    assert np.abs(np.array(force) - exact(times)).max() < 1e-9 * np.abs(exact(times)).max()


def test_planned_force_matches_the_fmu_on_the_same_timing(cell: Cell, fmu_section: PlantSection) -> None:
    """The model the problem is built on, simulated along the joint-limited timing, against the FMU's strut
    force executed at 1 kHz: the peaks agree to 1 %, every point to the hold bound plus one tick of the force's
    slope (the FMU's inputs are held over each tick) and 0.05 N."""
    payload, meander = Payload(2.0), cell.meander
    timing = meander.original()
    path = CompliantPath.of(cell.plant, meander, payload)
    modes = Modes.of(cell.cup_model(fmu_section), payload.mass_kg)
    planned = cup_response(path, modes, timing.x_grid, path.steps_for(timing.x_grid), cell.settings.dt)
    episode = execute(FixedTiming(timing), cell.strut_plant(fmu_section), payload, meander.q_start, cell.settings)
    assert not episode.dropped
    executed = np.stack([np.interp(planned.t, episode.t, episode.readings.force[:, a]) for a in range(2)], axis=1)
    assert np.abs(planned.shear).max() == pytest.approx(episode.peak_shear.max(), rel=0.01)
    rate = np.abs(np.diff(episode.readings.force[:, :2], axis=0)) / cell.settings.dt  # N/s per tick
    rate = np.maximum(np.vstack([rate[:1], rate]), np.vstack([rate, rate[-1:]]))  # either side of each tick
    slope = np.stack([np.interp(planned.t, episode.t, rate[:, a]) for a in range(2)], axis=1)
    assert np.all(np.abs(planned.shear - executed) <= planned.hold_bound + slope * cell.settings.dt + 0.05)


@pytest.fixture(scope="module")
def heavy(cell: Cell, fmu_section: PlantSection) -> tuple[Trajectory, dict]:
    return compliant_oracle_trajectory(
        cell.plant, cell.meander, Payload(4.5), cell.cup_model(fmu_section), LIMIT_N, cell.settings.dt
    )


def test_its_optimum_keeps_the_object_on_the_fmu_where_the_rigid_oracle_loses_it(
    cell: Cell, fmu_section: PlantSection, heavy: tuple[Trajectory, dict]
) -> None:
    trajectory, found = heavy
    payload, meander, fmu = Payload(4.5), cell.meander, cell.strut_plant(fmu_section)
    episode = execute(FixedTiming(trajectory), fmu, payload, meander.q_start, cell.settings)
    assert episode.violations == 0 and not episode.dropped
    assert found["planned_peak_with_hold_n"] <= (1.0 - COMPLIANT_MARGIN) * LIMIT_N + 1e-6
    assert episode.peak_shear.max() <= found["planned_peak_with_hold_n"] + 0.3  # the model's own error
    rigid, _ = oracle_trajectory(cell.plant, meander, cell.plant.payload_body(payload), LIMIT_N)
    on_fmu = execute(FixedTiming(rigid), fmu, payload, meander.q_start, cell.settings)
    assert on_fmu.violations > 0  # the rigid limit rings the cup over 15 N
    assert meander.original().duration <= rigid.duration <= trajectory.duration


def test_its_optimum_is_no_slower_than_the_fastest_uniform_override_the_model_allows(
    cell: Cell, fmu_section: PlantSection, heavy: tuple[Trajectory, dict]
) -> None:
    """Bisection of the acceleration override c on the same model and bounds (a feasible point of the
    problem): the optimum is at least as fast."""
    cup, payload, meander = cell.cup_model(fmu_section), Payload(4.5), cell.meander
    path, modes = CompliantPath.of(cell.plant, meander, payload), Modes.of(cup, payload.mass_kg)
    steps = path.steps_for(meander.original().x_grid)

    def feasible(c: float) -> bool:
        response = cup_response(path, modes, meander.scaled(c).x_grid, steps, cell.settings.dt)
        pull = response.cup_force[:, 2]
        seal = np.linalg.norm(response.cup_force[:, :2], axis=1) <= cup.friction_coefficient * (
            cup.suction_force - pull
        )
        return response.peak_with_hold() <= (1.0 - COMPLIANT_MARGIN) * LIMIT_N and bool(seal.all())

    low, high = 0.05, 1.0
    assert feasible(low) and not feasible(high)
    for _ in range(10):
        low, high = ((low + high) / 2, high) if feasible((low + high) / 2) else (low, (low + high) / 2)
    assert heavy[0].duration <= meander.scaled(low).duration


def assert_within_jerk_and_joint_limits(trajectory: JerkTrajectory, transfer: Transfer, jerk: float) -> None:
    """Re-check a jerk-limited timing at 10 kHz by finite differences: consistent samples, joint jerk,
    acceleration and velocity within their limits (the grid-point rows' small overshoot allowed)."""
    dt = 1e-4
    q, qd, qdd = trajectory.sample(np.arange(0.0, trajectory.duration, dt))
    assert np.abs(np.diff(q, axis=0) / dt - 0.5 * (qd[1:] + qd[:-1])).max() < 1e-5  # the samples are consistent
    assert np.abs(np.diff(qd, axis=0) / dt - 0.5 * (qdd[1:] + qdd[:-1])).max() < 1e-2
    assert np.abs(np.diff(qdd, axis=0) / dt).max() <= 1.01 * jerk  # no jumps of qdd anywhere
    assert (np.abs(qdd) / transfer.acceleration_limit).max() <= 1.03  # the grid-point rows' overshoot
    assert (np.abs(qd) / transfer.velocity_limit).max() <= 1.01
    assert np.allclose(qd[[0, -1]], 0.0, atol=1e-6) and np.allclose(qdd[0], 0.0, atol=1e-6)
    assert trajectory.duration > transfer.original().duration


def test_jerk_limited_holds_its_jerk_and_joint_limits_on_a_fine_grid(cell: Cell) -> None:
    trajectory, found = jerk_limited_trajectory(cell.meander, np.full(cell.plant.nq, 100.0))
    assert found["jerk_warm_starts"] == 1
    assert_within_jerk_and_joint_limits(trajectory, cell.meander, 100.0)


def test_the_published_suite_transfer_ipopt_failed_on_is_timed_from_the_slowed_start() -> None:
    """Transfer 118 of the published suite: IPOPT does not converge from the original's timing
    (Maximum_Iterations_Exceeded, which once stopped `suite score`); the slowed start times it."""
    transfer = read_suite(Path("benchmarks/suites/ur5-1000x10")).transfers[118]
    trajectory, found = jerk_limited_trajectory(transfer, np.full(transfer.path.nq, transfer.jerk_limit))
    assert found["jerk_warm_starts"] == 2
    assert_within_jerk_and_joint_limits(trajectory, transfer, transfer.jerk_limit)


def test_the_fallback_start_is_the_timing_slowed_uniformly_into_the_jerk_bound(cell: Cell) -> None:
    """The second warm start: slowing a jerk-continuous timing by k (v / k, a / k^2, tau k) stretches its
    samples by k and divides its joint jerk, measured by finite differences, by k^3; the k `jerk_slowdown`
    picks brings it 10 % inside a bound it exceeded."""
    meander = cell.meander
    fast, _ = jerk_limited_trajectory(meander, np.full(cell.plant.nq, 400.0))
    grid = path_grid(meander.path, meander.grid_per_segment)
    dddq = meander.path.third_derivative(0.5 * (grid.s[:-1] + grid.s[1:]))
    bound = np.full(cell.plant.nq, 100.0)
    k = jerk_slowdown(grid.dq_ds, grid.d2q_ds2, dddq, fast.sdot, fast.sddot, fast.tau, bound)
    slow = JerkTrajectory(meander.path, grid.s, fast.sdot / k, fast.sddot / k**2, fast.tau * k)
    dt = 1e-4

    def jerk(trajectory: JerkTrajectory, times: np.ndarray) -> np.ndarray:
        return np.diff(trajectory.sample(times)[2], axis=0) / dt

    times = np.arange(0.0, fast.duration, dt)
    assert k > 1.0 and slow.duration == pytest.approx(k * fast.duration)
    assert np.allclose(slow.sample(k * times)[0], fast.sample(times)[0], atol=1e-9)
    assert np.abs(jerk(slow, np.arange(0.0, slow.duration, dt))).max() <= 1.02 * 100.0 / 1.1**3
    assert np.abs(jerk(fast, times)).max() > 100.0


@pytest.mark.parametrize("value", ["0", "-5", "nan", "inf"])
def test_a_bad_jerk_limit_exits_2_naming_the_key(tmp_path: Path, value: str) -> None:
    proc = evoplan(
        "simulate",
        "recipes/quickstart.yaml",
        "--method",
        "jerk-limited",
        "--set",
        f"timing.jerk_limit_rad_s3={value}",
        "--out",
        str(tmp_path / "x"),
    )
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "timing.jerk_limit_rad_s3" in lines[0], proc.stderr


def test_a_cup_model_needs_the_cup_parameters() -> None:
    with pytest.raises(InputError, match="damping_lateral"):
        CupModel.from_parameters({"stiffness_lateral": 1.0}, "plant.fmu")
