"""Ticks per second of the FMU plant beside the rigid Pinocchio strut plant, on the meander's ticks.

Prints JSON. Measured in the same run: the whole plant step (kinematics + strut model) for
``PinocchioStrutPlant`` and ``FmuStrutPlant``, the FMU co-simulation alone (inputs precomputed) at
the default and at the stiff-limit internal step, and fmpy's list-based ``setReal``/``getReal``
loop for comparison with the preallocated buffers of :class:`evoplan_cli.fmu.cosim.CoSimulation`.
    python benchmarks/bench_fmu.py [--fmu fmus/suction_gripper.fmu] [--repeats 5]
The FMU is built from fmus/suction_gripper first if the file is missing.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from timer import best_time

from evoplan_cli.cell import Cell
from evoplan_cli.fmu import FmuStrutPlant, build_fmu, fmu_inputs, open_fmu
from evoplan_cli.paths import FMUS_DIR
from evoplan_cli.plant import Payload, load_plant, mount_motion
from evoplan_cli.recipe import load_recipe
from evoplan_cli.simulation.plant_interface import PinocchioStrutPlant


def best_rate(run, n: int, repeats: int) -> float:
    """Best-of-``repeats`` ticks per second of ``run()``, which handles ``n`` ticks."""
    return n / best_time(run, repeats)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--fmu", default=str(FMUS_DIR / "suction_gripper.fmu"))
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    fmu_path = FMUS_DIR / "suction_gripper.fmu"
    if args.fmu == str(fmu_path) and not fmu_path.is_file():
        build_fmu(FMUS_DIR / "suction_gripper")
    fmu = open_fmu(args.fmu)
    plant = load_plant("ur5")
    transfer = Cell.from_recipe(load_recipe("recipes/paper-ur5.yaml")).meander
    trajectory = transfer.original()
    dt = 1e-3
    q, qd, qdd = trajectory.sample(np.arange(0.0, trajectory.duration, dt))
    n, payload = len(q), Payload(2.5)

    def plant_rate(strut) -> float:
        def run() -> None:
            strut.reset(payload, q[0], seed=0)
            strut.step(q, qd, qdd)

        return best_rate(run, n, args.repeats)

    inputs = fmu_inputs(mount_motion(plant, q, qd, qdd))

    def cosim_rate(internal_step: float) -> float:
        strut = FmuStrutPlant(plant, fmu, parameters={"internal_step": internal_step}, dt=dt)
        start = strut.channels.payload_parameters(plant, payload, 0)

        def run() -> None:
            strut.cosim.start(start, inputs[0])
            strut.cosim.advance(inputs)

        return best_rate(run, n, args.repeats)

    fmu_plant = FmuStrutPlant(plant, fmu, dt=dt)
    slave, channels = fmu_plant.cosim.slave, fmu_plant.channels
    vr_in, vr_out = [v.valueReference for v in channels.inputs], [v.valueReference for v in channels.outputs]
    vr_flag = [channels.attached.valueReference]

    def fmpy_lists() -> None:
        fmu_plant.cosim.start(channels.payload_parameters(plant, payload, 0), inputs[0])
        for k, row in enumerate(inputs):
            slave.setReal(vr_in, list(row))
            slave.doStep(k * dt, dt)
            slave.getReal(vr_out)
            slave.getBoolean(vr_flag)

    rates = {
        "pinocchio_plant_ticks_per_s": plant_rate(PinocchioStrutPlant(plant, dt)),
        "fmu_plant_ticks_per_s": plant_rate(fmu_plant),
        "mount_motion_ticks_per_s": best_rate(lambda: mount_motion(plant, q, qd, qdd), n, args.repeats),
        "fmu_cosim_ticks_per_s": cosim_rate(1e-4),
        "fmu_cosim_stiff_ticks_per_s": cosim_rate(1e-5),
        "fmpy_list_api_ticks_per_s": best_rate(fmpy_lists, n, args.repeats),
    }
    print(
        json.dumps(
            {
                "ticks": n,
                "dt_s": dt,
                "fmu": args.fmu,
                "internal_step_s": 1e-4,
                "stiff_internal_step_s": 1e-5,
                **{k: round(v) for k, v in rates.items()},
                "fmu_over_pinocchio": round(rates["fmu_plant_ticks_per_s"] / rates["pinocchio_plant_ticks_per_s"], 3),
                "buffers_over_fmpy_lists": round(
                    rates["fmu_cosim_ticks_per_s"] / rates["fmpy_list_api_ticks_per_s"], 2
                ),
                "real_time_factor_fmu_plant": round(rates["fmu_plant_ticks_per_s"] * dt, 1),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
