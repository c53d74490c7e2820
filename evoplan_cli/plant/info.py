"""Reports behind `evoplan plant info` and `evoplan plant wrench` (plain dicts, JSON-ready)."""

from __future__ import annotations

from xml.etree import ElementTree

import numpy as np

from evoplan_cli.plant.model import Plant, load_plant
from evoplan_cli.plant.strut_wrench import (
    FEATURE_NAMES,
    joint_torques,
    mount_motion,
    sensor_features,
    torque_limit_exceeded,
    wrench_from_motion,
)


def urdf_mass_kg(p: Plant) -> float:
    """Sum of the URDF's link masses, fixed base included (Pinocchio folds the base into the world)."""
    root = ElementTree.parse(p.config.urdf_path()).getroot()
    return float(sum(float(mass.get("value", 0.0)) for mass in root.iter("mass")))


def plant_info(robot: str) -> dict:
    """What ``evoplan plant info`` reports; the collision meshes are loaded too (a missing one is an
    :class:`~evoplan_cli.errors.InputError`, as it is for planning)."""
    p = load_plant(robot)
    pc = p.payload_config
    return {
        "name": p.name,
        "urdf": str(p.config.urdf_path()),
        "collision_geometries": p.build_collision_model().ngeoms,
        "joints": [
            {
                "name": name,
                "lower_rad": float(p.lower[i]),
                "upper_rad": float(p.upper[i]),
                "velocity_rad_s": float(p.velocity_limit[i]),
                "acceleration_rad_s2": float(p.acceleration_limit[i]),
                "effort_nm": float(p.effort_limit[i]),
            }
            for i, name in enumerate(p.joint_names)
        ],
        "home_rad": p.home.tolist(),
        "frames": {"flange": p.config.flange_frame, "sensor": "sensor (flange origin, flange axes)"},
        "payload": {
            "name": pc.name,
            "strut": pc.strut.model_dump(),
            "object": pc.object.model_dump(),
            "object_centre_m": pc.object_centre_m,
            "mass_range_kg": list(pc.mass_range_kg),
        },
        "arm_mass_kg": urdf_mass_kg(p),
        "reach_m": p.reach_m(),
        "sensor": p.config.sensor.model_dump(),
    }


def plant_info_text(info: dict) -> str:
    lines = [f"{info['name']}  (URDF {info['urdf']})"]
    lines.append(f"{'joint':<22}{'lower':>9}{'upper':>9}{'vel':>8}{'acc':>8}{'effort':>8}   (rad, rad/s, rad/s^2, N m)")
    for j in info["joints"]:
        lines.append(
            f"{j['name']:<22}{j['lower_rad']:>9.3f}{j['upper_rad']:>9.3f}{j['velocity_rad_s']:>8.3f}"
            f"{j['acceleration_rad_s2']:>8.2f}{j['effort_nm']:>8.1f}"
        )
    pl = info["payload"]
    lines.append(f"flange frame: {info['frames']['flange']}; sensor frame at the flange origin")
    lines.append(
        f"payload {pl['name']}: strut {pl['strut']['diameter_m'] * 1e3:.0f}x{pl['strut']['length_m'] * 1e3:.0f} mm, "
        f"object {pl['object']['diameter_m'] * 1e3:.0f}x{pl['object']['height_m'] * 1e3:.0f} mm centred "
        f"{pl['object_centre_m'] * 1e3:.0f} mm along +z, mass {pl['mass_range_kg'][0]}-{pl['mass_range_kg'][1]} kg"
    )
    lines.append(f"arm mass {info['arm_mass_kg']:.1f} kg, reach {info['reach_m']:.3f} m" if info["reach_m"] else "")
    return "\n".join(line for line in lines if line)


def wrench_report(p: Plant, mass: float, com: list[float], q: list[float], v: list[float], a: list[float]) -> dict:
    p.set_payload(mass, tuple(com))  # type: ignore[arg-type]
    motion = mount_motion(p, np.array(q), np.array(v), np.array(a))
    wrench = wrench_from_motion(p.payload_spatial_inertia(), motion)
    tau = joint_torques(p, np.array(q), np.array(v), np.array(a))
    features = sensor_features(wrench, motion, np.array(q), np.array(v))
    return {
        "robot": p.name,
        "mass_kg": mass,
        "com_offset_m": com,
        "force": wrench.force[0].tolist(),
        "torque": wrench.torque[0].tolist(),
        "joint_torques": tau[0].tolist(),
        "torque_limit_exceeded": bool(torque_limit_exceeded(p, tau)[0]),
        "features": dict(zip(FEATURE_NAMES, features[0].tolist())),
    }


def wrench_text(r: dict) -> str:
    f, t = r["force"], r["torque"]
    return (
        f"force  [N]   {f[0]:+9.3f} {f[1]:+9.3f} {f[2]:+9.3f}   (sensor frame, on the sensor)\n"
        f"torque [N m] {t[0]:+9.4f} {t[1]:+9.4f} {t[2]:+9.4f}\n"
        f"joint torques [N m] " + " ".join(f"{x:+.2f}" for x in r["joint_torques"]) + "\n"
        f"torque limit exceeded: {'yes' if r['torque_limit_exceeded'] else 'no'}"
    )
