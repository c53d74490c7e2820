"""Timing: the joint path spline, its time-optimal parameterization under joint limits, the
per-waypoint retimer that streams the trajectory segment by segment (paper III-C, Fig. 4), the
:class:`Transfer` every method times, the policy's :class:`ActionSpace`, the strut shear along a
path as a constraint in canonical form (:mod:`~evoplan_cli.timing.shear`), and the time-optimal
profile under any such linear rows (TOPP-RA, :mod:`~evoplan_cli.timing.reachability`)."""

from evoplan_cli.timing.actions import PAPER_ACTIONS, ActionSpace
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
from evoplan_cli.timing.transfer import Transfer

__all__ = [
    "PAPER_ACTIONS",
    "ActionSpace",
    "JointPath",
    "PathConstraints",
    "PathGrid",
    "Retimer",
    "ScaledLimits",
    "Segment",
    "Trajectory",
    "Transfer",
    "box_constraints",
    "path_grid",
    "time_parameterize",
]
