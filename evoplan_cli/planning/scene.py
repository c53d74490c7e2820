"""The work cell of paper Fig. 5 as coal shapes, and a fast collision check through Pinocchio.

World = robot base frame, z up, floor at z = 0. The environment is four boxes fixed to the world:
the floor, a pallet (start side), a conveyor (goal side) and one obstacle between them standing on the
floor. The robot's geometry is its URDF collision meshes plus the payload (strut and cylinder,
paper III-D) attached to the flange joint at the sensor frame.

Collision pairs (checked by coal through ``pin.computeCollisions``):

- robot or payload vs environment, except pairs fixed to the same body (base link vs floor);
- robot vs robot (payload included) when the two bodies are not adjacent in the kinematic tree
  (neither the same joint nor parent and child): adjacent links touch at their joint by design.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from evoplan_cli.plant.model import Plant
from evoplan_cli.recipe import Box, SceneSection

FLOOR_THICKNESS_M = 0.1
FLOOR_HALF_WIDTH_M = 3.0
STRUT, OBJECT = "payload_strut", "payload_object"
CERTIFYING_MARGINS_M = (0.02, 0.005)  # the certifying scenes' growth beyond the planning scene's, m (measured)


def payload_geometries(plant: Plant) -> list[pin.GeometryObject]:
    """Strut and cylinder as coal cylinders along +z of the sensor frame, on the flange joint."""
    cfg = plant.payload_config
    sensor = plant.model.frames[plant.sensor_frame_id]
    strut_length, strut_radius = cfg.strut.length_m, 0.5 * cfg.strut.diameter_m
    object_height, object_radius = cfg.object.height_m, 0.5 * cfg.object.diameter_m
    shapes = (
        (STRUT, coal.Cylinder(strut_radius, strut_length), 0.5 * strut_length),
        (OBJECT, coal.Cylinder(object_radius, object_height), cfg.object_centre_m),
    )
    return [
        pin.GeometryObject(
            name,
            sensor.parentJoint,
            plant.sensor_frame_id,
            sensor.placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, z_centre])),
            shape,
        )
        for name, shape, z_centre in shapes
    ]


def robot_geometry(plant: Plant, convex: bool = False) -> pin.GeometryModel:
    """Arm collision meshes (URDF) plus the payload; load once, :func:`build_scene` copies it.

    ``convex=True`` replaces each mesh by its convex hull (qhull through coal): a superset of the
    mesh, so a state free for the hulls is free for the meshes, and about twice as fast to check.
    """
    geometry = plant.build_collision_model()
    if convex:
        for obj in geometry.geometryObjects:
            if isinstance(obj.geometry, coal.BVHModelBase):
                obj.geometry.buildConvexHull(True, "Qt")
                obj.geometry = obj.geometry.convex
    for obj in payload_geometries(plant):
        geometry.addGeometryObject(obj)
    return geometry


def _box_object(name: str, box: Box) -> pin.GeometryObject:
    """A box fixed to the world (joint 0, frame 0)."""
    return pin.GeometryObject(name, 0, 0, pin.SE3(np.eye(3), np.array(box.center_m)), coal.Box(*box.size_m))


def environment_boxes(config: SceneSection, obstacle_height_m: float) -> dict[str, Box]:
    """The cell's boxes (world frame) for one obstacle height; a zero-height obstacle is left out."""
    boxes = {
        "floor": Box(
            center_m=(0.0, 0.0, -0.5 * FLOOR_THICKNESS_M),
            size_m=(2 * FLOOR_HALF_WIDTH_M, 2 * FLOOR_HALF_WIDTH_M, FLOOR_THICKNESS_M),
        ),
        "pallet": config.pallet,
        "conveyor": config.conveyor,
    }
    if obstacle_height_m > 0:
        (x, y), (sx, sy) = config.obstacle_center_xy_m, config.obstacle_size_xy_m
        boxes["obstacle"] = Box(center_m=(x, y, 0.5 * obstacle_height_m), size_m=(sx, sy, obstacle_height_m))
    return boxes


def adjacent(model: pin.Model, joint_a: int, joint_b: int) -> bool:
    """Same joint, or parent and child in the kinematic tree."""
    return joint_a == joint_b or model.parents[joint_a] == joint_b or model.parents[joint_b] == joint_a


@dataclass
class Scene:
    """One planning scene: robot + payload + environment, with preallocated Pinocchio/coal data.

    ``is_valid(q)`` is the planner's state validity: True when no collision pair touches. It runs
    through a dynamic-AABB-tree broad phase (coal), which skips pairs whose bounding boxes are apart
    and halves the cost against checking every pair (about 25 us against 45 us for the UR5 meshes).
    """

    plant: Plant
    geometry_model: pin.GeometryModel
    geometry_data: pin.GeometryData
    data: pin.Data
    broad_phase: pin.BroadPhaseManager_DynamicAABBTreeCollisionManager
    obstacle_height_m: float
    environment: tuple[str, ...]
    pair_margins_m: np.ndarray  # (pairs,) m: a pair collides when its distance is below this (:func:`build_scene`)

    def is_valid(self, q: np.ndarray) -> bool:
        """Collision-free at q (rad); stops at the first colliding pair."""
        return not pin.computeCollisions(self.plant.model, self.data, self.broad_phase, q, True)

    def colliding_pairs(self, q: np.ndarray) -> list[tuple[str, str]]:
        """Names of every colliding pair at q (for failure reasons and tests)."""
        pin.computeCollisions(self.plant.model, self.data, self.geometry_model, self.geometry_data, q, False)
        names = [g.name for g in self.geometry_model.geometryObjects]
        return [
            (names[pair.first], names[pair.second])
            for pair, result in zip(self.geometry_model.collisionPairs, self.geometry_data.collisionResults)
            if result.isCollision()
        ]

    def pair_distances(self, q: np.ndarray) -> np.ndarray:
        """(pairs,) m: the distance of every collision pair at q (coal; <= 0 when they touch)."""
        pin.computeDistances(self.plant.model, self.data, self.geometry_model, self.geometry_data, q)
        return np.array([result.min_distance for result in self.geometry_data.distanceResults])

    def pair_lever_arms(self) -> np.ndarray:
        """(pairs, nq) m/rad: for each collision pair, a bound on how much its distance changes for a joint
        step, |d distance| <= arms . |dq|.

        Joints that move both bodies rigidly (their common support) leave the distance unchanged; every
        other joint j moves a body X it supports by at most |dq_j| times the distance from joint j's origin
        to X's farthest point (joint offsets down the tree plus X's radius about its own joint, as in
        :meth:`geometry_lever_arms`). Environment bodies do not move.
        """
        model, objects = self.plant.model, self.geometry_model.geometryObjects
        radius = []
        for obj in objects:
            obj.geometry.computeLocalAABB()
            box = obj.geometry.aabb_local
            corner = np.maximum(np.abs(box.min_), np.abs(box.max_))
            radius.append(np.linalg.norm(obj.placement.translation) + np.linalg.norm(corner))
        reach = np.zeros((len(objects), model.nq))  # per body: joint j's lever on it, 0 off its support
        for n, obj in enumerate(objects):
            if obj.name in self.environment:
                continue
            path, k = radius[n], obj.parentJoint
            while k > 0:
                reach[n, model.joints[k].idx_q] = path
                path += np.linalg.norm(model.jointPlacements[k].translation)
                k = model.parents[k]
        arms = np.empty((len(self.geometry_model.collisionPairs), model.nq))
        for i, pair in enumerate(self.geometry_model.collisionPairs):
            a, b = reach[pair.first], reach[pair.second]
            common = (a > 0) & (b > 0)
            arms[i] = np.where(common, 0.0, a + b)
        return arms

    def geometry_lever_arms(self) -> np.ndarray:
        """(nq,) m: for each joint, an upper bound on the distance from its axis to any robot or payload point.

        Triangle inequality along the tree: the joint offsets from joint i down to a body, plus the
        body's geometry radius about its joint (placement offset + farthest corner of its local AABB).
        A joint step dq then moves no robot point more than ``lever_arms @ |dq|`` (m).
        """
        model = self.plant.model
        reach = np.zeros(model.njoints)  # farthest geometry point from each joint's origin, own body only
        for obj in self.geometry_model.geometryObjects:
            if obj.name in self.environment:
                continue
            obj.geometry.computeLocalAABB()
            box = obj.geometry.aabb_local
            corner = np.maximum(np.abs(box.min_), np.abs(box.max_))
            radius = np.linalg.norm(obj.placement.translation) + np.linalg.norm(corner)
            reach[obj.parentJoint] = max(reach[obj.parentJoint], radius)
        arms = np.zeros(model.nq)
        for i in range(1, model.njoints):
            for j in model.subtrees[i]:
                path, k = 0.0, j
                while k != i:
                    path += np.linalg.norm(model.jointPlacements[k].translation)
                    k = model.parents[k]
                arms[model.joints[i].idx_q] = max(arms[model.joints[i].idx_q], path + reach[j])
        return arms


def build_scene(
    plant: Plant,
    config: SceneSection,
    obstacle_height_m: float,
    robot: pin.GeometryModel | None = None,
    margin_m: float = 0.0,
    extra_m: np.ndarray | None = None,
) -> Scene:
    """The cell with an obstacle of ``obstacle_height_m`` (m); ``robot`` from :func:`robot_geometry`
    (the meshes are loaded if None).

    ``margin_m`` grows every robot and payload body: a pair counts as colliding when its distance is
    below ``margin_m`` (against the environment) or ``2 margin_m`` (two robot bodies, both may
    move). If no robot point moves more than ``2 margin_m`` between two checked states, every state
    in between is then collision-free. ``extra_m`` (bodies x bodies, m, by geometry index: the robot's,
    then the boxes of :func:`environment_boxes` in order) adds to each pair's margin (the certifying
    scenes, :meth:`Workcell.certifying_scenes`).
    """
    geometry = (robot if robot is not None else robot_geometry(plant)).copy()
    robot_ids = list(range(geometry.ngeoms))
    boxes = environment_boxes(config, obstacle_height_m)
    env_ids = [geometry.addGeometryObject(_box_object(name, box)) for name, box in boxes.items()]
    objects = geometry.geometryObjects
    for n, a in enumerate(robot_ids):
        for b in robot_ids[n + 1 :]:
            if not adjacent(plant.model, objects[a].parentJoint, objects[b].parentJoint):
                geometry.addCollisionPair(pin.CollisionPair(a, b))
        for e in env_ids:
            if objects[a].parentJoint != objects[e].parentJoint:
                geometry.addCollisionPair(pin.CollisionPair(a, e))
    geometry_data = geometry.createData()
    is_environment = np.zeros(geometry.ngeoms, dtype=bool)
    is_environment[env_ids] = True
    touches_environment = is_environment[:, None] | is_environment[None, :]
    margins = np.where(touches_environment, margin_m, 2.0 * margin_m) + (0.0 if extra_m is None else extra_m)
    if margins.any():
        geometry_data.setSecurityMargins(geometry, margins)
    data = plant.model.createData()
    return Scene(
        plant=plant,
        geometry_model=geometry,
        geometry_data=geometry_data,
        data=data,
        broad_phase=pin.BroadPhaseManager_DynamicAABBTreeCollisionManager(plant.model, geometry, geometry_data),
        obstacle_height_m=float(obstacle_height_m),
        environment=tuple(boxes),
        pair_margins_m=np.array([request.security_margin for request in geometry_data.collisionRequests]),
    )


class Workcell:
    """The cell's two collision models, loaded once, and the scenes built from them per obstacle height.

    ``scene(h)``: the exact URDF meshes, for verification; ``planning_scene(h)``: convex hulls grown
    by ``margin_m``, the conservative model the planner checks (free there implies free in ``scene``);
    ``certifying_scenes(h)``: the same hulls grown further, whose free states prove their neighbours free.
    A check costs about 25 us on the meshes and 11 us on the grown hulls (coal's security margins
    on mesh-mesh pairs would cost 80 us).
    """

    def __init__(self, plant: Plant, config: SceneSection, margin_m: float) -> None:
        self.plant, self.config, self.margin_m = plant, config, margin_m
        self.meshes = robot_geometry(plant)
        self.hulls = robot_geometry(plant, convex=True)
        self.certifying_extra_m = [self._certifying_extra_margins(extra) for extra in CERTIFYING_MARGINS_M]

    def _certifying_extra_margins(self, extra_m: float) -> np.ndarray:
        """(bodies x bodies) m, by geometry index of a scene with the obstacle: a certifying scene's extra
        margin of each pair, ``extra_m``, or half the pair's spare clearance at home if less for the
        pairs whose clearance the obstacle does not set (some bodies, such as the base and the upper arm
        or the shoulder and the floor, are always about two centimetres apart: a larger margin would
        never certify anything)."""
        planning, clearance = self.planning_scene(0.0), self.clearance_scene(0.0)  # no obstacle: its last box
        spare = 0.5 * (clearance.pair_distances(self.plant.home) - planning.pair_margins_m)
        n = planning.geometry_model.ngeoms
        extra = np.full((n + 1, n + 1), extra_m)
        for pair, room in zip(planning.geometry_model.collisionPairs, spare):
            extra[pair.first, pair.second] = np.clip(room, 0.0, extra_m)
        return extra

    def scene(self, obstacle_height_m: float) -> Scene:
        return build_scene(self.plant, self.config, obstacle_height_m, self.meshes)

    def clearance_scene(self, obstacle_height_m: float) -> Scene:
        """The convex hulls without margin: their pair distances are lower bounds of the meshes'."""
        return build_scene(self.plant, self.config, obstacle_height_m, self.hulls)

    def planning_scene(self, obstacle_height_m: float) -> Scene:
        return build_scene(self.plant, self.config, obstacle_height_m, self.hulls, self.margin_m)

    def certifying_scenes(self, obstacle_height_m: float) -> list[Scene]:
        """The planning scene with larger margins (:data:`CERTIFYING_MARGINS_M`, coarsest first, see
        :meth:`_certifying_extra_margins`): a state free there proves the states around it free in the
        planning scene (``planning.rrt.CertifiedMotionValidator``)."""
        n = self.hulls.ngeoms + len(environment_boxes(self.config, obstacle_height_m))
        return [
            build_scene(self.plant, self.config, obstacle_height_m, self.hulls, self.margin_m, extra[:n, :n])
            for extra in self.certifying_extra_m
        ]
