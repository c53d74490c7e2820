"""Plant dynamics: Pinocchio arm models with the payload, and the strut wrench (paper III-D)."""

from evoplan_cli.plant.model import GRAVITY, SENSOR_FRAME, Plant, load_plant
from evoplan_cli.plant.payload import Payload, payload_inertia
from evoplan_cli.plant.strut_wrench import (
    FEATURE_GROUPS,
    FEATURE_NAMES,
    MountMotion,
    Wrench,
    joint_torques,
    mount_motion,
    sensor_features,
    strut_wrench,
    torque_limit_exceeded,
    wrench_from_motion,
)

__all__ = [
    "FEATURE_GROUPS",
    "FEATURE_NAMES",
    "GRAVITY",
    "SENSOR_FRAME",
    "MountMotion",
    "Payload",
    "Plant",
    "Wrench",
    "joint_torques",
    "load_plant",
    "mount_motion",
    "payload_inertia",
    "sensor_features",
    "strut_wrench",
    "torque_limit_exceeded",
    "wrench_from_motion",
]
