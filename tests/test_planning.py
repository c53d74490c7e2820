"""Planning stage: scene collisions, IK, RRT paths, timing limits, failures, the meander, Parquet I/O.

Every result is re-checked by an independent computation: forward kinematics for IK, a dense
re-sampling of the spline (tool steps <= 1 mm) for the paths, finite differences of the sampled
trajectory for the limits and for the meander's payload acceleration.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import coal
import numpy as np
import pandas as pd
import pinocchio as pin
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from evoplan_run import evoplan

from evoplan_cli.cell import Cell
from evoplan_cli.data import io as data_io
from evoplan_cli.data import read_meta, write_table
from evoplan_cli.planning.ik import IKError, solve_ik, tool_down_pose
from evoplan_cli.planning.meander import meander_points, meander_waypoints
from evoplan_cli.planning.rrt import verified_spline
from evoplan_cli.planning.scene import OBJECT, STRUT, adjacent
from evoplan_cli.plant import load_plant, strut_wrench
from evoplan_cli.recipe import load_recipe
from evoplan_cli.timing.path import JointPath

QUICKSTART = Path(__file__).resolve().parent.parent / "recipes" / "quickstart.yaml"
LIMIT_TOLERANCE = 0.02  # time parameterization holds the limits on its grid; 2 % between grid points


@pytest.fixture(scope="module")
def recipe():
    return load_recipe(QUICKSTART)


@pytest.fixture(scope="module")
def planner(recipe):
    return Cell.from_recipe(recipe).planner


@pytest.fixture(scope="module")
def transfers(planner):
    """Two queries: a low obstacle (path over it) and a tall one (path around it)."""
    return [planner.plan(0, 0.3), planner.plan(1, 0.95)]


def sensor_positions(plant, q: np.ndarray) -> np.ndarray:
    data = plant.model.createData()
    out = np.empty((len(q), 3))
    for i, qi in enumerate(q):
        pin.framesForwardKinematics(plant.model, data, qi)
        out[i] = data.oMf[plant.sensor_frame_id].translation
    return out


# --- scene -------------------------------------------------------------------------------------


def test_home_is_free_and_pairs_follow_the_kinematic_tree(planner):
    scene = planner.workcell.scene(0.0)
    plant, geometry = planner.plant, scene.geometry_model
    assert scene.is_valid(plant.home) and planner.workcell.planning_scene(0.0).is_valid(plant.home)
    names = [g.name for g in geometry.geometryObjects]
    pairs = {(names[p.first], names[p.second]) for p in geometry.collisionPairs}
    pairs |= {(b, a) for a, b in pairs}
    joint = {g.name: g.parentJoint for g in geometry.geometryObjects}
    robot = [n for n in names if n not in scene.environment]
    for a in robot:
        for b in robot:
            if a < b:
                assert ((a, b) in pairs) == (not adjacent(plant.model, joint[a], joint[b])), (a, b)
    assert ("base_link_0", "floor") not in pairs
    for body in (STRUT, OBJECT):
        assert {(body, env) for env in scene.environment} <= pairs
        assert (body, "forearm_link_0") in pairs  # the payload can hit the arm itself


def obstacle_threshold(planner) -> float:
    """The obstacle height from which it touches the arm at home: the lowest mesh vertex above the
    obstacle's footprint (world coordinates from the geometry placements)."""
    plant, scene = planner.plant, planner.workcell.scene(0.0)
    pin.updateGeometryPlacements(
        plant.model, plant.model.createData(), scene.geometry_model, scene.geometry_data, plant.home
    )
    (x0, y0), (sx, sy) = planner.recipe.scene.obstacle_center_xy_m, planner.recipe.scene.obstacle_size_xy_m
    lowest = np.inf
    for obj, placement in zip(scene.geometry_model.geometryObjects, scene.geometry_data.oMg):
        if isinstance(obj.geometry, coal.BVHModelBase):
            world = np.array(obj.geometry.vertices()) @ placement.rotation.T + placement.translation
            above = (np.abs(world[:, 0] - x0) <= sx / 2) & (np.abs(world[:, 1] - y0) <= sy / 2)
            lowest = min(lowest, world[above, 2].min(initial=np.inf))
    return lowest


def test_obstacle_height_decides_a_collision(planner):
    """At home the forearm reaches over the obstacle's footprint: free 1 mm below the lowest vertex
    there, in collision 1 mm above."""
    lowest = obstacle_threshold(planner)
    assert 0.3 < lowest < 0.6
    assert planner.workcell.scene(lowest - 1e-3).is_valid(planner.plant.home)
    assert not planner.workcell.scene(lowest + 1e-3).is_valid(planner.plant.home)


# --- IK ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "position, yaw", [((0.40, 0.45, 0.30), 0.0), ((0.55, -0.2, 0.2), 0.7), ((0.3, 0.1, 0.6), -2.0)]
)
def test_ik_is_verified_by_forward_kinematics(position, yaw):
    plant = load_plant("ur5")
    q = solve_ik(plant, tool_down_pose(np.array(position), yaw), seeds=[plant.home])
    data = plant.model.createData()
    pin.forwardKinematics(plant.model, data, q)
    placement = data.oMi[plant.flange_joint_id] * plant.model.frames[plant.sensor_frame_id].placement
    assert np.allclose(placement.translation, position, atol=1e-5)
    z_axis, x_axis = placement.rotation[:, 2], placement.rotation[:, 0]
    assert np.allclose(z_axis, [0.0, 0.0, -1.0], atol=1e-5)  # tool down
    assert np.allclose(x_axis, [np.cos(yaw), np.sin(yaw), 0.0], atol=1e-5)
    assert plant.within_limits(q)


def test_ik_reports_an_unreachable_point():
    plant = load_plant("ur5")
    with pytest.raises(IKError, match="no solution"):
        solve_ik(plant, tool_down_pose(np.array([2.0, 0.0, 0.3])), seeds=[plant.home], restarts=5)


# --- RRT paths and their timing ----------------------------------------------------------------


def densely_free(scene, path, lower, upper) -> bool:
    """Re-sample ``path`` until the tool (sensor origin) moves <= 1 mm between samples, and check
    every sample for collisions (exact meshes) and joint limits."""
    plant = scene.plant
    s = np.linspace(0.0, path.length, 2001)
    while True:
        q = path.evaluate(s)[0]
        step = np.linalg.norm(np.diff(sensor_positions(plant, q), axis=0), axis=1).max()
        if step <= 1e-3:
            break
        s = np.linspace(0.0, path.length, int(len(s) * step / 1e-3 * 1.2))
    inside = np.all(q >= lower) and np.all(q <= upper) and all(plant.within_limits(qi) for qi in q)
    return inside and all(scene.is_valid(qi) for qi in q)


def test_paths_are_collision_free_on_a_dense_recheck(planner, transfers):
    for transfer in transfers:
        assert transfer.ok, transfer.plan.reason
        scene = planner.workcell.scene(transfer.obstacle_height_m)
        assert densely_free(scene, transfer.plan.path, planner.lower, planner.upper)


def test_a_spline_that_cuts_into_the_obstacle_is_refined(planner):
    """Lower the arm beside the obstacle, then swing it over the obstacle, 3 mm above its top at home:
    the polyline is free but the spline through its three points dips into the obstacle; the
    refinement inserts polyline midpoints until the spline is free."""
    plant = planner.plant
    height = obstacle_threshold(planner) - 3e-3
    scene = planner.workcell.scene(height)
    beside = plant.home + np.array([0.8, 0.0, 0.0, 0.0, 0.0, 0.0])
    raised = beside - np.array([0.0, 0.3, 0.0, 0.0, 0.0, 0.0])
    polyline = np.array([raised, beside, plant.home])
    segments = np.linspace(0.0, 1.0, 1000)[:, None, None]
    straight = (polyline[:-1] + segments * np.diff(polyline, axis=0)).reshape(-1, plant.nq)
    assert all(scene.is_valid(q) for q in straight)
    assert not densely_free(scene, JointPath(polyline), planner.lower, planner.upper)
    path, _ = verified_spline(scene, polyline, 1e-3, planner.lower, planner.upper)
    assert path is not None and len(path.waypoints) > len(polyline)
    assert all(any(np.array_equal(w, p) for p in path.waypoints) for w in polyline)
    assert densely_free(scene, path, planner.lower, planner.upper)


def test_tall_obstacle_changes_the_path(transfers):
    low, tall = transfers
    assert tall.plan.path.length > low.plan.path.length


def test_trajectory_respects_limits_and_is_continuous(planner, transfers):
    plant = planner.plant
    v_max, a_max = plant.velocity_limit, plant.acceleration_limit
    dt = 2e-4
    for transfer in transfers:
        trajectory = transfer.trajectory
        t = np.arange(0.0, trajectory.duration, dt)
        q, qd, qdd = trajectory.sample(t)
        assert np.all(np.abs(qd) <= v_max * (1 + LIMIT_TOLERANCE))
        assert np.all(np.abs(qdd) <= a_max * (1 + LIMIT_TOLERANCE))
        # continuity of q and qd, from the samples alone: steps bounded by the limits times dt
        assert np.all(np.abs(np.diff(q, axis=0)) <= v_max * dt * (1 + LIMIT_TOLERANCE) + 1e-12)
        assert np.all(np.abs(np.diff(qd, axis=0)) <= a_max * dt * (1 + LIMIT_TOLERANCE) + 1e-12)
        # velocity is the derivative of position (finite differences)
        assert np.allclose(np.diff(q, axis=0) / dt, 0.5 * (qd[1:] + qd[:-1]), atol=a_max.max() * dt)
        times, wq, wqd, _ = trajectory.waypoints()
        assert np.allclose(wq, transfer.plan.path.waypoints)
        assert np.allclose(wqd[[0, -1]], 0.0) and times[0] == 0.0
        start, goal = sensor_positions(plant, wq[[0, -1]])
        assert np.allclose(start, transfer.start_m, atol=1e-5) and np.allclose(goal, transfer.goal_m, atol=1e-5)


def test_same_seed_same_waypoints(planner, recipe):
    again = Cell.from_recipe(recipe).planner.plan(0, 0.3)
    first = planner.plan(0, 0.3)
    assert np.array_equal(first.plan.path.waypoints, again.plan.path.waypoints)


def test_blocked_goal_is_a_failed_row_and_the_cli_exits_0(tmp_path):
    """An obstacle over the conveyor, taller than the arm can reach: the goal has no collision-free
    IK, so the query is a failed row with a reason; the command still succeeds and writes it."""
    overrides = [
        "planning.queries=1",
        "scene.obstacle_height_m=[2.0,2.0]",
        "scene.obstacle_center_xy_m=[0.40,-0.45]",
        "scene.obstacle_size_xy_m=[0.4,0.4]",
    ]
    sets = [arg for override in overrides for arg in ("--set", override)]
    result = evoplan("plan", str(QUICKSTART), "--out", str(tmp_path), *sets, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "1 failed" in result.stdout
    assert "leaked" not in result.stderr  # nanobind reports OMPL objects alive at exit
    plans = pd.read_parquet(tmp_path / "plans.parquet")
    assert list(plans.status) == ["failed"] and plans.reason[0].startswith("goal:")
    assert plans.obstacle_height_m[0] == 2.0 and plans.n_waypoints[0] == 0
    assert len(pd.read_parquet(tmp_path / "trajectories.parquet")) == 0
    meta = read_meta(tmp_path)
    assert meta["recipe"]["planning"]["queries"] == 1 and meta["code_version"]


def test_planner_safety_net_is_a_failed_record():
    recipe = load_recipe(QUICKSTART, ["planning.time_limit_s=0.001"])
    transfer = Cell.from_recipe(recipe).planner.plan(0, 0.95)  # the tall obstacle needs > 10 ms of RRTConnect
    assert not transfer.ok and transfer.trajectory is None
    assert transfer.plan.reason.startswith("no path: stopped by the 0.001 s wall-clock safety net after ")
    assert transfer.row()["status"] == "failed" and np.isnan(transfer.row()["duration_s"])


def slowed_planning_scenes(monkeypatch: pytest.MonkeyPatch, planner, delay_s: float) -> None:
    """Make every collision check of ``planner``'s planning and certifying scenes ``delay_s`` slower (a
    loaded machine)."""

    def slow(scene):
        exact = scene.is_valid

        def is_valid(q: np.ndarray) -> bool:
            time.sleep(delay_s)
            return exact(q)

        scene.is_valid = is_valid
        return scene

    planning_scene, certifying_scenes = planner.workcell.planning_scene, planner.workcell.certifying_scenes
    monkeypatch.setattr(planner.workcell, "planning_scene", lambda height: slow(planning_scene(height)))
    monkeypatch.setattr(
        planner.workcell, "certifying_scenes", lambda height: list(map(slow, certifying_scenes(height)))
    )


def test_a_slow_machine_plans_the_same_path(planner, transfers, monkeypatch):
    """Checks slowed so that the solve takes over 1 s (a wall-clock limit of 1 s, quickstart's before the
    check budget, would have stopped it): the path is the same to the bit."""
    fast = transfers[0].plan
    slowed_planning_scenes(monkeypatch, planner, 1.2 / fast.state_checks)
    slow = planner.plan(0, 0.3).plan
    assert slow.solve_time_s > 1.0  # the sleeps alone take about 1.2 s
    assert slow.state_checks == fast.state_checks
    assert np.array_equal(slow.path.waypoints, fast.path.waypoints)


def test_the_check_budget_stops_a_query_at_the_same_count_at_any_speed(monkeypatch):
    planner = Cell.from_recipe(load_recipe(QUICKSTART, ["planning.max_checks=300"])).planner
    fast = planner.plan(1, 0.95)  # the tall obstacle needs about 1300 checks
    slowed_planning_scenes(monkeypatch, planner, 1.2 / fast.plan.state_checks)
    slow = planner.plan(1, 0.95)
    assert not fast.ok and fast.plan.reason.startswith("no path within 300 state checks")
    assert slow.plan.reason == fast.plan.reason and slow.plan.state_checks == fast.plan.state_checks >= 300
    assert slow.plan.solve_time_s > 1.0  # the sleeps alone take about 1.2 s


# --- evaluation meander ------------------------------------------------------------------------


def test_meander_follows_its_points_on_one_branch(recipe):
    plant = load_plant("ur5")
    waypoints = meander_waypoints(plant, recipe.evaluation_path)
    assert np.allclose(sensor_positions(plant, waypoints), meander_points(recipe.evaluation_path), atol=1e-5)
    assert np.abs(np.diff(waypoints, axis=0)).max() < 1.0  # no branch flip between neighbours


def test_meander_payload_acceleration_and_strut_force(recipe):
    """Peak horizontal acceleration of the payload's centre of mass per sensor axis, from finite
    differences of its FK position on the 1 kHz samples (independent of the timing's qdd)."""
    plant = load_plant("ur5")
    trajectory = Cell.from_recipe(recipe).meander.original()
    dt = 1e-3
    q, qd, qdd = trajectory.sample(np.arange(0.0, trajectory.duration, dt))
    data = plant.model.createData()
    centre = np.array([0.0, 0.0, plant.payload_config.object_centre_m])
    position, rotation = np.empty((len(q), 3)), np.empty((len(q), 3, 3))
    for i, qi in enumerate(q):
        pin.framesForwardKinematics(plant.model, data, qi)
        placement = data.oMf[plant.sensor_frame_id]
        position[i], rotation[i] = placement.act(centre), placement.rotation
    accel_world = (position[2:] - 2 * position[1:-1] + position[:-2]) / dt**2
    accel_sensor = np.einsum("nji,nj->ni", rotation[1:-1], accel_world)
    peak = np.abs(accel_sensor[:, :2]).max()
    assert 5.5 <= peak <= 6.5
    assert 2.5 <= trajectory.duration <= 4.0
    for mass, low, high in ((4.89, 25.0, 35.0), (2.5, 12.5, 17.5)):
        plant.set_payload(mass)
        shear = np.abs(strut_wrench(plant, q, qd, qdd).force[:, :2]).max()
        assert low < shear < high, (mass, shear)


# --- Parquet I/O -------------------------------------------------------------------------------


def test_write_table_is_atomic_and_keeps_list_columns(tmp_path, monkeypatch):
    path = tmp_path / "t.parquet"
    q = np.arange(12.0).reshape(2, 6)
    write_table(path, [{"plan_id": 0, "q": q[0]}, {"plan_id": 1, "q": q[1]}])
    assert pq.read_schema(path).field("q").type == pa.list_(pa.float64())
    assert np.array_equal(np.stack(pd.read_parquet(path).q), q)

    def interrupted(table, file):
        file.write(b"PAR1 half a file")
        raise KeyboardInterrupt

    monkeypatch.setattr(data_io.pq, "write_table", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_table(path, [{"plan_id": 2, "q": q[0]}])
    assert np.array_equal(np.stack(pd.read_parquet(path).q), q)  # the old file is intact
    assert os.listdir(tmp_path) == ["t.parquet"]  # no temporary file left behind


def test_start_and_goal_points_are_drawn_within_the_spread():
    """Each query draws its own points; the planned path starts and ends there (by FK)."""
    recipe = load_recipe(
        QUICKSTART,
        [
            "scene.start={position_m: [0.40, 0.45, 0.30], spread_m: [0.15, 0.1, 0.0]}",
            "scene.goal={position_m: [0.40, -0.45, 0.35], spread_m: [0.3, 0.05, 0.02]}",
        ],
    )
    planner = Cell.from_recipe(recipe).planner
    transfers = [planner.plan(i, 0.2) for i in range(3)]
    assert all(tr.ok for tr in transfers), [tr.plan.reason for tr in transfers]
    for name, pose in (("start_m", recipe.scene.start), ("goal_m", recipe.scene.goal)):
        points = np.array([tr.row()[name] for tr in transfers])
        assert np.all(np.abs(points - np.array(pose.position_m)) <= np.array(pose.spread_m) + 1e-12)
        assert len({tuple(p) for p in points}) == 3  # a new point per query
    for tr in transfers:
        ends = sensor_positions(planner.plant, tr.plan.path.waypoints[[0, -1]])
        np.testing.assert_allclose(ends, [tr.start_m, tr.goal_m], atol=1e-5)
