"""The evaluation meander (paper Fig. 6): a serpentine in a horizontal plane, tool down, no obstacles.

Never used in training: it tests whether a policy transfers to a path it has not seen. The joint
path is the spline through the IK solutions of the recipe's Cartesian points, each IK seeded with the
previous solution so that the arm stays on one continuous branch; it is timed with the meander's own
joint limits (recipe ``evaluation_path``, :attr:`evoplan_cli.cell.Cell.meander`), chosen so that the
horizontal acceleration of the payload's centre of mass, per sensor axis (the axes of the shear
forces F_x, F_y), peaks near 6 m/s^2: about 15 N at 2.5 kg and 30 N at 4.89 kg (DESIGN.md
calibration). Measured for ``paper-ur5.yaml``
(pi rad/s, 8 rad/s^2): 3.12 s, 5.8 m/s^2 per axis (6.8 m/s^2 for the horizontal vector), peak
|F_x|, |F_y| 14.6 N at 2.5 kg and 28.5 N at 4.89 kg.
"""

from __future__ import annotations

import numpy as np

from evoplan_cli.planning.ik import solve_ik, tool_down_pose
from evoplan_cli.plant.model import Plant
from evoplan_cli.plant.strut_wrench import mount_motion
from evoplan_cli.recipe import EvaluationPathSection
from evoplan_cli.timing.parameterize import Trajectory


def meander_points(config: EvaluationPathSection) -> np.ndarray:
    """(K, 3) world positions of the sensor frame, m."""
    xy = np.array(config.points_xy_m, dtype=float)
    return np.column_stack([xy, np.full(len(xy), config.height_m)])


def meander_waypoints(plant: Plant, config: EvaluationPathSection) -> np.ndarray:
    """(K, nq) joint waypoints, rad: IK of each point seeded with the previous solution (home first).

    Raises :class:`~evoplan_cli.planning.ik.IKError` if a point cannot be reached.
    """
    waypoints, seed = [], plant.home
    for point in meander_points(config):
        seed = solve_ik(plant, tool_down_pose(point, config.yaw_rad), seeds=[seed], restarts=0)
        waypoints.append(seed)
    return np.array(waypoints)


def payload_acceleration(plant: Plant, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """(N, 3) acceleration of the payload's nominal centre of mass in the sensor frame, m/s^2
    (gravity excluded). With the tool down, x and y are horizontal and m a_x, m a_y are the shear
    forces |F_x|, |F_y| that the violation rule bounds.

    Rigid-body kinematics of the sensor frame: a_c = a_o + alpha x r + omega x (omega x r), with r
    the centre's offset along the sensor's +z (strut length + half the object's height).
    """
    motion = mount_motion(plant, q, qd, qdd)
    r = np.array([0.0, 0.0, plant.payload_config.object_centre_m])
    return motion.accel + np.cross(motion.alpha, r) + np.cross(motion.omega, np.cross(motion.omega, r))


def peak_horizontal_acceleration(plant: Plant, trajectory: Trajectory, rate_hz: float = 1000.0) -> float:
    """max over time of |a_x|, |a_y| of the payload's centre (sensor frame), m/s^2, sampled at ``rate_hz``."""
    q, qd, qdd = trajectory.sample(np.arange(0.0, trajectory.duration, 1.0 / rate_hz))
    return float(np.abs(payload_acceleration(plant, q, qd, qdd)[:, :2]).max())
