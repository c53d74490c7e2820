"""`evoplan fmu check`: fmpy's validation of an FMU, then a short simulation through the FMU plant.

The simulation puts the FMU on the recipe's robot (default UR5) with the recipe's mapping and
parameters: 0.2 s at rest at the home configuration, a 0.5 s cosine swing of the first joint, 0.2 s
at rest again. It reports the FMU's wrench beside the rigid Pinocchio strut wrench of the same
motion, and fails (exit 2) on validation problems, an unusable mapping or non-finite outputs.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from fmpy.validation import validate_fmu

from evoplan_cli.errors import InputError
from evoplan_cli.fmu.archive import open_fmu
from evoplan_cli.fmu.plant import FmuStrutPlant
from evoplan_cli.plant import Payload, Plant, mount_motion, wrench_from_motion
from evoplan_cli.recipe import PlantSection


def swing(
    plant: Plant, dt: float, amplitude_rad: float = 0.5, duration_s: float = 0.5, rest_s: float = 0.2
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint states (q, qd, qdd), each (n, nq): rest, a cosine move of joint 1 by ``amplitude_rad``, rest."""
    t = np.arange(int(round((duration_s + 2 * rest_s) / dt))) * dt
    phase = np.clip((t - rest_s) / duration_s, 0.0, 1.0)
    moving = (t > rest_s) & (t < rest_s + duration_s)
    w = np.pi / duration_s
    q = np.repeat(plant.home[None], len(t), axis=0)
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    q[:, 0] += 0.5 * amplitude_rad * (1.0 - np.cos(np.pi * phase))
    qd[:, 0] = np.where(moving, 0.5 * amplitude_rad * w * np.sin(np.pi * phase), 0.0)
    qdd[:, 0] = np.where(moving, 0.5 * amplitude_rad * w**2 * np.cos(np.pi * phase), 0.0)
    return q, qd, qdd


def check_fmu(path: str | Path, plant: Plant, section: PlantSection, mass_kg: float = 2.5, dt: float = 1e-3) -> dict:
    """Validate ``path`` and simulate it on ``plant`` (the FMU plant owns it from here) with the
    mapping and parameters of ``section``; returns what a user needs to judge whether the FMU plugs in."""
    path = Path(path)
    fmu = open_fmu(path)
    problems = validate_fmu(str(path))
    if problems:
        raise InputError(f"{path}: fmpy validation: {problems[0]} ({len(problems)} problem(s))")
    strut = FmuStrutPlant(plant, fmu, section.mapping, section.parameters, dt)
    q, qd, qdd = swing(plant, dt)
    start = time.perf_counter()
    strut.reset(Payload(mass_kg), q[0], seed=0)
    readings = strut.step(q, qd, qdd)
    elapsed = time.perf_counter() - start
    arrays = (
        readings.force,
        readings.torque,
        readings.measured_force,
        readings.measured_torque,
        readings.measured_accel,
    )
    if not all(np.isfinite(a).all() for a in arrays):
        raise InputError(f"{path}: the short simulation gave non-finite outputs")
    rigid = wrench_from_motion(plant.payload_body(Payload(mass_kg)), mount_motion(plant, q, qd, qdd))
    return {
        "file": str(path),
        "robot": plant.name,
        "mass_kg": mass_kg,
        "ticks": len(q),
        "validation_problems": 0,
        "static_force_n": readings.force[0].tolist(),
        "rigid_static_force_n": rigid.force[0].tolist(),
        "peak_shear_n": float(np.abs(readings.force[:, :2]).max()),
        "rigid_peak_shear_n": float(np.abs(rigid.force[:, :2]).max()),
        "max_force_deviation_n": float(np.abs(readings.force - rigid.force).max()),
        "attached_at_end": bool(readings.attached[-1]),
        "ticks_per_s": len(q) / elapsed,
    }


def check_text(report: dict) -> str:
    static = ", ".join(f"{f:.3f}" for f in report["static_force_n"])
    rigid = ", ".join(f"{f:.3f}" for f in report["rigid_static_force_n"])
    return "\n".join(
        [
            f"{report['file']}: valid FMI 2.0 Co-Simulation FMU; {report['ticks']} ticks on {report['robot']} "
            f"with {report['mass_kg']:.2f} kg ({report['ticks_per_s']:.0f} ticks/s)",
            f"  static force at rest  FMU ({static}) N   rigid ({rigid}) N",
            f"  peak shear in the swing  FMU {report['peak_shear_n']:.3f} N   rigid {report['rigid_peak_shear_n']:.3f} N"
            f"   (largest deviation {report['max_force_deviation_n']:.3f} N)",
            f"  object {'still attached' if report['attached_at_end'] else 'DETACHED'} at the end",
        ]
    )
