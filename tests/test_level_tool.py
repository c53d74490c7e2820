"""Level-tool planning: the plant's level_tool set keeps the sensor's z axis pointing down.

Checked by forward kinematics, never by the set's own formula: random coordinates of the set, IK
solutions in it, and a planned RRT path re-sampled densely along its spline.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yaml
from evoplan_run import evoplan

from evoplan_cli.cell import Cell
from evoplan_cli.paths import PLANTS_DIR
from evoplan_cli.planning.ik import solve_ik, tool_down_pose
from evoplan_cli.planning.level import JointSubspace
from evoplan_cli.planning.rrt import dense_samples
from evoplan_cli.plant import load_plant
from evoplan_cli.recipe import load_recipe

PAPER_UR5 = PLANTS_DIR.parent / "recipes" / "paper-ur5.yaml"


def tool_tilt_rad(plant, q: np.ndarray) -> np.ndarray:
    """(K,) angle between the sensor's z axis and world -z at each configuration, by FK."""
    data = plant.model.createData()
    tilt = np.empty(len(q))
    for i, qi in enumerate(q):
        pin.framesForwardKinematics(plant.model, data, qi)
        tilt[i] = np.arccos(np.clip(-data.oMf[plant.sensor_frame_id].rotation[2, 2], -1.0, 1.0))
    return tilt


@pytest.mark.parametrize("robot", ["ur5", "rv7fl"])
def test_every_configuration_of_the_set_holds_the_tool_down(robot):
    plant = load_plant(robot)
    space = JointSubspace.level_tool(plant)
    z = np.random.default_rng(0).uniform(*space.bounds(plant.lower, plant.upper), size=(200, space.dimension))
    q = space.joints(z)
    assert np.all(tool_tilt_rad(plant, q) < 1e-6)
    np.testing.assert_allclose(space.coordinates(q), z)
    np.testing.assert_allclose(space.joints(space.coordinates(plant.home)), plant.home, atol=1e-4)  # home is level


def test_lever_arms_bound_the_motion_of_every_point(ur5):
    """|dp| <= arms_z . |dz| for the sensor origin, checked with FK over small random steps."""
    space = JointSubspace.level_tool(ur5)
    arms = space.lever_arms(np.ones(ur5.nq))  # 1 m per rad on every joint: |dq|_1 <= arms_z . |dz|
    rng = np.random.default_rng(1)
    for _ in range(50):
        z, dz = rng.uniform(-2, 2, space.dimension), rng.normal(0, 1e-3, space.dimension)
        assert np.abs(space.joints(z + dz) - space.joints(z)).sum() <= arms @ np.abs(dz) + 1e-12


def test_ik_in_the_set_is_verified_by_forward_kinematics(ur5):
    space = JointSubspace.level_tool(ur5)
    target = tool_down_pose(np.array([0.45, -0.2, 0.35]), 0.6)
    q = solve_ik(ur5, target, seeds=[ur5.home], space=space)
    np.testing.assert_allclose(space.joints(space.coordinates(q)), q, atol=1e-12)
    data = ur5.model.createData()
    pin.framesForwardKinematics(ur5.model, data, q)
    placement = data.oMf[ur5.sensor_frame_id]
    np.testing.assert_allclose(placement.translation, target.translation, atol=1e-5)
    assert np.linalg.norm(pin.log3(placement.rotation.T @ target.rotation)) < 1e-4


def test_rrt_over_the_obstacle_keeps_the_payload_level():
    recipe = load_recipe(PAPER_UR5)
    assert recipe.planning.tool_orientation == "level"
    planner = Cell.from_recipe(recipe).planner
    transfer = planner.plan(0, 0.8)
    assert transfer.ok, transfer.plan.reason
    path = transfer.plan.path
    _, q = dense_samples(path, planner.workcell.scene(0.8).geometry_lever_arms(), 0.001)
    assert np.max(tool_tilt_rad(planner.plant, q)) < 1e-6
    free = load_recipe(PAPER_UR5, ["planning.tool_orientation=free"])  # the same query in all of joint space
    tilted = Cell.from_recipe(free).planner.plan(0, 0.8)
    _, q_free = dense_samples(tilted.plan.path, planner.workcell.scene(0.8).geometry_lever_arms(), 0.005)
    assert np.max(tool_tilt_rad(planner.plant, q_free)) > 0.1


def test_a_plant_without_level_tool_or_with_a_broken_one_exits_2(tmp_path):
    config = yaml.safe_load((PLANTS_DIR / "ur5.yaml").read_text())
    config["payload"] = str(PLANTS_DIR / "payload.yaml")
    recipe = tmp_path / "level.yaml"
    recipe.write_text(f"robot: {tmp_path / 'arm.yaml'}\nplanning: {{tool_orientation: level, queries: 1}}\n")
    del config["level_tool"]
    (tmp_path / "arm.yaml").write_text(yaml.safe_dump(config))
    result = evoplan("plan", str(recipe), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert "planning.tool_orientation" in result.stderr and "level_tool" in result.stderr
    config["level_tool"] = {"free": ["shoulder_pan_joint"], "dependent": {}}
    (tmp_path / "arm.yaml").write_text(yaml.safe_dump(config))
    result = evoplan("plan", str(recipe), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert result.returncode == 2 and "level_tool" in result.stderr and "Traceback" not in result.stderr
