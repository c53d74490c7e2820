"""The strut wrench against independent physics: statics, centripetal motion, finite differences."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from click.testing import CliRunner
from evoplan_run import evoplan

from evoplan_cli.cli import cli
from evoplan_cli.errors import InputError
from evoplan_cli.plant import (
    FEATURE_NAMES,
    GRAVITY,
    Plant,
    joint_torques,
    load_plant,
    mount_motion,
    sensor_features,
    strut_wrench,
    torque_limit_exceeded,
)


def _random_state(p: Plant, n: int = 1, seed: int = 42) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n random joint states (rad, rad/s, rad/s^2), from their own seeded generator."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, size=(n, p.nq))
    v = rng.uniform(-2.0, 2.0, size=(n, p.nq))
    a = rng.uniform(-6.0, 6.0, size=(n, p.nq))
    return q, v, a


def _com_world(p: Plant, q: np.ndarray) -> np.ndarray:
    """World position of the payload's centre of mass by forward kinematics only."""
    data = p.model.createData()
    pin.framesForwardKinematics(p.model, data, q)
    return data.oMf[p.sensor_frame_id].act(p.payload_spatial_inertia().lever)


def test_static_force_is_weight_in_sensor_frame(ur5: Plant) -> None:
    ur5.set_payload(3.2, (0.01, -0.02, 0.005))
    q, _, _ = _random_state(ur5, 20)
    zero = np.zeros_like(q)
    w = strut_wrench(ur5, q, zero, zero)
    body = ur5.payload_spatial_inertia()
    m_total = 3.2 + ur5.payload_config.strut.mass_kg
    assert body.mass == pytest.approx(m_total)
    motion = mount_motion(ur5, q, zero, zero)
    expected_f = np.einsum("nji,j->ni", motion.rotation, m_total * GRAVITY)  # R^T m g
    np.testing.assert_allclose(w.force, expected_f, atol=1e-9)
    np.testing.assert_allclose(w.torque, np.cross(body.lever, w.force), atol=1e-9)


def test_tool_down_at_rest_reads_plus_mg(ur5: Plant) -> None:
    ur5.set_payload(2.0)
    w = strut_wrench(ur5, ur5.home, np.zeros(6), np.zeros(6))
    m_total = 2.0 + ur5.payload_config.strut.mass_kg
    np.testing.assert_allclose(w.force[0], [0.0, 0.0, m_total * 9.81], atol=1e-3)


def test_rotation_about_joint1_gives_centripetal_force(ur5: Plant) -> None:
    """Joint 1 (base z axis) at constant omega: horizontal force m omega^2 r pointing outward."""
    ur5.set_payload(4.0)
    omega = 2.5
    q = ur5.home.copy()
    v = np.zeros(6)
    v[0] = omega
    w = strut_wrench(ur5, q, v, np.zeros(6))
    rotation = mount_motion(ur5, q, v, np.zeros(6)).rotation[0]
    f_world = rotation @ w.force[0]
    com = _com_world(ur5, q)
    r = np.hypot(com[0], com[1])
    m = ur5.payload_spatial_inertia().mass
    assert np.hypot(f_world[0], f_world[1]) == pytest.approx(m * omega**2 * r, rel=1e-9)
    outward = com[:2] / r
    assert f_world[:2] @ outward == pytest.approx(m * omega**2 * r, rel=1e-9)
    assert f_world[2] == pytest.approx(-m * 9.81, rel=1e-9)


@pytest.mark.parametrize("trial", range(5))
def test_force_matches_finite_differences_of_com(ur5: Plant, trial: int) -> None:
    """F = R^T m (g - a_com), a_com from central differences of the FK com position along q + v t + a t^2/2."""
    rng = np.random.default_rng(trial)
    ur5.set_payload(rng.uniform(0.5, 5.0), tuple(rng.uniform(-0.02, 0.02, 3)))
    q, v, a = (x[0] for x in _random_state(ur5, seed=100 + trial))
    h = 1e-4
    path = [_com_world(ur5, q + v * t + 0.5 * a * t**2) for t in (-h, 0.0, h)]
    a_com = (path[2] - 2 * path[1] + path[0]) / h**2
    m = ur5.payload_spatial_inertia().mass
    rotation = mount_motion(ur5, q, v, a).rotation[0]
    expected = rotation.T @ (m * (GRAVITY - a_com))
    np.testing.assert_allclose(strut_wrench(ur5, q, v, a).force[0], expected, rtol=1e-5, atol=1e-4)


def test_batch_equals_single_samples(ur5: Plant) -> None:
    ur5.set_payload(1.5)
    q, v, a = _random_state(ur5, 8)
    batch = strut_wrench(ur5, q, v, a)
    for i in range(8):
        single = strut_wrench(ur5, q[i], v[i], a[i])
        np.testing.assert_allclose(single.force[0], batch.force[i], atol=1e-12)
        np.testing.assert_allclose(single.torque[0], batch.torque[i], atol=1e-12)


def test_rnea_payload_share_equals_jacobian_transpose_of_strut_wrench(ur5: Plant) -> None:
    """tau(with payload) - tau(without) = J_sensor^T f, with f = -(measured wrench) the force that moves the payload."""
    q, v, a = (x[0] for x in _random_state(ur5))
    ur5.set_payload(0.0)
    ur5.model.inertias[ur5.flange_joint_id] = ur5._arm_inertia
    tau_arm = joint_torques(ur5, q, v, a)[0]
    ur5.set_payload(3.0, (0.0, 0.01, 0.0))
    tau = joint_torques(ur5, q, v, a)[0]
    w = strut_wrench(ur5, q, v, a)
    jac = pin.computeFrameJacobian(ur5.model, ur5.data, q, ur5.sensor_frame_id, pin.LOCAL)
    f = -np.concatenate([w.force[0], w.torque[0]])
    np.testing.assert_allclose(tau - tau_arm, jac.T @ f, atol=1e-8)


def test_torque_limit_flag(ur5: Plant) -> None:
    ur5.set_payload(5.0)
    q = ur5.home
    tau_rest = joint_torques(ur5, q, np.zeros(6), np.zeros(6))
    assert not torque_limit_exceeded(ur5, tau_rest)[0]
    tau_violent = joint_torques(ur5, q, np.zeros(6), np.full(6, 200.0))
    assert torque_limit_exceeded(ur5, tau_violent)[0]


def test_features_order_and_masking(ur5: Plant) -> None:
    ur5.set_payload(2.0)
    q, v, a = _random_state(ur5, 3)
    w, motion = strut_wrench(ur5, q, v, a), mount_motion(ur5, q, v, a)
    feats = sensor_features(w, motion, q, v)
    assert feats.shape == (3, 24) and len(FEATURE_NAMES) == 24
    np.testing.assert_allclose(feats[:, 0:3], w.force)
    np.testing.assert_allclose(feats[:, 12:18], q)
    np.testing.assert_allclose(feats[:, 18:24], v)
    # A: classical linear acceleration of the mount origin, by finite differences of its world position
    data = ur5.model.createData()
    h = 1e-4
    pos = []
    for t in (-h, 0.0, h):
        pin.framesForwardKinematics(ur5.model, data, q[0] + v[0] * t + 0.5 * a[0] * t**2)
        pos.append(data.oMf[ur5.sensor_frame_id].translation.copy())
    accel_world = (pos[2] - 2 * pos[1] + pos[0]) / h**2
    np.testing.assert_allclose(feats[0, 9:12], motion.rotation[0].T @ accel_world, rtol=1e-5, atol=1e-4)
    masked = sensor_features(w, motion, q, v, mask=("accel",))
    assert np.all(masked[:, 9:12] == 0) and np.array_equal(masked[:, :9], feats[:, :9])


def test_cli_plant_info_and_wrench() -> None:
    runner = CliRunner()
    info = json.loads(runner.invoke(cli, ["plant", "info", "ur5", "--json"]).output)
    assert [j["name"] for j in info["joints"]][0] == "shoulder_pan_joint"
    assert info["frames"]["flange"] == "tool0" and info["reach_m"] > 0.8
    result = runner.invoke(
        cli, ["plant", "wrench", "ur5", "--mass", "2", "--q", "0,-1.5708,1.5708,-1.5708,-1.5708,0", "--json"]
    )
    report = json.loads(result.output)
    assert set(report) >= {"force", "torque", "joint_torques", "features", "torque_limit_exceeded"}
    assert report["force"][2] == pytest.approx((2.0 + 0.0106) * 9.81, rel=1e-4)


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["plant", "info", "kuka"], "unknown robot 'kuka'"),
        (["plant", "wrench", "ur5", "--mass", "-1", "--q", "0,0,0,0,0,0"], "--mass"),
        (["plant", "wrench", "ur5", "--mass", "1", "--q", "0,0,0"], "--q: expected 6 values"),
        (["plant", "wrench", "ur5", "--mass", "1", "--q", "0,0,x,0,0,0"], "--q: expected comma-separated"),
        (["plant", "wrench", "ur5", "--mass", "1", "--com", "0,0", "--q", "0,0,0,0,0,0"], "--com"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(args: list[str], fragment: str) -> None:
    proc = evoplan(*args)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("name: x\nurdf: {file: nope.urdf\n", "malformed YAML"),
        ("- just\n- a list\n", "mapping"),
        (
            "name: x\nurdf: {file: nope.urdf}\njoints: [a]\nflange_frame: f\nlimits: {velocity: [1], acceleration: [1]}\nhome: [0]\n",
            "no such file",
        ),
        (
            "name: x\nurdf: {file: nope.urdf}\njoints: [a]\nflange_frame: f\nlimits: {velocity: [1, 2], acceleration: [1]}\nhome: [0]\n",
            "limits.velocity",
        ),
        ("name: x\nurdf: {file: nope.urdf}\nbogus: 1\n", "bogus"),
    ],
)
def test_bad_plant_yaml_exits_2(tmp_path, text: str, fragment: str) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    proc = evoplan("plant", "info", str(path))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0] and "robot.yaml" in lines[0], proc.stderr


def _chain_plant(folder: Path, joints: int, kind: str = "revolute") -> Path:
    """A plant YAML on a hand-written URDF: a chain of ``joints`` joints of ``kind`` (links of 1 kg, 0.1 m)."""
    links = "".join(
        f'<link name="l{i}"><inertial><mass value="1"/><origin xyz="0 0 0.05"/>'
        f'<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        for i in range(joints + 1)
    )
    limit = '<limit lower="-3" upper="3" effort="100" velocity="3"/>' if kind == "revolute" else ""
    chain = "".join(
        f'<joint name="j{i}" type="{kind}"><parent link="l{i - 1}"/><child link="l{i}"/>'
        f'<origin xyz="0 0 0.1"/><axis xyz="0 {i % 2} {1 - i % 2}"/>{limit}</joint>'
        for i in range(1, joints + 1)
    )
    (folder / "chain.urdf").write_text(f'<robot name="chain">{links}{chain}</robot>')
    shutil.copy(Path(__file__).parents[1] / "plants" / "payload.yaml", folder / "payload.yaml")
    config = {
        "name": "chain",
        "urdf": {"file": "chain.urdf"},
        "joints": [f"j{i}" for i in range(1, joints + 1)],
        "flange_frame": f"l{joints}",
        "limits": {"velocity": [3.0] * joints, "acceleration": [8.0] * joints},
        "home": [0.3] * joints,
    }
    path = folder / f"chain{joints}.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


@pytest.mark.parametrize("joints, kind", [(5, "revolute"), (7, "revolute"), (6, "continuous")])
def test_arms_without_six_joint_coordinates_are_refused_naming_the_plant_file(
    tmp_path: Path, joints: int, kind: str
) -> None:
    """The observation has six q and six qd: other arms exit 2 at load (the six-joint chain loads)."""
    assert load_plant(_chain_plant(tmp_path, 6)).nq == 6
    path = _chain_plant(tmp_path, joints, kind)
    with pytest.raises(InputError, match=f"{path.name}: (joints|urdf): "):
        load_plant(path)
    proc = evoplan("plant", "info", str(path))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and path.name in proc.stderr
