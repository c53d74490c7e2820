"""Timing: the joint path spline, its time-optimal parameterization under joint limits, and the
per-waypoint retimer that streams the trajectory segment by segment (paper III-C, Fig. 4)."""

from evoplan_cli.timing.parameterize import (
    PathConstraints,
    PathGrid,
    ScaledLimits,
    Trajectory,
    box_constraints,
    path_grid,
    time_parameterize,
)
from evoplan_cli.timing.path import JointPath
from evoplan_cli.timing.retime import Retimer, Segment

__all__ = [
    "JointPath",
    "PathConstraints",
    "PathGrid",
    "Retimer",
    "ScaledLimits",
    "Segment",
    "Trajectory",
    "box_constraints",
    "path_grid",
    "time_parameterize",
]
