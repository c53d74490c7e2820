"""Execution at 1 kHz, the windowed retimer in the loop, and the baselines, re-checked on the tick grid."""

from __future__ import annotations

import numpy as np
import pytest

from evoplan_cli.baselines.identify import identify_payload
from evoplan_cli.baselines.methods import run_baseline
from evoplan_cli.cell import Cell
from evoplan_cli.plant import Payload, Plant, load_plant, mount_motion, strut_wrench
from evoplan_cli.recipe import ExecutionSection, ServoSection, load_recipe
from evoplan_cli.simulation.executor import (
    Episode,
    ExecutionSettings,
    FixedTiming,
    RetimedTiming,
    execute,
    rest_readings,
)
from evoplan_cli.simulation.plant_interface import PinocchioStrutPlant
from evoplan_cli.simulation.sensors import Delay, LowPass
from evoplan_cli.simulation.servo import SETTLE_TOLERANCE_RAD
from evoplan_cli.timing.transfer import Transfer

SETTINGS = ExecutionSettings.from_sections()
WORST = Payload(5.0)
LIMIT_TOLERANCE = 0.01  # joint limits between grid points at 20 intervals per segment (timing module)


@pytest.fixture
def plant() -> Plant:
    """A fresh UR5 per test: the strut plant and the identification attach payloads to it."""
    return load_plant("ur5")


@pytest.fixture(scope="module")
def meander() -> Transfer:
    return Cell.from_recipe(load_recipe("recipes/paper-ur5.yaml")).meander


def _run(method: str, plant: Plant, transfer: Transfer, mass: float, settings: ExecutionSettings = SETTINGS) -> Episode:
    return run_baseline(method, transfer, plant, PinocchioStrutPlant(plant), Payload(mass), settings, WORST)


def _recheck_shear(plant: Plant, episode: Episode, mass: float) -> float:
    """Peak |F_x|, |F_y| recomputed from the executed ticks, independent of the method's own grid."""
    plant.set_payload(mass)
    return float(np.abs(strut_wrench(plant, episode.q, episode.qd, episode.qdd).shear).max())


@pytest.mark.parametrize("method", ["speed-adjust", "oracle"])
@pytest.mark.parametrize("mass", [3.0, 4.89])
def test_force_limited_methods_stay_under_the_limit_at_1khz(
    plant: Plant, meander: Transfer, method: str, mass: float
) -> None:
    episode = _run(method, plant, meander, mass)
    assert not episode.dropped and episode.violations == 0
    assert _recheck_shear(plant, episode, mass) <= SETTINGS.violation_n
    assert np.allclose(episode.q[-1], meander.path.waypoints[-1], atol=1e-9)  # the transfer is complete


@pytest.mark.parametrize("method", ["original", "speed-adjust", "speed-adjust-worst-case", "oracle", "identify-oracle"])
def test_every_method_respects_joint_limits(plant: Plant, meander: Transfer, method: str) -> None:
    episode = _run(method, plant, meander, 2.0)
    assert np.all(episode.q >= plant.lower) and np.all(episode.q <= plant.upper)
    assert np.all(np.abs(episode.qd) <= meander.velocity_limit * (1 + LIMIT_TOLERANCE))
    assert np.all(np.abs(episode.qdd) <= meander.acceleration_limit * (1 + LIMIT_TOLERANCE))


def test_oracle_is_never_slower_than_speed_adjust(plant: Plant, meander: Transfer) -> None:
    for mass in (0.5, 2.5, 3.5, 5.0):
        oracle = _run("oracle", plant, meander, mass)
        adjusted = _run("speed-adjust", plant, meander, mass)
        assert oracle.executed_time_s <= adjusted.executed_time_s + SETTINGS.dt


def test_oracle_with_a_tiny_mass_equals_the_time_optimal_original(plant: Plant, meander: Transfer) -> None:
    oracle = _run("oracle", plant, meander, 0.01)
    original = _run("original", plant, meander, 0.01)
    assert oracle.executed_time_s == pytest.approx(original.executed_time_s, rel=0.02)


def test_original_drops_a_4_89_kg_object_at_the_first_tick_beyond_25_n(plant: Plant, meander: Transfer) -> None:
    episode = _run("original", plant, meander, 4.89)
    shear = np.abs(episode.readings.force[:, :2]).max(axis=1)
    assert episode.dropped
    assert shear[-1] > SETTINGS.drop_n and np.all(shear[:-1] <= SETTINGS.drop_n)
    assert episode.executed_time_s < meander.original().duration
    # and the same motion with a 2 kg object completes
    assert not _run("original", plant, meander, 2.0).dropped


def test_windowed_retimer_at_full_scale_reproduces_the_original_exactly(plant: Plant, meander: Transfer) -> None:
    strut = PinocchioStrutPlant(plant)
    fixed = execute(FixedTiming(meander.original()), strut, Payload(1.0), meander.q_start, SETTINGS)
    retimed = execute(RetimedTiming(meander.retimer()), strut, Payload(1.0), meander.q_start, SETTINGS)
    assert np.array_equal(fixed.t, retimed.t)
    np.testing.assert_allclose(retimed.q, fixed.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(retimed.qd, fixed.qd, rtol=0, atol=1e-12)


def test_retimed_execution_has_continuous_velocity_and_stays_in_limits(plant: Plant, meander: Transfer) -> None:
    rng = np.random.default_rng(3)
    scales = rng.choice([0.5, 0.6, 0.7, 0.8, 0.9, 1.0], size=meander.retimer().n_segments)
    episode = execute(
        RetimedTiming(meander.retimer()),
        PinocchioStrutPlant(plant),
        Payload(3.0),
        meander.q_start,
        SETTINGS,
        controller=lambda k, observation: scales[k],
    )
    step = np.abs(np.diff(episode.qd, axis=0)).max(axis=0)
    assert np.all(step <= meander.acceleration_limit * SETTINGS.dt * (1 + LIMIT_TOLERANCE) + 1e-12)
    assert np.all(np.abs(episode.qd) <= meander.velocity_limit * (1 + LIMIT_TOLERANCE))
    assert np.allclose(episode.q[-1], meander.path.waypoints[-1], atol=1e-9)
    assert episode.executed_time_s > meander.original().duration
    np.testing.assert_array_equal(episode.scales, scales)
    # the observation at each waypoint is the 24-feature vector with q at that waypoint's tick
    assert episode.observations.shape == (meander.retimer().n_segments, 24)


def test_identification_noise_free_recovers_mass_and_lateral_centre(plant: Plant) -> None:
    truth = Payload(3.7, (0.02, -0.015, 0.0))
    plant.set_payload(truth.mass_kg, truth.com_offset_m)
    q = np.repeat(plant.home[None], 5, axis=0)
    zero = np.zeros_like(q)
    wrench = strut_wrench(plant, q, zero, zero)
    estimate = identify_payload(plant, mount_motion(plant, q, zero, zero).rotation, wrench.force, wrench.torque)
    assert estimate.mass_kg == pytest.approx(truth.mass_kg, rel=0.02)
    assert np.linalg.norm(np.subtract(estimate.com_offset_m, truth.com_offset_m)) < 0.005


def test_identification_with_the_plants_sensor_noise(plant: Plant) -> None:
    """With the UR5 sensor model (0.2 N, 5 mN m noise, 100 Hz low-pass, 100 ticks at rest): 2 % and 5 mm."""
    strut = PinocchioStrutPlant(plant)
    zero = np.zeros(plant.nq)
    rotation = mount_motion(plant, plant.home, zero, zero).rotation
    for seed, truth in enumerate(
        [Payload(0.8, (0.01, 0.0, 0.0)), Payload(2.5, (0.0, 0.02, 0.0)), Payload(4.9, (-0.02, 0.01, 0.0))]
    ):
        rest = rest_readings(strut, truth, plant.home, SETTINGS, seed)
        rotations = np.repeat(rotation, len(rest.force), axis=0)
        estimate = identify_payload(plant, rotations, rest.measured_force, rest.measured_torque)
        assert estimate.mass_kg == pytest.approx(truth.mass_kg, rel=0.02)
        assert np.linalg.norm(np.subtract(estimate.com_offset_m, truth.com_offset_m)) < 0.005


def test_identify_oracle_is_as_fast_as_the_oracle(plant: Plant, meander: Transfer) -> None:
    identified = _run("identify-oracle", plant, meander, 4.0)
    oracle = _run("oracle", plant, meander, 4.0)
    assert identified.executed_time_s == pytest.approx(oracle.executed_time_s, rel=0.01)
    assert identified.extra["identified_mass_kg"] == pytest.approx(4.0, rel=0.02)


def test_low_pass_blocks_equal_the_sample_by_sample_recurrence() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(300, 2))
    lowpass = LowPass(100.0, 1e-3, channels=2)
    y = np.vstack([lowpass(x[:130]), lowpass(x[130:])])  # streamed in two pieces
    state, expected = x[0].copy(), []
    for sample in x:
        state = state + lowpass.alpha * (sample - state)
        expected.append(state.copy())
    np.testing.assert_allclose(y, expected, atol=1e-12)
    # step response: 1 - (1 - alpha)^(k+1), reaching 63 % after about 1/(2 pi f_c) = 1.6 ms
    step = LowPass(100.0, 1e-3, channels=1)
    step.reset(np.zeros(1))
    response = step(np.ones((10, 1)))[:, 0]
    np.testing.assert_allclose(response, 1 - (1 - step.alpha) ** np.arange(1, 11))


def test_delay_shifts_by_whole_ticks_across_calls() -> None:
    delay = Delay(3)
    x = np.arange(10, dtype=float)[:, None]
    y = np.vstack([delay(x[:4]), delay(x[4:])])
    np.testing.assert_array_equal(y[3:, 0], x[:-3, 0])
    np.testing.assert_array_equal(y[:3, 0], [0.0, 0.0, 0.0])


def test_servo_lags_then_settles(plant: Plant, meander: Transfer) -> None:
    ideal = _run("original", plant, meander, 1.0)
    settings = ExecutionSettings.from_sections(ExecutionSection(servo=ServoSection(bandwidth_hz=8.0)))
    servo = _run("original", plant, meander, 1.0, settings)
    reference = meander.original().sample(servo.t[: len(ideal.t)])[0]
    lag = np.abs(servo.q[: len(ideal.t)] - reference).max()
    assert lag > 1e-3  # the PD loop without feedforward trails the reference
    assert servo.executed_time_s > ideal.executed_time_s
    assert np.abs(servo.q[-1] - meander.path.waypoints[-1]).max() < SETTLE_TOLERANCE_RAD


def test_sensor_noise_is_seeded(plant: Plant, meander: Transfer) -> None:
    strut = PinocchioStrutPlant(plant)
    timing = FixedTiming(meander.original())
    a = execute(timing, strut, Payload(2.0), meander.q_start, SETTINGS, seed=7)
    b = execute(timing, strut, Payload(2.0), meander.q_start, SETTINGS, seed=7)
    c = execute(timing, strut, Payload(2.0), meander.q_start, SETTINGS, seed=8)
    assert np.array_equal(a.readings.measured_force, b.readings.measured_force)
    assert not np.array_equal(a.readings.measured_force, c.readings.measured_force)
    assert np.array_equal(a.readings.force, c.readings.force)  # physics does not depend on the noise
