"""The RV-7FL plant against its published figures and independent re-computations.

Published (Mitsubishi): J2 axis 0.400 m above the base plane, upper arm 0.435 m, elbow offset 0.050 m,
forearm 0.470 m, flange 0.085 m from the wrist centre, reach 0.908 m (J2 axis to wrist centre),
ranges and speeds below, mass 67 kg, rated payload 7 kg.
"""

from __future__ import annotations

import itertools
import json

import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner

from evoplan_cli.cli import cli
from evoplan_cli.plant import GRAVITY, Plant, load_plant

RANGE_DEG = [(-240, 240), (-110, 130), (0, 162), (-200, 200), (-120, 120), (-360, 360)]
SPEED_DEG_S = [288, 321, 360, 337, 450, 720]
BASE_TO_J2, UPPER_ARM, ELBOW_OFFSET, FOREARM, FLANGE = 0.400, 0.435, 0.050, 0.470, 0.085
RATED_PAYLOAD_KG = 7.0


@pytest.fixture
def rv7fl() -> Plant:
    return load_plant("rv7fl")


@pytest.fixture
def arm_model(rv7fl: Plant) -> pin.Model:
    """The URDF alone, without the payload body that ``load_plant`` attaches to the flange."""
    return pin.buildModelFromUrdf(str(rv7fl.config.urdf_path()))


def _frame(p: Plant, data: pin.Data, name: str) -> pin.SE3:
    return data.oMf[p.model.getFrameId(name)]


def _joint_axes(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """(nv, 3) world direction of each revolute joint's axis: the angular part of its Jacobian column."""
    return pin.computeJointJacobians(model, data, q)[3:].T


def _random_q(p: Plant, n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(p.lower, p.upper, size=(n, p.nq))


def test_reach_is_the_published_908_mm(rv7fl: Plant) -> None:
    reach = rv7fl.reach_m()
    assert reach == pytest.approx(0.908, abs=0.005)
    assert reach == pytest.approx(UPPER_ARM + np.hypot(FOREARM, ELBOW_OFFSET), abs=1e-4)


def test_reach_matches_a_dense_scan_of_the_elbow(rv7fl: Plant) -> None:
    """Shoulder-to-wrist distance depends on J3 alone: a fine 1-D scan over its range gives the maximum."""
    data = rv7fl.model.createData()
    distances = []
    for q3 in np.linspace(rv7fl.lower[2], rv7fl.upper[2], 20001):
        pin.framesForwardKinematics(rv7fl.model, data, np.array([0.0, 0.0, q3, 0.0, 0.0, 0.0]))
        shoulder, wrist = _frame(rv7fl, data, "shoulder"), _frame(rv7fl, data, "wrist_center")
        distances.append(np.linalg.norm(wrist.translation - shoulder.translation))
    best = int(np.argmax(distances))
    assert 0 < best < len(distances) - 1  # the stretched arm lies inside the J3 range, not at a limit
    assert rv7fl.reach_m() == pytest.approx(distances[best], abs=1e-5)


def test_cli_reports_the_reach() -> None:
    result = CliRunner().invoke(cli, ["plant", "info", "rv7fl", "--json"])
    assert result.exit_code == 0, result.output
    info = json.loads(result.output)
    assert info["reach_m"] == pytest.approx(0.908, abs=0.005)
    assert [j["name"] for j in info["joints"]] == ["J1", "J2", "J3", "J4", "J5", "J6"]


def test_joint_ranges_and_speeds_are_the_published_ones(rv7fl: Plant) -> None:
    lower, upper = np.deg2rad(np.array(RANGE_DEG, dtype=float)).T
    np.testing.assert_allclose(rv7fl.lower, lower, atol=1e-7)
    np.testing.assert_allclose(rv7fl.upper, upper, atol=1e-7)
    np.testing.assert_allclose(rv7fl.velocity_limit, np.deg2rad(SPEED_DEG_S), atol=1e-7)
    np.testing.assert_allclose(rv7fl.model.velocityLimit, np.deg2rad(SPEED_DEG_S), atol=1e-7)  # URDF agrees with YAML


def test_acceleration_estimate_is_full_speed_in_half_a_second(rv7fl: Plant) -> None:
    """The documented estimate: v_max / 0.5 s, rounded down to 0.5 rad/s^2."""
    np.testing.assert_allclose(rv7fl.acceleration_limit, np.floor(np.deg2rad(SPEED_DEG_S) / 0.5 / 0.5) * 0.5)


def test_home_points_the_tool_down_in_front_of_the_robot(rv7fl: Plant) -> None:
    assert rv7fl.within_limits(rv7fl.home)
    data = rv7fl.model.createData()
    pin.framesForwardKinematics(rv7fl.model, data, rv7fl.home)
    sensor = data.oMf[rv7fl.sensor_frame_id]
    np.testing.assert_allclose(sensor.rotation[:, 2], [0.0, 0.0, -1.0], atol=1e-5)
    np.testing.assert_allclose(sensor.translation, [0.50, 0.0, 0.30], atol=1e-4)


def test_link_lengths_by_forward_kinematics(rv7fl: Plant) -> None:
    m, data = rv7fl.model, rv7fl.model.createData()
    j2, j3, j4, j5, j6 = (m.getJointId(f"J{i}") for i in range(2, 7))
    for q in _random_q(rv7fl, 20, seed=3):
        pin.framesForwardKinematics(m, data, q)
        axes = _joint_axes(m, data, q)
        shoulder, wrist, flange = (_frame(rv7fl, data, f) for f in ("shoulder", "wrist_center", "flange"))
        np.testing.assert_allclose(shoulder.translation, [0.0, 0.0, BASE_TO_J2], atol=1e-12)
        np.testing.assert_allclose(data.oMi[j2].translation, shoulder.translation, atol=1e-12)  # on the J2 axis
        elbow = data.oMi[j3].translation
        assert np.linalg.norm(elbow - shoulder.translation) == pytest.approx(UPPER_ARM, abs=1e-12)
        forearm_axis = axes[j4 - 1]
        to_wrist = wrist.translation - elbow
        assert to_wrist @ forearm_axis == pytest.approx(FOREARM, abs=1e-12)
        assert np.linalg.norm(np.cross(to_wrist, forearm_axis)) == pytest.approx(ELBOW_OFFSET, abs=1e-12)
        np.testing.assert_allclose(flange.translation - wrist.translation, FLANGE * flange.rotation[:, 2], atol=1e-12)
        for joint in (j4, j5, j6):  # spherical wrist: the three wrist axes meet at the wrist centre
            off_axis = np.cross(wrist.translation - data.oMi[joint].translation, axes[joint - 1])
            assert np.linalg.norm(off_axis) == pytest.approx(0.0, abs=1e-12)


def test_joint_axes_of_an_anthropomorphic_arm(rv7fl: Plant) -> None:
    """J1 vertical; J2, J3 horizontal and parallel; J4 along the forearm; J6 along the flange z axis."""
    m, data = rv7fl.model, rv7fl.model.createData()
    for q in _random_q(rv7fl, 10, seed=4):
        pin.framesForwardKinematics(m, data, q)
        axis = _joint_axes(m, data, q)
        np.testing.assert_allclose(axis[0], [0.0, 0.0, 1.0], atol=1e-12)
        assert axis[1] @ axis[0] == pytest.approx(0.0, abs=1e-12)
        assert abs(axis[1] @ axis[2]) == pytest.approx(1.0, abs=1e-12)
        forearm = _frame(rv7fl, data, "wrist_center").translation - data.oMi[m.getJointId("J4")].translation
        np.testing.assert_allclose(axis[3], forearm / np.linalg.norm(forearm), atol=1e-12)
        assert axis[4] @ axis[3] == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(axis[5], _frame(rv7fl, data, "flange").rotation[:, 2], atol=1e-12)


def test_mass_is_the_published_67_kg_heavier_near_the_base(arm_model: pin.Model) -> None:
    masses = np.array([inertia.mass for inertia in arm_model.inertias])  # [0] = base_link, fixed to the world
    assert masses.sum() == pytest.approx(67.0, abs=3.0)
    assert np.all(np.diff(masses) <= 0)


def test_link_inertias_are_physical(arm_model: pin.Model) -> None:
    for inertia in arm_model.inertias:
        principal = np.linalg.eigvalsh(inertia.inertia)
        assert principal.min() > 0
        assert principal.sum() - 2 * principal.max() >= -1e-12  # triangle inequality of a rigid body


def test_gravity_torques_with_rated_payload_are_moments_of_the_weights(rv7fl: Plant, arm_model: pin.Model) -> None:
    """RNEA at rest = the moment, about each joint axis, of every weight beyond that joint (statics)."""
    rv7fl.set_payload(RATED_PAYLOAD_KG)
    payload = rv7fl.payload_spatial_inertia()
    arm_data, data = arm_model.createData(), rv7fl.model.createData()
    flange_joint = arm_model.getJointId("J6")
    for q in _random_q(rv7fl, 10, seed=5):
        tau = pin.rnea(rv7fl.model, data, q, np.zeros(6), np.zeros(6))
        axes = _joint_axes(arm_model, arm_data, q)
        pin.framesForwardKinematics(rv7fl.model, data, q)
        bodies = [
            (arm_model.inertias[i].mass, arm_data.oMi[i].act(arm_model.inertias[i].lever), i) for i in range(1, 7)
        ]
        bodies.append((payload.mass, data.oMf[rv7fl.sensor_frame_id].act(payload.lever), flange_joint))
        for j in range(1, 7):
            beyond = [(mass, com) for mass, com, body in bodies if body >= j]  # a serial chain: bodies j..6
            moment = sum(np.cross(com - arm_data.oMi[j].translation, mass * GRAVITY) for mass, com in beyond)
            assert tau[j - 1] == pytest.approx(-moment @ axes[j - 1], abs=1e-9)


def test_effort_limits_cover_rated_payload_inside_the_limits(rv7fl: Plant) -> None:
    """Fresh states inside the position, speed and acceleration limits with 7 kg need less than the efforts."""
    rng = np.random.default_rng(11)
    q = _random_q(rv7fl, 2000, seed=12)
    v = rng.uniform(-rv7fl.velocity_limit, rv7fl.velocity_limit, size=q.shape)
    a = rng.uniform(-rv7fl.acceleration_limit, rv7fl.acceleration_limit, size=q.shape)
    data = rv7fl.model.createData()
    for com_offset in [(0.0, 0.0, 0.0), (0.05, 0.0, 0.0)]:
        rv7fl.set_payload(RATED_PAYLOAD_KG, com_offset)
        tau = np.array([pin.rnea(rv7fl.model, data, *state) for state in zip(q, v, a)])
        assert np.all(np.abs(tau).max(axis=0) < rv7fl.effort_limit)


def _self_collision_pairs(p: Plant) -> tuple[pin.GeometryModel, pin.GeometryData]:
    """All pairs of collision primitives on links that are not the same or joined by one joint."""
    geom_model = p.build_collision_model()
    parents = p.model.parents
    links = [g.parentJoint for g in geom_model.geometryObjects]
    for i, j in itertools.combinations(range(len(links)), 2):
        a, b = links[i], links[j]
        if not (a == b or parents[a] == b or parents[b] == a):
            geom_model.addCollisionPair(pin.CollisionPair(i, j))
    return geom_model, pin.GeometryData(geom_model)


def test_no_self_collision_at_home(rv7fl: Plant) -> None:
    geom_model, geom_data = _self_collision_pairs(rv7fl)
    data = rv7fl.model.createData()
    assert len(geom_model.collisionPairs) > 0
    assert not pin.computeCollisions(rv7fl.model, data, geom_model, geom_data, rv7fl.home, False)
    # The check is live: the arm bent forward (J2 +130 deg) and folded (J3 +162 deg) drives the forearm into the turret.
    folded = np.array([0.0, rv7fl.upper[1], rv7fl.upper[2], 0.0, 0.0, 0.0])
    assert pin.computeCollisions(rv7fl.model, data, geom_model, geom_data, folded, False)
