"""Planning stage (paper III-C, III-D, IV-A): the work cell, tool-down IK, OMPL RRT with a dense check
of the executed spline, the pool of pallet -> conveyor transfers, and the evaluation meander."""

from evoplan_cli.planning.ik import IKError, solve_ik, tool_down_pose
from evoplan_cli.planning.meander import meander_waypoints, payload_acceleration, peak_horizontal_acceleration
from evoplan_cli.planning.pool import PlannedTransfer, TransferPlanner
from evoplan_cli.planning.rrt import GeometricPlan, plan_joint_path
from evoplan_cli.planning.scene import Scene, Workcell, build_scene, robot_geometry

__all__ = [
    "GeometricPlan",
    "IKError",
    "PlannedTransfer",
    "Scene",
    "TransferPlanner",
    "Workcell",
    "build_scene",
    "meander_waypoints",
    "payload_acceleration",
    "peak_horizontal_acceleration",
    "plan_joint_path",
    "robot_geometry",
    "solve_ik",
    "tool_down_pose",
]
