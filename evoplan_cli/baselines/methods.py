"""The methods that time a transfer, all run through the same executor (DESIGN.md baselines).

- ``original``: the planned time-optimal timing, as is.
- ``speed-adjust``: one acceleration override per known mass, tuned by bisection (paper Fig. 9).
- ``speed-adjust-worst-case``: the override tuned once for the heaviest payload, used for every mass.
- ``oracle``: force-limited time-optimal timing with the true mass and centre of mass (TOPP-RA; IPOPT as the
  cross-check).
- ``identify-oracle``: mass and centre of mass identified from the F/T reading at rest, then ``oracle``.
- ``oracle-compliant``: the same with the compliant cup's dynamics in the problem (the FMU plant's
  limit, :mod:`~evoplan_cli.baselines.compliant_oracle`); on the rigid strut it is ``oracle``.
- ``jerk-limited``: time-optimal under the joint velocity, acceleration and jerk limits (``timing.jerk_limit_rad_s3``).

The learned policy (``proposed``) is a controller on the windowed retimer and is added by the
evaluation stage. This module is the registry of the baselines: the simulation stage only executes.
"""

from __future__ import annotations

from typing import get_args

import numpy as np

from evoplan_cli.baselines.compliant_oracle import CupModel, compliant_oracle_trajectory
from evoplan_cli.baselines.identify import identify_at_rest
from evoplan_cli.baselines.jerk_limited import jerk_limited_trajectory
from evoplan_cli.baselines.oracle import oracle_trajectory
from evoplan_cli.baselines.speed_adjust import SpeedAdjustment, speed_adjust
from evoplan_cli.errors import InputError
from evoplan_cli.plant import Payload, Plant
from evoplan_cli.recipe import MODEL_METHODS, EvalMethod
from evoplan_cli.simulation.executor import (
    Episode,
    ExecutionSettings,
    FixedTiming,
    TimingSource,
    execute,
    rest_readings,
)
from evoplan_cli.simulation.plant_interface import StrutPlant
from evoplan_cli.timing.transfer import Transfer

#: every evaluation method but the learned ones (which the learning stage adds), in table order
BASELINES: tuple[str, ...] = tuple(m for m in get_args(EvalMethod) if m not in MODEL_METHODS)


def baseline_timing(
    method: str,
    transfer: Transfer,
    kinematics: Plant,
    strut_plant: StrutPlant,
    payload: Payload,
    settings: ExecutionSettings,
    worst_case: Payload,
    seed: int = 0,
    cup: CupModel | None = None,
    adjusted: SpeedAdjustment | None = None,
) -> tuple[TimingSource, dict]:
    """The timing that ``method`` gives ``transfer`` for ``payload``, and what it found (override, estimate).

    ``kinematics``: the arm model (forward kinematics only); ``strut_plant``: the plant the tuning runs
    and the identification reads at rest; ``cup``: its compliant cup (None: the rigid strut); ``adjusted``:
    the known-mass speed adjustment of ``payload`` on ``transfer`` where the caller found it already
    (``speed-adjust`` then uses it instead of tuning again).
    """
    tr = transfer
    if method == "oracle-compliant":
        trajectory, found = compliant_oracle_trajectory(kinematics, tr, payload, cup, settings.violation_n, settings.dt)
        return FixedTiming(trajectory), found
    if method == "jerk-limited":
        if tr.jerk_limit is None:
            raise InputError(f"jerk-limited: transfer '{tr.name}' has no jerk limit (timing.jerk_limit_rad_s3)")
        jerk_trajectory, found = jerk_limited_trajectory(tr, np.full(kinematics.nq, tr.jerk_limit))
        return FixedTiming(jerk_trajectory), found
    if method == "original":
        return FixedTiming(tr.original()), {}
    if method in ("speed-adjust", "speed-adjust-worst-case"):
        if method == "speed-adjust" and adjusted is not None:
            found = adjusted
        else:
            found = speed_adjust(tr, strut_plant, payload if method == "speed-adjust" else worst_case, settings)
        return FixedTiming(found.trajectory), {"override": found.override, "override_feasible": found.feasible}
    if method in ("oracle", "identify-oracle"):
        known = payload
        if method == "identify-oracle":
            rest = rest_readings(strut_plant, payload, tr.q_start, settings, seed)
            known = identify_at_rest(kinematics, tr.q_start, rest.measured_force, rest.measured_torque)
        trajectory, solution = oracle_trajectory(kinematics, tr, kinematics.payload_body(known), settings.violation_n)
        found = {"oracle_solve_time_s": solution.solve_time_s}
        if method == "identify-oracle":
            found |= {"identified_mass_kg": known.mass_kg, "identified_com_offset_m": list(known.com_offset_m)}
        return FixedTiming(trajectory), found
    raise InputError(f"--method: unknown method '{method}' (known: {', '.join(BASELINES)})")


def run_baseline(
    method: str,
    transfer: Transfer,
    kinematics: Plant,
    strut_plant: StrutPlant,
    payload: Payload,
    settings: ExecutionSettings,
    worst_case: Payload,
    seed: int = 0,
    cup: CupModel | None = None,
) -> Episode:
    """Time ``transfer`` with ``method`` and execute it; the episode's ``extra`` says what the method found."""
    timing, found = baseline_timing(method, transfer, kinematics, strut_plant, payload, settings, worst_case, seed, cup)
    episode = execute(timing, strut_plant, payload, transfer.q_start, settings, seed=seed)
    episode.extra.update(found)
    return episode
