"""FMU plants: build an FMU from C sources, inspect and check it, and drive it as the executor's plant."""

from evoplan_cli.fmu.archive import Fmu, open_fmu
from evoplan_cli.fmu.build import BuildError, build_fmu
from evoplan_cli.fmu.plant import FmuStrutPlant, fmu_inputs, resolve_channels

__all__ = [
    "BuildError",
    "Fmu",
    "FmuStrutPlant",
    "build_fmu",
    "fmu_inputs",
    "open_fmu",
    "resolve_channels",
]
