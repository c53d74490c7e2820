"""Level-tool planning: the plant's level_tool set keeps the sensor's z axis pointing down.

Checked by forward kinematics, never by the set's own formula: random coordinates of the set, IK
solutions in it, and a planned RRT path re-sampled densely along its spline.
"""

from __future__ import annotations

import coal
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
from evoplan_cli.planning.scene import build_scene
from evoplan_cli.plant import Plant, load_plant
from evoplan_cli.recipe import SceneSection, load_recipe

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


def extreme_points(shape: coal.CollisionGeometry) -> np.ndarray:
    """(n, 3) m, shape frame: points whose convex hull contains ``shape``. A rigid motion moves a point p by
    (R - I) p + t, convex in p, so the farthest moved point of the shape is one of these."""
    if isinstance(shape, coal.BVHModelBase):
        return np.asarray(shape.vertices())  # every triangle lies in the hull of the mesh's vertices
    if isinstance(shape, coal.Box):
        return np.array(np.meshgrid(*[[-h, h] for h in shape.halfSide])).reshape(3, -1).T
    if isinstance(shape, coal.Cylinder):  # both rims as 64-gons circumscribing the circles
        angle = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
        rim = shape.radius / np.cos(np.pi / 64) * np.c_[np.cos(angle), np.sin(angle)]
        return np.vstack([np.c_[rim, np.full(64, z)] for z in (-shape.halfLength, shape.halfLength)])
    raise TypeError(f"no extreme points for {type(shape).__name__}")


class RobotPoints:
    """World positions (m) of the extreme points of every robot and payload geometry of a scene, by FK."""

    def __init__(self, scene) -> None:
        self.scene = scene
        self.objects = [
            (i, extreme_points(obj.geometry))
            for i, obj in enumerate(scene.geometry_model.geometryObjects)
            if obj.name not in scene.environment
        ]
        self.data, self.geometry_data = scene.plant.model.createData(), scene.geometry_model.createData()

    def __call__(self, q: np.ndarray) -> np.ndarray:
        model = self.scene.plant.model
        pin.updateGeometryPlacements(model, self.data, self.scene.geometry_model, self.geometry_data, q)
        placements = self.geometry_data.oMg
        return np.vstack([p @ placements[i].rotation.T + placements[i].translation for i, p in self.objects])


def largest_motion(points: RobotPoints, q: np.ndarray, dq: np.ndarray) -> float:
    """The farthest any robot or payload point moves (m) from q to q + dq (rad)."""
    return float(np.linalg.norm(points(q + dq) - points(q), axis=1).max())


#: The bound's slack per joint (bound / the farthest a point moves for a step of that joint alone, over random
#: configurations), measured 1.3 (shoulder lift) to 4.6 (wrist 3: the payload lies along its axis, the bound
#: takes its distance from the joint's origin).
LEVER_ARM_SLACK = 5.0


def oversized(plant: Plant) -> Plant:
    """The plant with a payload far bigger than the paper's (0.5 m strut, 0.4 m wide object): it sticks out
    beyond the wrist's meshes, so the bound must cover the payload's own extent."""
    payload = plant.payload_config
    plant.payload_config = payload.model_copy(
        update={
            "strut": payload.strut.model_copy(update={"length_m": 0.5}),
            "object": payload.object.model_copy(update={"diameter_m": 0.4, "height_m": 0.3}),
        }
    )
    return plant


def scene_points(payload: str) -> tuple[Plant, np.ndarray, RobotPoints]:
    """The UR5 with the paper's or the oversized payload, its scene's lever arms (m/rad) and its points."""
    plant = load_plant("ur5") if payload == "paper" else oversized(load_plant("ur5"))
    scene = build_scene(plant, SceneSection(), 0.0)
    return plant, scene.geometry_lever_arms(), RobotPoints(scene)


@pytest.mark.parametrize("payload", ["paper", "oversized"])
def test_lever_arms_bound_the_motion_of_every_mesh_point(payload):
    """The dense re-check's bound (scene.geometry_lever_arms): no vertex of the URDF meshes or point of the
    payload moves farther than ``arms . |dq|`` for random joint steps (1 mrad to 1 rad, all joints; one joint
    alone), checked by forward kinematics of the geometry placements; also in the level-tool coordinates
    with their arms |B|^T arms (the RRT's motion resolution)."""
    plant, arms, points = scene_points(payload)
    rng = np.random.default_rng(2)
    for _ in range(100):
        q, dq = rng.uniform(plant.lower, plant.upper), rng.normal(0.0, 10 ** rng.uniform(-3, 0), plant.nq)
        assert largest_motion(points, q, dq) <= arms @ np.abs(dq) * (1 + 1e-9)
    for joint, dq in enumerate(0.3 * np.eye(plant.nq)):
        for _ in range(10):
            assert largest_motion(points, rng.uniform(plant.lower, plant.upper), dq) <= arms[joint] * 0.3 * (1 + 1e-9)
    space = JointSubspace.level_tool(plant)
    level_arms = space.lever_arms(arms)
    steps = [*rng.normal(0.0, 0.1, (50, space.dimension)), *np.repeat(0.3 * np.eye(space.dimension), 10, axis=0)]
    for dz in steps:  # all coordinates, then each alone
        z = rng.uniform(*space.bounds(plant.lower, plant.upper))
        motion = largest_motion(points, space.joints(z), space.joints(z + dz) - space.joints(z))
        assert motion <= level_arms @ np.abs(dz) * (1 + 1e-9)


def test_lever_arms_are_not_loose_for_the_paper_payload():
    """For each joint alone the bound is at most LEVER_ARM_SLACK times the farthest motion of any point, over
    random configurations (so the dense re-check does not sample needlessly fine)."""
    plant, arms, points = scene_points("paper")
    rng = np.random.default_rng(3)
    for joint, dq in enumerate(1e-3 * np.eye(plant.nq)):
        farthest = max(largest_motion(points, rng.uniform(plant.lower, plant.upper), dq) for _ in range(20))
        assert arms[joint] * 1e-3 <= LEVER_ARM_SLACK * farthest, plant.joint_names[joint]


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
