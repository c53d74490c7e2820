"""`evoplan fmu build`: compile an FMU source folder into ``NAME.fmu`` through fmpy's CMake build.

A source folder holds ``modelDescription.xml`` (FMI 2.0, its ``<SourceFiles>`` listing the C files)
and ``sources/``. The FMI 2.0 headers come from fmpy's ``c-code`` folder (its CMake project adds it to
the include path). The archive gets ``modelDescription.xml``, ``sources/`` and
``binaries/<platform>/NAME.so`` and is written atomically: a failed or interrupted build leaves the
previous ``.fmu`` (or none), never half of one.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

import fmpy
from fmpy.build import build_platform_binary

from evoplan_cli.data.folder import FileLock
from evoplan_cli.data.io import atomic_write
from evoplan_cli.errors import InputError, RunFailure
from evoplan_cli.fmu.archive import check_interface, first_line
from evoplan_cli.paths import find_data


class BuildError(RunFailure):
    """The C build failed; the message names the log with CMake's and the compiler's output."""


def source_description(source: Path) -> fmpy.model_description.ModelDescription:
    """Read and check the source folder's model description (FMI 2.0 CS, listed sources present)."""
    xml = source / "modelDescription.xml"
    if not source.is_dir():
        raise InputError(f"{source}: no such FMU source folder")
    if not xml.is_file():
        raise InputError(f"{source}: no modelDescription.xml (an FMU source folder holds it and sources/)")
    try:
        description = fmpy.read_model_description(str(xml), validate=True)
    except Exception as e:
        raise InputError(f"{xml}: {first_line(e)}") from None
    check_interface(xml, description)
    if not description.buildConfigurations:
        raise InputError(f"{xml}: CoSimulation lists no <SourceFiles>")
    for name in description.buildConfigurations[0].sourceFileSets[0].sourceFiles:
        if not (source / "sources" / name).is_file():
            raise InputError(f"{xml}: SourceFiles: no file sources/{name}")
    return description


@contextmanager
def _output_to(log: Path) -> Iterator[None]:
    """Send this process's stdout and stderr (file descriptors 1 and 2, so subprocesses too) to ``log``."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with open(log, "wb") as file:
        os.dup2(file.fileno(), 1)
        os.dup2(file.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)


def _zip_folder(folder: Path) -> Callable[[IO[bytes]], None]:
    def write(file: IO[bytes]) -> None:
        with zipfile.ZipFile(file, "w", zipfile.ZIP_DEFLATED) as archive:
            for member in sorted(p for p in folder.rglob("*") if p.is_file()):
                archive.write(member, member.relative_to(folder).as_posix())

    return write


def build_fmu(source: str | Path, target: str | Path | None = None) -> Path:
    """Build ``source`` (e.g. ``fmus/suction_gripper``) into ``target`` (default ``source`` + ``.fmu``).

    A relative ``fmus/NAME`` that the working directory lacks is the packaged source folder
    (:func:`~evoplan_cli.paths.find_data`); the default target is still ``fmus/NAME.fmu`` relative to
    the working directory, where recipes name it (``plant.fmu``), never inside the installed package.
    The CMake and compiler output goes to ``<target>.build.log`` (kept only when the build fails). The
    build holds the target's :class:`~evoplan_cli.data.FileLock` (a second build of it is refused) and
    replaces the target in one rename.
    """
    target = Path(target) if target is not None else Path(source).with_suffix(".fmu")
    source = find_data(source)
    source_description(source)
    log = target.with_name(target.name + ".build.log")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"{target.parent}: cannot create the FMU's folder ({e.strerror}); give --out") from None
    with FileLock(target), tempfile.TemporaryDirectory(prefix="evoplan-fmu-build-") as scratch:
        staging, build = Path(scratch) / "fmu", Path(scratch) / "build"
        staging.mkdir()
        build.mkdir()
        shutil.copy2(source / "modelDescription.xml", staging / "modelDescription.xml")
        shutil.copytree(source / "sources", staging / "sources")
        try:
            with _output_to(log):
                # -lm at the end of the link line: the model uses exp, sqrt, log, cos
                build_platform_binary(staging, build, cmake_options={"CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"})
        except (subprocess.CalledProcessError, OSError) as e:  # a compiler error, or no cmake
            raise BuildError(f"{source}: build failed ({first_line(e)}); output in {log}") from None
        atomic_write(target, _zip_folder(staging))
    log.unlink(missing_ok=True)
    return target


def stale(fmu: Path, source: Path) -> bool:
    """Whether ``fmu`` is missing or older than what it is built from (``modelDescription.xml``, ``sources/``)."""
    if not fmu.is_file():
        return True
    inputs = [source / "modelDescription.xml", *(f for f in (source / "sources").rglob("*") if f.is_file())]
    return max(f.stat().st_mtime for f in inputs) > fmu.stat().st_mtime
