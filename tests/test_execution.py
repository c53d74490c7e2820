"""Execution at 1 kHz, the windowed retimer in the loop, and the baselines, re-checked on the tick grid."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from evoplan_cli.baselines import speed_adjust as speed_adjust_module
from evoplan_cli.baselines.identify import identify_payload
from evoplan_cli.baselines.methods import run_baseline
from evoplan_cli.baselines.speed_adjust import MIN_OVERRIDE, speed_adjust
from evoplan_cli.cell import Cell
from evoplan_cli.plant import Payload, Plant, load_plant, mount_motion, strut_wrench
from evoplan_cli.recipe import ExecutionSection, LimitsSection, ServoSection, load_recipe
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
from evoplan_cli.timing.path import JointPath
from evoplan_cli.timing.transfer import Transfer

SETTINGS = ExecutionSettings.from_sections()
WORST = Payload(5.0)
G_WORLD = np.array([0.0, 0.0, -9.81])  # m/s^2, world z up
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


@pytest.mark.parametrize("mass", [2.7, 3.5, 4.89])
def test_speed_adjust_finds_the_bisection_override_with_fewer_executions(
    plant: Plant, meander: Transfer, mass: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The secant-guided search ends at the safe side of the crossing that plain bisection brackets: within
    one resolution of bisection's override, its own peak under the limit and one resolution more over it."""
    strut, payload = PinocchioStrutPlant(plant), Payload(mass)

    def peak(c: float) -> float:
        return float(
            execute(FixedTiming(meander.scaled(c)), strut, payload, meander.q_start, SETTINGS).peak_shear.max()
        )

    low, high = MIN_OVERRIDE, 1.0  # plain bisection, 14 steps, the reference
    for _ in range(14):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if peak(mid) <= SETTINGS.violation_n else (low, mid)
    resolution = (1.0 - MIN_OVERRIDE) / 2**14
    executions = []
    counting = speed_adjust_module.execute
    monkeypatch.setattr(speed_adjust_module, "execute", lambda *a, **k: executions.append(1) or counting(*a, **k))
    found = speed_adjust(meander, strut, payload, SETTINGS)
    assert found.feasible and abs(found.override - low) <= resolution
    assert found.peak_shear_n == pytest.approx(peak(found.override)) and found.peak_shear_n <= SETTINGS.violation_n
    assert peak(found.override + resolution) > SETTINGS.violation_n
    assert len(executions) < 16  # bisection's: 1.0, the lowest override, 14 steps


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


def noise_free(plant: Plant, ideal: bool) -> Plant:
    """The plant's sensor without noise; ``ideal`` also without the F/T low-pass and the accelerometer lag."""
    update = {"force_noise_std_n": 0.0, "torque_noise_std_nm": 0.0, "accel_noise_std_mps2": 0.0}
    if ideal:
        update |= {"ft_cutoff_hz": 1e12, "accel_lag_s": 0.0}  # alpha = 1 - exp(-2 pi 1e9) = 1: no filtering
    plant.config = plant.config.model_copy(update={"sensor": plant.config.sensor.model_copy(update=update)})
    return plant


def payload_centre(plant: Plant, payload: Payload) -> tuple[float, np.ndarray]:
    """Mass (kg) and centre (m, sensor frame) of strut + object: strut centre L/2 along z, object L + h/2
    along z moved by the payload's offset."""
    cfg = plant.payload_config
    strut_centre = np.array([0.0, 0.0, 0.5 * cfg.strut.length_m])
    object_centre = np.array([0.0, 0.0, cfg.strut.length_m + 0.5 * cfg.object.height_m]) + payload.com_offset_m
    mass = cfg.strut.mass_kg + payload.mass_kg
    return mass, (cfg.strut.mass_kg * strut_centre + payload.mass_kg * object_centre) / mass


def test_observation_at_rest_is_the_static_wrench(plant: Plant, meander: Transfer) -> None:
    """Waypoint 0 (after the rest, with the plant's F/T low-pass and accelerometer lag, noise off): the payload's
    weight and its moment about the sensor, zero velocity and acceleration, q_start, zero qd."""
    payload = Payload(3.0, (0.015, -0.02, 0.0))
    strut = PinocchioStrutPlant(noise_free(plant, ideal=False))
    episode = execute(FixedTiming(meander.original()), strut, payload, meander.q_start, SETTINGS)
    data = plant.model.createData()
    pin.framesForwardKinematics(plant.model, data, meander.q_start)
    rotation = data.oMf[plant.sensor_frame_id].rotation
    mass, centre = payload_centre(plant, payload)
    force = rotation.T @ (mass * G_WORLD)  # the weight in the sensor frame, and its moment about the sensor
    rest = episode.observations[0]
    np.testing.assert_allclose(rest[0:3], force, atol=1e-9)
    np.testing.assert_allclose(rest[3:6], np.cross(centre, force), atol=1e-9)
    np.testing.assert_allclose(rest[6:9], 0.0, atol=1e-12)
    np.testing.assert_allclose(rest[9:12], 0.0, atol=1e-12)  # the accelerometer excludes gravity (DESIGN.md)
    np.testing.assert_allclose(rest[12:18], meander.q_start, atol=0)
    np.testing.assert_allclose(rest[18:24], 0.0, atol=0)


def swinging_transfer(plant: Plant, seed: int) -> Transfer:
    """Eight waypoints of a random walk from home moving every joint (the meander keeps the tool's
    orientation, so its rotation terms vanish); 2 rad/s and 6 rad/s^2 on every joint."""
    steps = np.random.default_rng(seed).normal(0.0, 0.3, (7, plant.nq))
    waypoints = plant.home + np.vstack([np.zeros(plant.nq), np.cumsum(steps, axis=0)])
    return Transfer("swing", JointPath(waypoints), np.full(plant.nq, 2.0), np.full(plant.nq, 6.0))


def test_observation_at_each_waypoint_is_the_motion_at_its_last_tick(plant: Plant) -> None:
    """With an ideal sensor the observation at waypoint k >= 1 is the state of the last tick before the waypoint:
    q, qd from the executed ticks; the mount's velocity J(q) qd and classical acceleration (Pinocchio, sensor
    frame); the force m R^T (g - a_c) with the centre's acceleration a_c = a + alpha x c + omega x (omega x c);
    the torque by Pinocchio's spatial algebra, -(Y (a - g) + v x* (Y v))."""
    payload, transfer = Payload(4.0, (0.01, 0.02, 0.0)), swinging_transfer(plant, 5)
    scales = np.random.default_rng(4).choice([0.5, 0.6, 0.7, 0.8, 0.9, 1.0], size=transfer.retimer().n_segments)
    strut = PinocchioStrutPlant(noise_free(plant, ideal=True))
    controller = lambda k, observation: scales[k]
    no_drop = ExecutionSettings.from_sections(limits=LimitsSection(drop_n=1e9))  # the tilted tool shears the strut
    episode = execute(RetimedTiming(transfer.retimer()), strut, payload, transfer.q_start, no_drop, controller)
    assert not episode.dropped and len(episode.observations) == transfer.retimer().n_segments
    model, fid, body = plant.model, plant.sensor_frame_id, plant.payload_body(payload)
    mass, centre = payload_centre(plant, payload)
    data = model.createData()
    rotations = 0.0
    for k in range(1, len(episode.observations)):
        tick = int(np.searchsorted(episode.t, episode.waypoint_times[k] - 1e-6 * SETTINGS.dt)) - 1
        q, qd, qdd = episode.q[tick], episode.qd[tick], episode.qdd[tick]
        velocity = (pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL) @ qd)[:3]
        pin.forwardKinematics(model, data, q, qd, qdd)
        rotation = pin.updateFramePlacement(model, data, fid).rotation
        world = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
        omega = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).angular
        alpha = pin.getFrameAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).angular
        lever = rotation @ centre
        a_centre = world + np.cross(alpha, lever) + np.cross(omega, np.cross(omega, lever))
        v = pin.getFrameVelocity(model, data, fid, pin.LOCAL)
        a = pin.getFrameAcceleration(model, data, fid, pin.LOCAL) - pin.Motion(rotation.T @ G_WORLD, np.zeros(3))
        spatial = body * a + v.cross(body * v)
        observation = episode.observations[k]
        np.testing.assert_allclose(observation[0:3], rotation.T @ (mass * (G_WORLD - a_centre)), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(observation[3:6], -spatial.angular, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(observation[6:9], velocity, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(observation[9:12], rotation.T @ world, rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(observation[12:18], q)
        np.testing.assert_array_equal(observation[18:24], qd)
        rotations = max(rotations, float(np.linalg.norm(omega)))
    assert rotations > 1.0  # rad/s: the rotation terms are exercised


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


def test_the_filters_last_output_alone_equals_their_whole_output() -> None:
    """``LowPass.advance`` (one weighted sum) and ``Delay.last`` (the last ticks only), streamed over pieces
    of 1 to 200 ticks, against the full filters' last rows, and their states after each piece."""
    rng = np.random.default_rng(1)
    full, last = LowPass(80.0, 1e-3, channels=3), LowPass(80.0, 1e-3, channels=3)
    full_delay, last_delay = Delay(2), Delay(2)
    for f in (full, last):
        f.reset(np.ones(3))
    for d in (full_delay, last_delay):
        d.reset(np.zeros(3))
    for n in (1, 2, 3, 200, 57):
        x = rng.normal(size=(n, 3))
        np.testing.assert_allclose(last.advance(last.end_weights(n) @ x, n), full(x)[-1], atol=1e-12)
        np.testing.assert_array_equal(last_delay.last(x[-3:]), full_delay(x)[-1])
        np.testing.assert_allclose(last.state, full.state, atol=1e-12)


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
