"""Opening an FMU: the checks that turn a bad file into one :class:`InputError` line, and extraction.

evoplan drives FMI 2.0 Co-Simulation FMUs with a binary for this platform. Anything else (missing
file, not a zip archive, unreadable ``modelDescription.xml``, another FMI version, Model Exchange
only, no binary) is bad input that names the file.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import fmpy
from fmpy.model_description import ModelDescription, ScalarVariable

from evoplan_cli.errors import InputError


@dataclass(frozen=True)
class Fmu:
    """A checked FMI 2.0 Co-Simulation FMU on disk and its model description."""

    path: Path
    description: ModelDescription

    @property
    def model_identifier(self) -> str:
        return self.description.coSimulation.modelIdentifier

    @property
    def variables(self) -> dict[str, ScalarVariable]:
        return {v.name: v for v in self.description.modelVariables}


def first_line(error: Exception) -> str:
    problems = getattr(error, "problems", None)
    text = problems[0] if problems else str(error)
    return (text.strip().splitlines() or [type(error).__name__])[0]


def _raw_description(path: Path) -> bytes:
    """The bytes of ``modelDescription.xml`` in the FMU file ``path``, or :class:`InputError`."""
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if not zipfile.is_zipfile(path):
        raise InputError(f"{path}: not an FMU (not a zip archive)")
    try:
        with zipfile.ZipFile(path) as archive:
            return archive.read("modelDescription.xml")
    except KeyError:
        raise InputError(f"{path}: not an FMU (no modelDescription.xml in the archive)") from None
    except (zipfile.BadZipFile, OSError) as e:
        raise InputError(f"{path}: broken zip archive ({e})") from None


def fmi_version(path: Path) -> str:
    """The ``fmiVersion`` attribute of the FMU's model description (read before any schema validation)."""
    try:
        return ElementTree.fromstring(_raw_description(path)).get("fmiVersion", "")
    except ElementTree.ParseError as e:
        raise InputError(f"{path}: broken modelDescription.xml ({e})") from None


def read_description(path: Path) -> ModelDescription:
    """The model description of an FMU file (any FMI version fmpy reads), or :class:`InputError`."""
    _raw_description(path)
    try:
        return fmpy.read_model_description(str(path))
    except Exception as e:  # fmpy raises plain Exceptions (XML syntax, schema, unknown version)
        raise InputError(f"{path}: broken modelDescription.xml ({first_line(e)})") from None


def check_interface(path: Path, description: ModelDescription) -> None:
    """FMI 2.0 Co-Simulation, or :class:`InputError`."""
    if description.fmiVersion != "2.0":
        raise InputError(f"{path}: fmiVersion {description.fmiVersion}: evoplan drives FMI 2.0 FMUs")
    if description.coSimulation is None:
        raise InputError(f"{path}: Model Exchange only: evoplan drives Co-Simulation FMUs")


def open_fmu(path: str | Path) -> Fmu:
    """Check ``path`` as an FMI 2.0 Co-Simulation FMU with a binary for this platform."""
    path = Path(path)
    version = fmi_version(path)
    if version != "2.0":
        raise InputError(f"{path}: fmiVersion {version or '(missing)'}: evoplan drives FMI 2.0 FMUs")
    description = read_description(path)
    check_interface(path, description)
    if fmpy.platform not in fmpy.supported_platforms(str(path)):
        raise InputError(f"{path}: no binary for {fmpy.platform} (build it: evoplan fmu build SOURCE_FOLDER)")
    return Fmu(path, description)


def extract(fmu: Fmu, folder: Path) -> Path:
    """Unpack ``fmu`` into ``folder`` (a fresh directory per instance: each loads its own copy of the binary)."""
    try:
        return Path(fmpy.extract(str(fmu.path), unzipdir=str(folder)))
    except Exception as e:  # illegal member paths, truncated archive
        raise InputError(f"{fmu.path}: cannot be unpacked ({first_line(e)})") from None
