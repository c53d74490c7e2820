"""One FMI 2.0 Co-Simulation instance, stepped at a fixed communication step with fmpy's low-level API.

The hot path is one tick: ``fmi2SetReal`` (all inputs), ``fmi2DoStep``, ``fmi2GetReal`` (all outputs)
and, if mapped, ``fmi2GetBoolean`` for the attached flag. Value references are resolved once into
ctypes arrays and the values travel through numpy buffers that the C side reads and writes directly.
Convention: the inputs of tick k are held over (t_{k-1}, t_k]; the outputs are read at t_k.

Every instance loads the binary of the FMU's one unpacked folder in the cache
(:func:`~evoplan_cli.fmu.archive.unpacked`): the loader maps the shared library once per process and
each ``fmi2Instantiate`` gets its own state, as FMI 2.0 requires of an FMU unless its model
description says ``canBeInstantiatedOnlyOncePerProcess``; a second instance of such an FMU in one
process is refused.
"""

from __future__ import annotations

import weakref
from collections import Counter
from ctypes import POINTER, c_double

import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2Boolean, fmi2Integer, fmi2True, fmi2ValueReference
from fmpy.model_description import ScalarVariable

from evoplan_cli.errors import InputError
from evoplan_cli.fmu.archive import Fmu, first_line, unpacked

_LIVE: Counter[str] = Counter()  # live instances in this process, per FMU content (sha256)


def _release(slave: FMU2Slave, sha256: str) -> None:
    slave.freeInstance()  # frees the instance and closes this instance's handle on the library
    _LIVE[sha256] -= 1


def set_variable(slave: FMU2Slave, variable: ScalarVariable, value: float) -> None:
    """Set one Real, Integer or Boolean variable by its value reference."""
    vr = [variable.valueReference]
    if variable.type == "Integer":
        slave.setInteger(vr, [int(value)])
    elif variable.type == "Boolean":
        slave.setBoolean(vr, [bool(value)])
    else:
        slave.setReal(vr, [float(value)])


class CoSimulation:
    """An instance of ``fmu`` with fixed Real inputs and outputs and an optional flag output (Boolean, Integer or Real).

    ``start`` (re)initializes it with parameters and the inputs at t = 0; ``advance`` steps it one
    communication step ``dt`` (s) per row of inputs.
    """

    def __init__(
        self,
        fmu: Fmu,
        dt: float,
        inputs: list[ScalarVariable],
        outputs: list[ScalarVariable],
        flag: ScalarVariable | None = None,
    ) -> None:
        self.fmu, self.dt = fmu, dt
        if fmu.description.coSimulation.canBeInstantiatedOnlyOncePerProcess and _LIVE[fmu.sha256]:
            raise InputError(
                f"{fmu.path}: canBeInstantiatedOnlyOncePerProcess: evoplan runs several instances per process"
            )
        unzipdir = unpacked(fmu)
        try:
            self.slave = FMU2Slave(
                guid=fmu.description.guid,
                unzipDirectory=str(unzipdir),
                modelIdentifier=fmu.model_identifier,
                instanceName="evoplan",
            )
        except Exception as e:  # the binary does not load or lacks functions
            raise InputError(f"{fmu.path}: cannot load the binary ({first_line(e)})") from None
        try:
            self.slave.instantiate()
        except Exception as e:  # the FMU refuses to instantiate
            self.slave.freeLibrary()
            raise InputError(f"{fmu.path}: cannot instantiate ({first_line(e)})") from None
        _LIVE[fmu.sha256] += 1
        weakref.finalize(self, _release, self.slave, fmu.sha256)
        self._u, self._y = np.zeros(len(inputs)), np.zeros(len(outputs))
        self._u_ptr = self._u.ctypes.data_as(POINTER(c_double))
        self._y_ptr = self._y.ctypes.data_as(POINTER(c_double))
        self._vr_u = (fmi2ValueReference * len(inputs))(*(v.valueReference for v in inputs))
        self._vr_y = (fmi2ValueReference * len(outputs))(*(v.valueReference for v in outputs))
        self.flag = flag
        if flag is not None:
            self._vr_flag = (fmi2ValueReference * 1)(flag.valueReference)
            kind = {"Boolean": (fmi2Boolean, "fmi2GetBoolean"), "Integer": (fmi2Integer, "fmi2GetInteger")}
            value_type, self._flag_getter = kind.get(flag.type, (c_double, "fmi2GetReal"))
            self._flag_value = (value_type * 1)()
        self._started, self._tick = False, 0

    def start(self, parameters: list[tuple[ScalarVariable, float]], inputs: np.ndarray) -> None:
        """Reset, set ``parameters``, set the inputs at t = 0 and initialize (the FMU settles on them)."""
        slave = self.slave
        try:
            if self._started:
                slave.reset()
            for variable, value in parameters:
                set_variable(slave, variable, value)
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            self._u[:] = inputs
            slave.fmi2SetReal(slave.component, self._vr_u, len(self._vr_u), self._u_ptr)
            slave.exitInitializationMode()
        except FMICallException as e:
            raise InputError(f"{self.fmu.path}: initialization failed ({e}); check plant.parameters") from None
        self._started, self._tick = True, 0

    def advance(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Step once per row of ``inputs`` (n, n_inputs); returns outputs (n, n_outputs) and the flag (n,) bool."""
        slave, c, dt = self.slave, self.slave.component, self.dt
        set_real, do_step, get_real = slave.fmi2SetReal, slave.fmi2DoStep, slave.fmi2GetReal
        get_flag = getattr(slave, self._flag_getter) if self.flag is not None else None
        n_u, n_y = len(self._vr_u), len(self._vr_y)
        outputs = np.empty((len(inputs), n_y))
        flags = np.ones(len(inputs), dtype=bool)
        for k, row in enumerate(inputs):
            self._u[:] = row
            set_real(c, self._vr_u, n_u, self._u_ptr)
            do_step(c, self._tick * dt, dt, fmi2True)
            self._tick += 1
            get_real(c, self._vr_y, n_y, self._y_ptr)
            outputs[k] = self._y
            if self.flag is not None:
                get_flag(c, self._vr_flag, 1, self._flag_value)
                flags[k] = self._flag_value[0] > 0.5
        return outputs, flags
