"""The FMU plant: fmus/suction_gripper built from source, checked against analytic cases and the rigid strut.

The FMU is built once per session (through the CLI) into a temporary folder. Independent references:
the Pinocchio strut wrench (stiff limit), the closed-form step and frequency response of the cup's
spring-damper with the sensor's first-order low-pass (compliance), the quasi-static seal limits
(seal failure), and the original FMU read through a renamed copy (variable mapping).
"""

from __future__ import annotations

import json
import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from evoplan_run import evoplan
from fmpy.validation import validate_fmu

from evoplan_cli.cell import Cell
from evoplan_cli.errors import InputError
from evoplan_cli.fmu import BuildError, FmuStrutPlant, build_fmu, open_fmu, resolve_channels
from evoplan_cli.fmu.cosim import CoSimulation
from evoplan_cli.paths import FMUS_DIR
from evoplan_cli.plant import Payload, Plant, mount_motion, strut_wrench
from evoplan_cli.recipe import FmuMapping, LimitsSection, load_recipe
from evoplan_cli.simulation.executor import Episode, ExecutionSettings, FixedTiming, execute
from evoplan_cli.simulation.plant_interface import PinocchioStrutPlant
from evoplan_cli.timing.transfer import Transfer

SOURCE = FMUS_DIR / "suction_gripper"
DT = 1e-3
G = 9.81
NO_NOISE = {"force_noise_std": 0.0, "torque_noise_std": 0.0, "accelerometer_noise_std": 0.0}
NO_DROP = ExecutionSettings.from_sections(limits=LimitsSection(drop_n=1e9))  # drops come from the FMU's seal only
# The defaults of modelDescription.xml, for the analytic references
K_LAT, C_LAT, F_SUCTION, MU, F_CUTOFF, STRUT_MASS = 4.0e4, 100.0, 100.0, 0.5, 100.0, 0.0106


@pytest.fixture(scope="session")
def fmu_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    target = tmp_path_factory.mktemp("fmu") / "suction_gripper.fmu"
    result = evoplan("fmu", "build", str(SOURCE), "--out", str(target), "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout) == {"fmu": str(target)}  # CMake's output stays out of stdout
    return target


@pytest.fixture(scope="module")
def meander() -> Transfer:
    return Cell.from_recipe(load_recipe("recipes/paper-ur5.yaml")).meander


def run_meander(plant, meander: Transfer, mass: float, com=(0.0, 0.0, 0.0)) -> Episode:
    return execute(FixedTiming(meander.original()), plant, Payload(mass, com), meander.q_start, NO_DROP)


def drive(fmu_file: Path, ur5: Plant, inputs: np.ndarray, mass: float, parameters: dict) -> tuple[dict, np.ndarray]:
    """Feed the FMU raw sensor-frame inputs (row 0 initializes, one row per tick after); outputs per role."""
    fmu = open_fmu(fmu_file)
    channels = resolve_channels(fmu, parameters=parameters)
    cosim = CoSimulation(fmu, DT, channels.inputs, channels.outputs, channels.attached)
    cosim.start(channels.payload_parameters(ur5, Payload(mass), seed=0), inputs[0])
    outputs, attached = cosim.advance(inputs[1:])
    return {role: outputs[:, cols] for role, cols in channels.output_columns.items()}, attached


def tool_down_inputs(n: int) -> np.ndarray:
    """n+1 input rows at rest with the tool pointing down: gravity +g along the sensor's z."""
    inputs = np.zeros((n + 1, 12))
    inputs[:, 5] = G
    return inputs


# ---- build, validation, description --------------------------------------------------------------


def test_build_validates_and_the_binary_starts_at_the_described_values(fmu_file: Path) -> None:
    assert validate_fmu(str(fmu_file)) == []
    names = set(zipfile.ZipFile(fmu_file).namelist())
    assert {"modelDescription.xml", "sources/suction_gripper.c", "binaries/linux64/suction_gripper.so"} <= names
    fmu = open_fmu(fmu_file)
    reals = [v for v in fmu.description.modelVariables if v.type == "Real" and v.causality != "output"]
    cosim = CoSimulation(fmu, DT, reals, [])
    described = [float(v.start) for v in reals]
    assert cosim.slave.getReal([v.valueReference for v in reals]) == pytest.approx(described, rel=1e-15)


def test_info_lists_the_variables(fmu_file: Path) -> None:
    result = evoplan("fmu", "info", str(fmu_file), "--json")
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["fmi_version"] == "2.0" and info["interfaces"] == ["CoSimulation"]
    by_name = {v["name"]: v for v in info["variables"]}
    assert len(by_name) == 53
    assert [by_name[f"acceleration_{a}"]["value_reference"] for a in "xyz"] == [0, 1, 2]
    assert by_name["attached"]["type"] == "Boolean" and by_name["seed"]["type"] == "Integer"


def test_check_runs_the_short_simulation(fmu_file: Path) -> None:
    result = evoplan("fmu", "check", str(fmu_file), "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["static_force_n"] == pytest.approx(report["rigid_static_force_n"], abs=1e-9)  # settled at rest
    assert report["attached_at_end"] and report["peak_shear_n"] > report["rigid_peak_shear_n"]


def test_failed_build_keeps_the_previous_fmu(fmu_file: Path, tmp_path: Path) -> None:
    broken = tmp_path / "suction_gripper"
    shutil.copytree(SOURCE, broken)
    c_file = broken / "sources" / "suction_gripper.c"
    c_file.write_text(c_file.read_text() + "\nthis is not C;\n")
    target = tmp_path / "suction_gripper.fmu"
    shutil.copy(fmu_file, target)
    before = target.read_bytes()
    with pytest.raises(BuildError, match="build failed"):
        build_fmu(broken, target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "suction_gripper",
        "suction_gripper.fmu",
        "suction_gripper.fmu.build.log",
    ]


# ---- stiff limit: the rigid strut ------------------------------------------------------------------

STIFF_TOLERANCE_N = 1e-3  # force; a critically damped 2e4 rad/s spring lags the load by 2/omega = 0.1 ms
STIFF_TOLERANCE_NM = 1e-4  # torque


@pytest.mark.parametrize(("mass", "com"), [(2.5, (0.0, 0.0, 0.0)), (4.0, (0.01, -0.02, 0.005))])
def test_stiff_limit_agrees_with_the_rigid_strut_on_the_meander(fmu_file, ur5, meander, mass, com) -> None:
    stiffness, tilt_stiffness = 1e9, 1e7
    tilt_inertia = mass * (3 * 0.05**2 + 0.05**2) / 12  # the 100 mm x 50 mm cylinder about its centre
    stiff = NO_NOISE | {
        "stiffness_lateral": stiffness,
        "stiffness_axial": stiffness,
        "stiffness_tilt": tilt_stiffness,
        "damping_lateral": 2 * np.sqrt(stiffness * mass),
        "damping_axial": 2 * np.sqrt(stiffness * mass),
        "damping_tilt": 2 * np.sqrt(tilt_stiffness * tilt_inertia),  # critically damped
        "sensor_cutoff": 0.0,
        "accelerometer_cutoff": 0.0,
        "suction_force": 1e6,
        "internal_step": 1e-5,
    }
    episode = run_meander(FmuStrutPlant(ur5, open_fmu(fmu_file), parameters=stiff), meander, mass, com)
    assert not episode.dropped and len(episode.t) > 3000
    ur5.set_payload(mass, com)
    rigid = strut_wrench(ur5, episode.q, episode.qd, episode.qdd)
    readings = episode.readings
    assert np.abs(readings.force - rigid.force).max() < STIFF_TOLERANCE_N
    assert np.abs(readings.torque - rigid.torque).max() < STIFF_TOLERANCE_NM
    assert np.abs(readings.measured_force - rigid.force).max() < STIFF_TOLERANCE_N  # no filter, no noise
    assert np.abs(readings.measured_torque - rigid.torque).max() < STIFF_TOLERANCE_NM
    kinematic = mount_motion(ur5, episode.q, episode.qd, episode.qdd).accel
    assert np.abs(readings.measured_accel - kinematic).max() < 1e-12  # the accelerometer, unfiltered and quiet


# ---- realistic compliance: ringing and lag ---------------------------------------------------------


def spring_damper(mass: float) -> tuple[float, float, float]:
    """sigma = c / 2m, omega_n, omega_d (rad/s) of the cup's lateral spring-damper carrying ``mass``."""
    sigma, omega_n = C_LAT / (2 * mass), np.sqrt(K_LAT / mass)
    return sigma, omega_n, np.sqrt(omega_n**2 - sigma**2)


def test_a_step_in_acceleration_rings_at_the_spring_damper_frequency(fmu_file: Path, ur5: Plant) -> None:
    mass, step = 2.5, 3.0  # kg, m/s^2 along the sensor's x from t = 0
    inputs = tool_down_inputs(400)
    inputs[1:, 0] = step
    outputs, _ = drive(fmu_file, ur5, inputs, mass, NO_NOISE)
    t = np.arange(1, 401) * DT
    sigma, omega_n, omega_d = spring_damper(mass)
    # F/F_rigid = (c s + k) / (m s^2 + c s + k): step response 1 - e^(-sigma t) (cos wd t - sigma/wd sin wd t)
    response = 1 - np.exp(-sigma * t) * (np.cos(omega_d * t) - sigma / omega_d * np.sin(omega_d * t))
    expected = -STRUT_MASS * step - mass * step * response  # the rigid model: -(m_s + m) step from t = 0 on
    force = outputs["strut_force"][:, 0]
    assert np.abs(force - expected).max() < 1e-3 * mass * step
    ringing = force - force[-1]
    crossings = t[1:200][np.diff(np.sign(ringing[:200])) != 0]
    period = 2 * np.mean(np.diff(crossings))
    assert period == pytest.approx(2 * np.pi / omega_d, rel=0.03)  # 20.1 Hz at 2.5 kg
    assert np.abs(force).max() > 1.3 * mass * step  # the rigid force never exceeds (m_s + m) step


def test_near_resonance_the_force_is_amplified_and_lags(fmu_file: Path, ur5: Plant) -> None:
    mass, amplitude, frequency = 2.5, 1.0, 15.0  # kg, m/s^2, Hz
    omega = 2 * np.pi * frequency
    n = 1000
    t = np.arange(n + 1) * DT
    inputs = tool_down_inputs(n)
    inputs[:, 0] = amplitude * np.sin(omega * t)
    outputs, _ = drive(fmu_file, ur5, inputs, mass, NO_NOISE)
    steady = t[1:] > 0.5  # transients decay as exp(-sigma t), sigma = 20 1/s
    basis = np.column_stack([np.sin(omega * t[1:]), np.cos(omega * t[1:])])[steady]

    def phasor(x: np.ndarray) -> complex:
        """P with x = Im(P e^{i omega t}) = Re(P) sin + Im(P) cos, by least squares on the steady part."""
        s, c = np.linalg.lstsq(basis, x[steady], rcond=None)[0]
        return complex(s, c)

    rigid = -(mass + STRUT_MASS) * amplitude
    # inputs of tick k are held over (t_k-1, t_k]: a lead of dt/2 on the sampled sine
    hold = np.exp(1j * omega * DT / 2)
    cup = (K_LAT + 1j * omega * C_LAT) / (K_LAT - mass * omega**2 + 1j * omega * C_LAT)
    low_pass = 1 / (1 + 1j * omega / (2 * np.pi * F_CUTOFF))
    expected_strut = (-mass * amplitude * cup - STRUT_MASS * amplitude) * hold
    expected_sensor = expected_strut * low_pass
    for role, expected in (("strut_force", expected_strut), ("sensor_force", expected_sensor)):
        measured = phasor(outputs[role][:, 0])
        assert abs(measured) == pytest.approx(abs(expected), rel=0.01)
        assert np.angle(measured / expected) == pytest.approx(0.0, abs=0.01)
    assert abs(expected_strut) > 1.9 * abs(rigid)  # resonance: about twice the rigid force
    assert np.angle(expected_sensor / rigid) < -0.35  # lag of 0.26 rad (cup) + 0.15 rad (sensor)


def lag_ticks(reference: np.ndarray, delayed: np.ndarray, max_lag: int = 30) -> float:
    """Delay of ``delayed`` behind ``reference`` (ticks, parabolic peak of the cross-correlation)."""
    a, b = reference - reference.mean(), delayed - delayed.mean()
    lags = np.arange(-max_lag, max_lag + 1)
    cc = np.array([np.dot(a[max_lag:-max_lag], b[max_lag + k : len(b) - max_lag + k]) for k in lags])
    i = int(np.argmax(cc))
    y0, y1, y2 = cc[i - 1 : i + 2]
    return float(lags[i] + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2))


def test_on_the_meander_the_compliant_strut_rings_overshoots_and_lags(fmu_file, ur5, meander) -> None:
    mass = 2.5
    episode = run_meander(FmuStrutPlant(ur5, open_fmu(fmu_file), parameters=NO_NOISE), meander, mass)
    assert not episode.dropped
    ur5.set_payload(mass)
    rigid = strut_wrench(ur5, episode.q, episode.qd, episode.qdd).force[:, :2]
    strut, sensor = episode.readings.force[:, :2], episode.readings.measured_force[:, :2]
    residual = strut - rigid
    spectrum = np.abs(np.fft.rfft(residual * np.hanning(len(residual))[:, None], axis=0)).sum(axis=1)
    frequencies = np.fft.rfftfreq(len(residual), DT)
    band = frequencies > 2.0
    _, omega_n, _ = spring_damper(mass)
    assert frequencies[band][np.argmax(spectrum[band])] == pytest.approx(omega_n / (2 * np.pi), rel=0.1)
    assert np.abs(strut).max() > 1.1 * np.abs(rigid).max()  # ringing on top of the rigid peak
    for axis in (0, 1):
        assert lag_ticks(rigid[:, axis], strut[:, axis]) > 1.0
        sensor_lag = lag_ticks(strut[:, axis], sensor[:, axis]) * DT
        assert sensor_lag == pytest.approx(1 / (2 * np.pi * F_CUTOFF), abs=0.5e-3)  # first-order group delay


def test_sensor_noise_is_seeded_with_the_stated_spread(fmu_file: Path, ur5: Plant) -> None:
    plant = FmuStrutPlant(ur5, open_fmu(fmu_file))
    rest = np.repeat(ur5.home[None], 2000, axis=0)
    zero = np.zeros_like(rest)

    def readings(seed: int) -> np.ndarray:
        plant.reset(Payload(2.0), ur5.home, seed)
        return plant.step(rest, zero, zero).measured_force

    first, again, other = readings(1), readings(1), readings(2)
    assert np.array_equal(first, again) and not np.allclose(first, other)
    ur5.set_payload(2.0)
    static = strut_wrench(ur5, ur5.home, np.zeros(6), np.zeros(6)).force[0]
    assert first.std(axis=0) == pytest.approx([0.2] * 3, rel=0.1)  # force_noise_std
    assert np.abs(first.mean(axis=0) - static).max() < 5 * 0.2 / np.sqrt(2000)


# ---- seal failure ----------------------------------------------------------------------------------


@pytest.mark.parametrize("axis", [0, 2])
def test_the_seal_fails_at_the_quasi_static_friction_and_suction_limits(fmu_file: Path, ur5: Plant, axis: int) -> None:
    mass, rate = 2.5, 10.0  # kg, m/s^3: a slow ramp of acceleration (x: shear; z: pull, the arm moving up)
    n = 4000
    t = np.arange(n + 1) * DT
    inputs = tool_down_inputs(n)
    inputs[:, axis] = (rate if axis == 0 else -rate) * t
    outputs, attached = drive(fmu_file, ur5, inputs, mass, NO_NOISE)
    pull = mass * G
    # shear m a = mu (F_suction - m g); pull m (g - a_z) = F_suction
    limit = MU * (F_SUCTION - pull) / mass if axis == 0 else F_SUCTION / mass - G
    off = int(np.argmin(attached))
    assert attached[:off].all() and not attached[off:].any()
    assert abs(inputs[off + 1, axis]) == pytest.approx(limit, rel=0.01)
    specific_force = inputs[off + 1 :, :3] - inputs[off + 1 :, 3:6]
    assert outputs["strut_force"][off:] == pytest.approx(-STRUT_MASS * specific_force, abs=1e-12)  # the strut alone


def test_the_executor_reports_the_drop_of_a_heavy_object(fmu_file, ur5, meander) -> None:
    mass = 4.89  # rigid peak shear about 30 N; the seal holds 0.5 (100 - 48) = 26 N of shear
    episode = run_meander(FmuStrutPlant(ur5, open_fmu(fmu_file)), meander, mass)
    assert episode.dropped and episode.executed_time_s < meander.original().duration
    attached = episode.readings.attached
    assert attached[:-1].all() and not attached[-1]
    ur5.set_payload(0.0)  # strut only
    strut_only = strut_wrench(ur5, episode.q[-1], episode.qd[-1], episode.qdd[-1]).force[0]
    assert episode.readings.force[-1] == pytest.approx(strut_only, abs=1e-9)
    assert not run_meander(PinocchioStrutPlant(ur5), meander, mass).dropped  # with drop_n out of the way


# ---- mapping, plant swap, bad inputs ---------------------------------------------------------------

RENAMED = {
    "sensor_force": ("Fx", "Fy", "Fz"),
    "sensor_torque": ("Tx", "Ty", "Tz"),
    "accelerometer": ("Ax", "Ay", "Az"),
    "linear_acceleration": ("ax", "ay", "az"),
    "mass": "m_payload",
}


def test_a_third_party_fmu_with_other_names_plugs_in_through_the_mapping(fmu_file, ur5, tmp_path) -> None:
    vendor = tmp_path / "vendor"
    shutil.copytree(SOURCE, vendor)
    xml = (vendor / "modelDescription.xml").read_text()
    for role, names in RENAMED.items():
        for old, new in zip(np.atleast_1d(getattr(FmuMapping(), role)), np.atleast_1d(names)):
            xml = xml.replace(f'name="{old}"', f'name="{new}"')
    (vendor / "modelDescription.xml").write_text(xml)
    mapping = FmuMapping(**RENAMED, strut_force=None, strut_torque=None, attached=None)
    renamed = FmuStrutPlant(ur5, open_fmu(build_fmu(vendor)), mapping)
    original = FmuStrutPlant(ur5, open_fmu(fmu_file))
    q = ur5.home + np.linspace(0, 0.3, 300)[:, None] * np.eye(6)[0]
    qd, qdd = np.gradient(q, DT, axis=0), np.zeros_like(q)
    for plant in (renamed, original):
        plant.reset(Payload(3.0), q[0], seed=7)
    a, b = renamed.step(q, qd, qdd), original.step(q, qd, qdd)
    assert np.array_equal(a.measured_force, b.measured_force) and np.array_equal(a.measured_accel, b.measured_accel)
    assert np.array_equal(a.force, a.measured_force) and a.attached.all()  # unmapped roles: sensor as physical
    with pytest.raises(
        InputError, match=r"vendor.fmu: plant.mapping.linear_acceleration: no variable 'acceleration_x'"
    ):
        FmuStrutPlant(ur5, open_fmu(vendor.with_suffix(".fmu")))


def test_the_recipe_picks_the_plant(fmu_file: Path, tmp_path: Path) -> None:
    recipe = tmp_path / "r.yaml"
    recipe.write_text(f"plant: {{kind: fmu, fmu: {fmu_file}, parameters: {{stiffness_lateral: 5.0e4}}}}\n")
    assert isinstance(Cell.from_recipe(load_recipe(recipe)).strut_plant(), FmuStrutPlant)
    assert isinstance(Cell.from_recipe(load_recipe("recipes/quickstart.yaml")).strut_plant(), PinocchioStrutPlant)
    recipe.write_text(f"plant: {{kind: fmu, fmu: {tmp_path / 'absent.fmu'}}}\n")
    with pytest.raises(InputError, match=r"r.yaml: plant.fmu: .*absent.fmu: no such file"):
        Cell.from_recipe(load_recipe(recipe)).strut_plant()
    recipe.write_text("plant: {kind: fmu}\n")
    with pytest.raises(InputError, match=r"r.yaml: plant: .*needs fmu"):
        load_recipe(recipe)
    recipe.write_text(f"plant: {{kind: fmu, fmu: {fmu_file}, parameters: {{mass: 3.0}}}}\n")
    with pytest.raises(InputError, match=r"plant.parameters.mass: set by evoplan at every reset"):
        Cell.from_recipe(load_recipe(recipe)).strut_plant()


def copy_fmu(fmu_file: Path, target: Path, edit=lambda xml: xml, binaries: bool = True) -> Path:
    """Copy the FMU with its modelDescription.xml passed through ``edit``, optionally without binaries."""
    with zipfile.ZipFile(fmu_file) as source, zipfile.ZipFile(target, "w") as copy:
        for name in source.namelist():
            if name == "modelDescription.xml":
                copy.writestr(name, edit(source.read(name).decode()))
            elif binaries or not name.startswith("binaries/"):
                copy.writestr(name, source.read(name))
    return target


def bad_fmu(case: str, fmu_file: Path, folder: Path) -> Path:
    if case == "missing":
        return folder / "absent.fmu"
    if case == "not a zip":
        (folder / "junk.fmu").write_bytes(b"not a zip archive")
        return folder / "junk.fmu"
    if case == "FMI 3.0":
        return copy_fmu(fmu_file, folder / "v3.fmu", lambda xml: xml.replace('fmiVersion="2.0"', 'fmiVersion="3.0"'))
    if case == "Model Exchange only":

        def model_exchange(xml: str) -> str:
            xml = re.sub(r"<CoSimulation[^>]*>", '<ModelExchange modelIdentifier="suction_gripper">', xml)
            return xml.replace("</CoSimulation>", "</ModelExchange>")

        return copy_fmu(fmu_file, folder / "me.fmu", model_exchange)
    return copy_fmu(fmu_file, folder / "sources-only.fmu", binaries=False)


BAD_FMUS = {
    "missing": "no such file",
    "not a zip": "not an FMU",
    "FMI 3.0": "fmiVersion 3.0",
    "Model Exchange only": "Model Exchange only",
    "no binary": "no binary for linux64",
}


@pytest.mark.parametrize("case", BAD_FMUS)
def test_bad_fmus_exit_2_with_one_line_naming_the_file(fmu_file: Path, tmp_path: Path, case: str) -> None:
    path = bad_fmu(case, fmu_file, tmp_path)
    result = evoplan("fmu", "check", str(path))
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and str(path) in result.stderr and BAD_FMUS[case] in result.stderr


def test_a_missing_mapped_variable_exits_2_naming_the_role(fmu_file: Path, tmp_path: Path) -> None:
    recipe = tmp_path / "vendor.yaml"
    recipe.write_text(f"plant: {{kind: fmu, fmu: {fmu_file}, mapping: {{sensor_force: [Fx, Fy, Fz]}}}}\n")
    result = evoplan("fmu", "check", str(fmu_file), "--recipe", str(recipe))
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert "plant.mapping.sensor_force: no variable 'Fx'" in result.stderr and str(fmu_file) in result.stderr
