"""The rigid plant's path evaluation (fitted series per spline segment) against the exact per-tick plant."""

from __future__ import annotations

import numpy as np
import pytest

from evoplan_cli.baselines.methods import run_baseline
from evoplan_cli.cell import Cell
from evoplan_cli.plant import Payload, Plant, mount_motion, wrench_from_motion
from evoplan_cli.recipe import ExecutionSection, ServoSection, load_recipe
from evoplan_cli.simulation.executor import Episode, Execution, ExecutionSettings, RetimedTiming, execute
from evoplan_cli.simulation.path_wrench import PathWrench
from evoplan_cli.simulation.plant_interface import PinocchioStrutPlant
from evoplan_cli.timing.path import JointPath

SETTINGS = ExecutionSettings.from_sections()
MASSES = (0.0, 0.5, 1.0, 2.0, 2.5, 3.0, 4.0, 4.89, 5.0)
FORCE_TOLERANCE_N = 1e-6  # the agreement with the exact computation


@pytest.fixture(scope="module")
def cell() -> Cell:
    return Cell.from_recipe(load_recipe("recipes/paper-ur5.yaml"))


def _agree(fast: Episode, exact: Episode) -> None:
    assert fast.dropped == exact.dropped
    assert np.array_equal(fast.t, exact.t)
    assert np.array_equal(fast.segment_violated, exact.segment_violated)
    for name in ("force", "torque", "measured_force", "measured_torque"):
        assert np.abs(getattr(fast.readings, name) - getattr(exact.readings, name)).max() < FORCE_TOLERANCE_N, name
    for name in ("measured_accel", "velocity"):
        assert np.abs(getattr(fast.readings, name) - getattr(exact.readings, name)).max() < 1e-8, name
    for fast_state, exact_state in ((fast.q, exact.q), (fast.qd, exact.qd), (fast.qdd, exact.qdd)):
        assert np.abs(fast_state - exact_state).max() < 1e-10
    assert np.abs(fast.observations - exact.observations).max() < FORCE_TOLERANCE_N


@pytest.mark.parametrize(("method", "masses"), [("original", MASSES), ("speed-adjust", (3.0,)), ("oracle", (4.89,))])
def test_path_evaluation_equals_the_exact_plant_on_the_meander_at_every_mass(
    cell: Cell, method: str, masses: tuple[float, ...]
) -> None:
    fast = cell.strut_plant()
    exact = PinocchioStrutPlant(cell.plant, cell.settings.dt, exact=True)
    for mass in masses:
        episodes = [
            run_baseline(method, cell.meander, cell.plant, strut, Payload(mass), SETTINGS, cell.worst_case, seed=5)
            for strut in (fast, exact)
        ]
        _agree(*episodes)


def test_retimed_execution_with_changing_scales_and_an_offset_centre_equals_the_exact_plant(cell: Cell) -> None:
    fast = cell.strut_plant()
    exact = PinocchioStrutPlant(cell.plant, cell.settings.dt, exact=True)
    timing = RetimedTiming(cell.meander.retimer())

    def controller(k: int, observation: np.ndarray) -> float:
        return (1.0, 0.5, 0.7)[k % 3]

    for payload in (Payload(4.89), Payload(3.0, (0.02, -0.01, 0.03))):
        fast_episode, exact_episode = (
            execute(timing, strut, payload, cell.meander.q_start, SETTINGS, controller, seed=2)
            for strut in (fast, exact)
        )
        _agree(fast_episode, exact_episode)


@pytest.mark.parametrize("payload", [Payload(0.5), Payload(3.0, (0.02, -0.01, 0.03)), Payload(4.89)])
def test_a_run_that_keeps_no_ticks_observes_what_the_exact_plant_does(cell: Cell, payload: Payload) -> None:
    """``keep_ticks=False`` (the learning environment's runs) reads only each segment's last tick from the
    series, its sensors advanced in one product: the same observations, violations, peaks, drop and times as
    the exact per-tick plant, which keeps every tick. At 4.89 kg the full-speed segments drop the object."""
    timing = RetimedTiming(cell.meander.retimer())
    scales = (1.0, 0.5, 0.7, 1.0, 0.35, 1.0, 0.6, 1.0, 0.8)
    fast, read_last = cell.strut_plant(), []
    last_on_path = fast.last_on_path
    fast.last_on_path = lambda *args: read_last.append(last_on_path(*args)) or read_last[-1]
    lean, exact = (
        Execution(timing, strut, payload, cell.meander.q_start, SETTINGS, seed=4, keep_ticks=keep)
        for strut, keep in ((fast, False), (PinocchioStrutPlant(cell.plant, cell.settings.dt, exact=True), True))
    )
    observations = [(lean.observation, exact.observation)]  # at rest: the last settling tick only
    assert len(lean.rest.force) == 1 < len(exact.rest.force)
    while not exact.done:
        assert not lean.done
        scale = scales[exact.k]
        assert lean.step(scale) == exact.step(scale)
        observations.append((lean.observation, exact.observation))
    assert lean.done
    episode, outcome = exact.episode(), lean.outcome()
    assert outcome.dropped == episode.dropped == (payload.mass_kg > 4.0)
    assert np.array_equal(outcome.segment_violated, episode.segment_violated)
    assert np.array_equal(outcome.waypoint_times, episode.waypoint_times)
    assert outcome.executed_time_s == episode.executed_time_s
    assert np.abs(outcome.peak_shear - episode.peak_shear).max() < FORCE_TOLERANCE_N
    for fast, reference in observations:
        assert np.abs(fast[:12] - reference[:12]).max() < FORCE_TOLERANCE_N  # F, T, V, A
        assert np.abs(fast[12:] - reference[12:]).max() < 1e-10  # q, qd
    last_only = sum(r is not None for r in read_last)
    assert last_only == len(read_last) - outcome.dropped > 0  # every segment but the one that drops: last tick only
    with pytest.raises(ValueError, match="keeps no ticks"):
        lean.episode()


def test_series_match_pinocchio_off_the_fit_nodes_on_random_paths(cell: Cell) -> None:
    """Random-walk waypoints (long, bent segments) at random path states: wrench, acceleration, velocity and
    joint states from the series against Pinocchio's forward kinematics and the spatial Newton-Euler wrench."""
    plant: Plant = cell.plant
    rng = np.random.default_rng(3)
    body = plant.payload_body(Payload(4.0, (0.03, 0.02, -0.01)))
    for _ in range(3):
        path = JointPath(plant.home + np.cumsum(rng.uniform(-0.8, 0.8, size=(6, plant.nq)), axis=0))
        s = np.sort(rng.uniform(0.0, path.length, 400))
        sdot, sddot = rng.uniform(0.0, 3.0, len(s)), rng.uniform(-20.0, 20.0, len(s))
        out = PathWrench(plant, path).evaluate(body, s, sdot, sddot)
        q, dq, ddq = path.evaluate(s)
        qd, qdd = dq * sdot[:, None], dq * sddot[:, None] + ddq * (sdot**2)[:, None]
        motion = mount_motion(plant, q, qd, qdd)
        wrench = wrench_from_motion(body, motion)
        assert np.abs(out[:, :3] - wrench.force).max() < FORCE_TOLERANCE_N
        assert np.abs(out[:, 3:6] - wrench.torque).max() < FORCE_TOLERANCE_N
        assert np.abs(out[:, 6:9] - motion.accel).max() < 1e-8
        assert np.abs(out[:, 9:12] - motion.velocity).max() < 1e-9
        for fitted, exact in ((out[:, 12:18], q), (out[:, 18:24], qd), (out[:, 24:30], qdd)):
            assert np.abs(fitted - exact).max() < 1e-10


def test_with_a_servo_model_the_plant_is_stepped_on_the_tracked_joint_states(cell: Cell) -> None:
    """The servo's ticks leave the path: both plants then take the exact per-tick route and agree bit for bit."""
    settings = ExecutionSettings.from_sections(ExecutionSection(servo=ServoSection(bandwidth_hz=8.0)))
    exact = PinocchioStrutPlant(cell.plant, cell.settings.dt, exact=True)
    a, b = (
        run_baseline("original", cell.meander, cell.plant, strut, Payload(2.0), settings, cell.worst_case, seed=1)
        for strut in (cell.strut_plant(), exact)
    )
    assert np.array_equal(a.readings.force, b.readings.force)
    assert np.array_equal(a.q, b.q)
