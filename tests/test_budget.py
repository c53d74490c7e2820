"""The shear-budget method: its retimer against IPOPT and the joint-limited timing, a 1 kHz re-check of
its budgets, a controller built from observations only, and its randomization keys and draws."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from evoplan_cli.baselines.oracle import oracle_trajectory
from evoplan_cli.cell import Cell
from evoplan_cli.fmu import build_fmu
from evoplan_cli.learning.agent import QNetwork
from evoplan_cli.learning.budget import PLAN_BLOCKS, Shaping, ShearBudgetPlan, plan_names
from evoplan_cli.learning.compliance import MAX_RESIDUAL_RATIO, is_stiff, residual_ratio
from evoplan_cli.learning.env import EpisodeSampler, PlantDraw
from evoplan_cli.learning.policy import GreedyController, QDecider
from evoplan_cli.learning.train import draw_columns
from evoplan_cli.plant import Payload, strut_wrench
from evoplan_cli.recipe import PlantSection, load_recipe
from evoplan_cli.simulation.executor import Execution, execute
from evoplan_cli.simulation.observation import ObservationBuilder
from evoplan_cli.simulation.plant_interface import PinocchioStrutPlant
from evoplan_cli.simulation.sensors import LowPass
from evoplan_cli.timing.actions import ActionSpace
from evoplan_cli.timing.budget import BudgetRetimer, ShapedBudget
from evoplan_cli.timing.parameterize import path_grid
from evoplan_cli.timing.shaping import Shaper, TimeLaw, range_shaper, shaped_law, zv_shaper
from evoplan_cli.timing.shear import ShearConstraint, ShearProfile
from tests.evoplan_run import evoplan_main

LIMIT = 15.0


@pytest.fixture(scope="module")
def cell() -> Cell:
    return Cell.from_recipe(load_recipe("recipes/robust-quick.yaml"))


@pytest.fixture(scope="module")
def fmu_section(tmp_path_factory: pytest.TempPathFactory) -> PlantSection:
    target = build_fmu("fmus/suction_gripper", tmp_path_factory.mktemp("fmu") / "suction_gripper.fmu")
    return PlantSection(kind="fmu", fmu=target)


def _retimer(cell: Cell, mass: float, limit: float = LIMIT) -> tuple[BudgetRetimer, ShearConstraint]:
    tr = cell.meander
    shear = ShearConstraint.on_grid(
        cell.plant, path_grid(tr.path, tr.grid_per_segment), cell.plant.payload_body(Payload(mass))
    )
    return BudgetRetimer(tr, shear, limit), shear


def _dense_shear(cell: Cell, trajectory, mass: float) -> tuple[np.ndarray, np.ndarray]:
    """Times (1 kHz) and max(|F_x|, |F_y|) of the rigid strut wrench there, recomputed with Pinocchio."""
    t = np.arange(0.0, trajectory.duration, 1e-3)
    q, qd, qdd = trajectory.sample(t)
    cell.plant.set_payload(mass)
    try:
        force = strut_wrench(cell.plant, q, qd, qdd).force
    finally:
        cell.plant.set_payload(0.0)
    return t, np.abs(force[:, :2]).max(axis=1)


def test_a_full_budget_is_the_ipopt_oracle_and_no_budget_the_joint_limited_timing(cell: Cell) -> None:
    retimer, shear = _retimer(cell, 4.89)
    full = retimer.run(np.ones(retimer.n_segments))
    oracle, _ = oracle_trajectory(cell.plant, cell.meander, cell.plant.payload_body(Payload(4.89)), LIMIT)
    assert full.duration == pytest.approx(oracle.duration, rel=2e-3)  # reachability vs IPOPT, same grid and margin
    assert shear.profile(full).max() <= 0.99 * LIMIT + 1e-9
    free, _ = _retimer(cell, 4.89, limit=1e6)
    np.testing.assert_allclose(free.run(np.ones(free.n_segments)).x_grid, cell.meander.original().x_grid, atol=1e-9)


def test_mixed_budgets_hold_on_a_1khz_recheck_and_stop_at_the_end(cell: Cell) -> None:
    mass = 4.0
    retimer, _ = _retimer(cell, mass)
    fractions = np.array([1.0, 0.55, 0.9, 0.6, 1.0, 0.7, 0.55, 1.0, 0.8])
    sdot, start = 0.0, 0.0
    for k, f in enumerate(fractions):
        segment = retimer.segment(k, sdot, f)
        t, peak = _dense_shear(cell, segment, mass)
        assert peak.max() <= 1.02 * LIMIT  # the full budget (1 % margin) holds between grid points within 2 %
        if not segment.fallback:  # no braking after a larger budget: this segment's own budget holds
            assert peak.max() <= 1.02 * f * LIMIT, (k, f, peak.max())
        sdot, start = segment.sdot_end, start + segment.duration
    assert sdot == 0.0
    assert sum(bool(retimer.segment(k, 0.0, f).fallback) for k, f in enumerate(fractions)) == 0  # from rest: none


def _network(actions, stiffness_test: bool = False) -> QNetwork:
    torch.manual_seed(0)
    return QNetwork(len(plan_names(actions, stiffness_test)), 16, actions, PLAN_BLOCKS).eval()


@pytest.mark.parametrize(("shaper", "stiffness_test"), [("none", False), ("range", False), ("range", True)])
def test_the_controller_reads_observations_only_never_the_true_payload(
    cell: Cell, fmu_section: PlantSection, shaper: str, stiffness_test: bool
) -> None:
    """An episode's readings replayed into fresh plans and controllers give the episode's actions, whatever
    payload the arm model carries meanwhile (shaped or not: the shaper reads the nominal cup only; the
    stiffness test, which finds this rigid strut stiff, the readings and the commanded motion only)."""
    shaping = Shaping(shaper, cell.cup_model(fmu_section), stiffness_test=stiffness_test)
    tr, settings, actions = cell.meander, cell.settings, cell.actions
    planned = np.diff(tr.original().t_grid[tr.original().knot_index])
    network = _network(actions, stiffness_test)

    class RecordingPlan(ShearBudgetPlan):
        def sense(self, readings, *path) -> None:
            self.readings = [*getattr(self, "readings", []), (readings, *path)]
            super().sense(readings, *path)

    def fresh() -> tuple[RecordingPlan, GreedyController]:
        plan = RecordingPlan(tr, cell.plant, settings.violation_n, actions, planned, shaping, dt=settings.dt)
        return plan, GreedyController(QDecider(network), actions, ObservationBuilder(settings.feature_mask, plan))

    recorded, controller = fresh()
    plant = PinocchioStrutPlant(Cell.from_recipe(cell.recipe).plant)
    run = Execution(recorded, plant, Payload(3.3), tr.q_start, settings, 5)
    observations = []
    while not run.done:
        observations.append(run.observation)
        run.step(controller(run.k, run.observation))
    replayed = []
    for carried in (Payload(0.5), Payload(4.9, (0.02, 0.0, 0.0))):
        cell.plant.set_payload(carried.mass_kg, carried.com_offset_m)
        try:
            plan, replay = fresh()
            plan.sense(*recorded.readings[0])
            for k, (observation, segment) in enumerate(zip(observations, recorded.readings[1:])):
                sdot = replay.observer.sdot
                plan.segment(k, sdot, replay(k, observation))
                plan.sense(*segment)
        finally:
            cell.plant.set_payload(0.0)
        replayed.append(replay.actions)
        assert plan.stiff == recorded.stiff == stiffness_test
    assert replayed[0] == replayed[1] == controller.actions
    assert plan.identified is not None and plan.identified.mass_kg == pytest.approx(3.3, abs=0.05)


def test_randomization_draws_are_seeded_within_their_ranges_and_logged() -> None:
    recipe = load_recipe("recipes/robust-quick.yaml")
    ranges = recipe.train.randomize
    assert ranges is not None
    draws = [PlantDraw.sample(ranges, np.random.default_rng(7)) for _ in range(2)]
    assert draws[0] == draws[1]
    many = [PlantDraw.sample(ranges, rng) for rng in [np.random.default_rng(1)] for _ in range(200)]
    stiffness = np.array([d.stiffness_factor for d in many])
    assert ranges.stiffness_factor[0] <= stiffness.min() and stiffness.max() <= ranges.stiffness_factor[1]
    assert 0.1 < np.mean([d.rigid for d in many]) < 0.3  # rigid_share 0.2
    row = draw_columns(many[0])
    assert row["stiffness_factor"] == many[0].stiffness_factor and row["plant_rigid"] == many[0].rigid
    sampler = EpisodeSampler(recipe.train, recipe.limits.violation_n, seed=3)
    assert isinstance(sampler.train.randomize, type(ranges))


@pytest.mark.parametrize(
    "override, key",
    [
        ("train.randomize.stiffness_factor=[3.0, 0.3]", "train.randomize.stiffness_factor"),
        ("train.randomize.friction_coefficient=[-0.1, 0.5]", "train.randomize.friction_coefficient"),
        ("train.randomize.rigid_share=1.5", "train.randomize.rigid_share"),
        ("train.budget_fractions=[0.6, 0.9]", "train.budget_fractions"),
        ("plant.kind=pinocchio", "train.randomize"),
        ("train.shaper=zvv", "train.shaper"),
        ("train.shaper_stiffness_range=[3.0, 0.3]", "train.shaper_stiffness_range"),
        ("train.stiffness_test=true", "train.stiffness_test"),  # robust-quick.yaml has no shaper
    ],
)
def test_bad_randomization_exits_2_naming_the_key(override: str, key: str) -> None:
    code, out, err = evoplan_main("recipe", "check", "recipes/robust-quick.yaml", "--set", override)
    assert code == 2
    assert key in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


# --- input shaping (train.shaper) ---------------------------------------------------------------------


def _mode_residual(shaper, omega: float, zeta: float) -> float:
    """Residual vibration amplitude of a unit step through ``shaper`` into the mode
    y'' + 2 zeta omega y' + omega^2 y = omega^2 F, after the last impulse: the mode integrated by RK4 at
    10 us (independent of the shaper's closed form)."""

    def rate(y: np.ndarray, force: float) -> np.ndarray:
        return np.array([y[1], omega**2 * (force - y[0]) - 2.0 * zeta * omega * y[1]])

    y, dt = np.zeros(2), 1e-5
    for t in np.arange(0.0, shaper.duration + dt, dt):
        force = float(shaper.amplitudes[shaper.delays <= t + 1e-12].sum())
        k1 = rate(y, force)
        k2 = rate(y + 0.5 * dt * k1, force)
        k3 = rate(y + 0.5 * dt * k2, force)
        y = y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + rate(y + dt * k3, force))
    damped = omega * np.sqrt(1.0 - zeta**2)
    return float(np.hypot(y[0] - 1.0, (y[1] + zeta * omega * (y[0] - 1.0)) / damped))


def test_zv_and_zvd_leave_no_residual_vibration_at_their_mode_and_range_covers_its_band() -> None:
    omega, zeta = 2 * np.pi * 14.4, 0.113
    unshaped = _mode_residual(Shaper(np.ones(1), np.zeros(1)), omega, zeta)
    assert unshaped > 0.9  # a bare step rings with (nearly) its own height
    for shaper in (zv_shaper(omega, zeta), zv_shaper(omega, zeta, 1)):
        assert shaper.amplitudes.sum() == pytest.approx(1.0) and np.all(shaper.amplitudes > 0)
        assert _mode_residual(shaper, omega, zeta) < 0.01 * unshaped
    wide = range_shaper(omega * np.sqrt(0.3), omega * np.sqrt(3.0), zeta, 3)
    for factor in (0.3, 1.0, 3.0):  # zero at the ends and the middle of the stiffness range
        assert _mode_residual(wide, omega * np.sqrt(factor), zeta) < 0.02 * unshaped
    for factor in (0.5, 2.0):  # small between (ZV alone at the nominal leaves ~half)
        assert _mode_residual(wide, omega * np.sqrt(factor), zeta) < 0.25 * unshaped
        assert _mode_residual(zv_shaper(omega, zeta), omega * np.sqrt(factor), zeta) > 0.3 * unshaped


def _shaped_run(cell: Cell, mass: float, fractions: np.ndarray, shaper) -> tuple[list, ShapedBudget]:
    retimer, _ = _retimer(cell, mass)
    body = cell.plant.payload_body(Payload(mass))
    shaped = ShapedBudget(retimer, shaper, ShearProfile.on_path(cell.plant, cell.meander.path, body, 200))
    state, pieces = shaped.start(), []
    for f in fractions:
        step = shaped.step(state, float(f))
        pieces.append(step.piece)
        state = step.after
    return pieces, shaped


def test_the_shaped_motion_is_the_raw_one_delayed_and_averaged(cell: Cell) -> None:
    mass, f = 4.89, 0.9
    shaper = zv_shaper(2 * np.pi * 14.4, 0.113)
    pieces, shaped = _shaped_run(cell, mass, np.full(9, f), shaper)
    raw = shaped.retimer.run(np.full(shaped.n_segments, f))  # the raw motion under the shaped run's weights
    knots = raw.s_grid[raw.knot_index]
    for k, piece in enumerate(pieces):  # segment k runs from knot k to knot k+1, continuous in sdot
        assert piece.s_grid[0] == knots[k] and piece.s_grid[-1] == knots[k + 1]
        if k:
            assert piece.x_grid[0] == pieces[k - 1].x_grid[-1]
    assert pieces[-1].x_grid[-1] == pytest.approx(0.0, abs=1e-9)
    total = sum(p.duration for p in pieces)
    assert total == pytest.approx(raw.duration + shaper.duration, abs=5e-3)  # the shaper's delay, once
    law, t = TimeLaw(raw.s_grid, raw.x_grid), 0.0  # s(t) of the pieces against the shaper's sum, recomputed
    for piece in pieces:
        times = np.linspace(0.0, piece.duration, 7)
        expected = sum(a * law.at(t + times - d)[0] for a, d in zip(shaper.amplitudes, shaper.delays))
        q, _, _ = piece.sample(times)
        np.testing.assert_allclose(q, piece.path.evaluate(expected)[0], atol=2e-3)
        t += piece.duration
    peak = max(_dense_shear(cell, p, mass)[1].max() for p in pieces)
    assert peak <= f * LIMIT + 0.05  # the weighted budgets (shaped_weights) hold for the shaped motion, 1 kHz Pinocchio


@pytest.mark.parametrize("mass", [2.5, 4.89])
def test_the_shaped_motion_keeps_its_budget_on_the_rigid_strut_recomputed_at_1khz(cell: Cell, mass: float) -> None:
    """Unweighted, the range-shaped motion at budget 1 exceeds the limit on the rigid strut by 6-17 %; with
    :func:`shaped_weights` the full budget holds, recomputed with Pinocchio at 1 kHz (an independent
    evaluation of the strut wrench, not the interpolated profile), at a cost of at most 6 % in time over
    the oracle; switching budgets stays within 0.5 % of the limit; the predicted peaks are the recomputed ones."""
    tr, body = cell.meander, cell.plant.payload_body(Payload(mass))
    retimer, _ = _retimer(cell, mass)
    fine = ShearProfile.on_path(cell.plant, tr.path, body, 200)
    shaper = range_shaper(2 * np.pi * 14.4 * np.sqrt(0.3), 2 * np.pi * 14.4 * np.sqrt(3.0), 0.113, 3)
    unweighted = retimer.run(np.ones(retimer.n_segments))
    law = TimeLaw(unweighted.s_grid, unweighted.x_grid)
    t = np.arange(0.0, law.duration + shaper.duration, 1e-3)
    s, sdot = shaped_law(law, shaper, t)
    assert fine.interval_peaks(s, sdot**2).max() > 1.05 * LIMIT  # the problem the weights solve
    oracle, _ = oracle_trajectory(cell.plant, tr, body, LIMIT)
    for fractions in (np.ones(9), np.array([1.0, 0.8, 1.0, 0.9, 1.0, 0.8, 0.8, 1.0, 0.9])):
        pieces, shaped = _shaped_run(cell, mass, fractions, shaper)
        dense = [_dense_shear(cell, p, mass)[1].max() for p in pieces]
        # a switch down from a larger budget brakes under the full one; shaped, that exceeds it by < 0.5 %
        assert max(dense) <= 1.005 * LIMIT, (fractions, dense)
        if fractions.min() == 1.0:
            assert max(dense) <= 0.99 * LIMIT + 0.05  # the planned 1 % margin, within the 1 kHz sampling
            assert sum(p.duration for p in pieces) <= 1.06 * oracle.duration
        steps, state = [], shaped.start()
        for f in fractions:
            steps.append(shaped.step(state, float(f)))
            state = steps[-1].after
        np.testing.assert_allclose([st.planned_peak_n for st in steps], dense, atol=0.15)


def test_the_shear_profile_interpolates_the_exact_coefficients(cell: Cell) -> None:
    """Between the points of a fine profile its coefficients are the exact ones of a grid through those
    positions (three batched strut wrenches) to 1e-3 of their range."""
    tr, body = cell.meander, cell.plant.payload_body(Payload(4.0))
    fine = ShearProfile.on_path(cell.plant, tr.path, body, 200)
    exact = ShearConstraint.on_grid(cell.plant, path_grid(tr.path, 7), body)  # other positions than the fine grid
    for got, want in zip(fine.coefficients(path_grid(tr.path, 7).s), (exact.a, exact.b, exact.c)):
        np.testing.assert_allclose(got, want, atol=1e-3 * np.abs(want).max())


def test_shaping_keeps_the_object_on_the_nominal_fmu_where_the_same_budget_unshaped_loses_it(
    cell: Cell, fmu_section: PlantSection
) -> None:
    tr, settings, mass = cell.meander, cell.settings, 4.89
    planned = np.diff(tr.original().t_grid[tr.original().knot_index])
    cup = cell.cup_model(fmu_section)
    episodes = {}
    for kind in ("none", "zv"):
        plan = ShearBudgetPlan(
            tr, cell.plant, LIMIT, ActionSpace(np.array([0.9])), planned, Shaping(kind, cup), dt=settings.dt
        )
        fmu = cell.strut_plant(fmu_section)
        episodes[kind] = execute(plan, fmu, Payload(mass), tr.q_start, settings, controller=lambda k, o: 0.9, seed=1)
    assert episodes["none"].dropped
    assert not episodes["zv"].dropped and episodes["zv"].violations == 0
    assert episodes["zv"].executed_time_s < 1.05 * 3.457  # oracle-compliant's 3.457 s (benchmarks/results)


# --- the stiffness test (train.stiffness_test) --------------------------------------------------------------


def _through_mode(force: np.ndarray, omega: float, zeta: float, dt: float) -> np.ndarray:
    """The force a single cup mode transmits, y'' + 2 zeta omega y' + omega^2 y = omega^2 F per axis, from
    rest at F[0]: each tick's F held and the mode advanced exactly (its matrix exponential, by eigenvalues)."""
    a = np.array([[0.0, 1.0], [-(omega**2), -2.0 * zeta * omega]])
    values, vectors = np.linalg.eig(a)
    step = (vectors @ np.diag(np.exp(values * dt)) @ np.linalg.inv(vectors)).real
    drive = np.linalg.solve(a, (step - np.eye(2)) @ np.array([0.0, omega**2]))  # response to a held unit F
    out, state = np.empty_like(force), np.stack([force[0], np.zeros(force.shape[1])])
    for i, f in enumerate(force):
        state = step @ state + np.outer(drive, f)
        out[i] = state[0]
    return out


def test_the_stiffness_test_tells_a_low_passed_reading_from_a_ringing_cup() -> None:
    """Analytic cases: a force profile of steps and ramps (0.3 s at 1 kHz) read through a 50-200 Hz
    first-order sensor with 0.2 N white noise gives a ratio near 1 (whatever the cutoff: the test scans
    them); the same profile through a 10-35 Hz single mode (the cup's lateral one, damping 0.1-0.4) is a
    ringing cup; noise alone at rest sets the scale, and the mass gate holds a light load shaped."""
    dt, rng = 1e-3, np.random.default_rng(3)
    t = np.arange(300) * dt
    profile = np.stack([np.where(t < 0.1, 60 * t, np.where(t < 0.2, 6.0, -8.0)), 4.0 * np.sin(8 * t)], axis=1) + 2.0
    rest = 2.0 + 0.2 * rng.standard_normal((100, 2))
    for cutoff in (50.0, 120.0, 200.0):
        sensor = LowPass(cutoff, dt, channels=2)
        sensor.reset(profile[0])
        rigid = sensor(profile) + 0.2 * rng.standard_normal(profile.shape)
        assert residual_ratio(rigid, profile, rest, dt) < 1.15
    for hz, zeta in ((10.0, 0.1), (20.0, 0.2), (35.0, 0.4)):
        cup = _through_mode(profile, 2 * np.pi * hz, zeta, dt) + 0.2 * rng.standard_normal(profile.shape)
        assert residual_ratio(cup, profile, rest, dt) > 2 * MAX_RESIDUAL_RATIO, (hz, zeta)
    assert is_stiff(1.0, 3.0) and not is_stiff(1.0, 2.0) and not is_stiff(2 * MAX_RESIDUAL_RATIO, 4.0)


def test_the_stiffness_test_drops_the_shaper_on_the_rigid_strut_and_keeps_it_on_the_fmu(
    cell: Cell, fmu_section: PlantSection
) -> None:
    """4.89 kg on the meander at the budget 0.9 throughout: on the rigid strut the first segment's readings
    follow the rigid prediction, the rest is timed unshaped at the full budget: within 2.5 % of the IPOPT
    oracle, and the executor's 1 kHz Pinocchio wrench stays under the limit; on the nominal FMU cup the
    reading rings, the motion stays shaped and keeps the object."""
    tr, settings, mass = cell.meander, cell.settings, 4.89
    planned = np.diff(tr.original().t_grid[tr.original().knot_index])
    shaping = Shaping("range", cell.cup_model(fmu_section), stiffness_test=True)
    oracle, _ = oracle_trajectory(cell.plant, tr, cell.plant.payload_body(Payload(mass)), LIMIT)
    rigid = PinocchioStrutPlant(Cell.from_recipe(cell.recipe).plant, exact=True)
    for plant, stiff in ((rigid, True), (cell.strut_plant(fmu_section), False)):
        plan = ShearBudgetPlan(tr, cell.plant, LIMIT, cell.actions, planned, shaping, dt=settings.dt)
        episode = execute(plan, plant, Payload(mass), tr.q_start, settings, controller=lambda k, o: 0.9, seed=1)
        assert plan.stiff == stiff and plan.stiff_ratio is not None
        assert episode.violations == 0 and not episode.dropped
        if stiff:
            assert plan.stiff_ratio < MAX_RESIDUAL_RATIO and max(episode.peak_shear) <= LIMIT
            assert episode.executed_time_s <= 1.025 * oracle.duration
        else:
            assert plan.stiff_ratio > 2 * MAX_RESIDUAL_RATIO
