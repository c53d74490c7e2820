"""Opening an FMU: the checks that turn a bad file into one :class:`InputError` line, and unpacking.

evoplan drives FMI 2.0 Co-Simulation FMUs with a binary for this platform. Anything else (missing
file, not a zip archive, one that would unpack to more than :data:`MAX_UNPACKED_BYTES` or
:data:`MAX_MEMBERS` files, unreadable ``modelDescription.xml``, another FMI version, Model Exchange
only, no binary) is bad input that names the file; the sizes are read from the zip directory before
any member is.

An FMU is unpacked once per archive content (SHA-256) into the user cache,
``$XDG_CACHE_HOME/evoplan/fmu/<sha256>/``, and every instance in every process loads its binary
from there (FMI 2.0: one shared library, one state per ``fmi2Instantiate``). A process unpacks into
a staging folder of its own and renames it into place, so an entry is complete or absent: after a
kill at any moment at most a staging folder remains, never used, and removed by the next unpack on
this host once its process is gone.
"""

from __future__ import annotations

import hashlib
import io
import os
import shutil
import socket
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import fmpy
from fmpy.model_description import ModelDescription, ScalarVariable

from evoplan_cli.errors import InputError, RunFailure
from evoplan_cli.paths import cache_dir

#: The most an FMU archive may hold, unpacked (its own size included): a 1 MB zip bomb unpacks to GBs.
MAX_UNPACKED_BYTES = 256 * 2**20
MAX_MEMBERS = 10_000
STAGING = ".staging-"  # cache/fmu/.staging-<host>-<pid>-<random>/: an unpack in progress


@dataclass(frozen=True)
class Fmu:
    """A checked FMI 2.0 Co-Simulation FMU on disk and its model description."""

    path: Path
    description: ModelDescription
    sha256: str  # of the archive's bytes: the name of its unpacked folder in the cache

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


def check_size(path: Path, archive: zipfile.ZipFile) -> None:
    """At most :data:`MAX_MEMBERS` files and :data:`MAX_UNPACKED_BYTES` (the archive and its members
    unpacked, as the zip directory states them: reading never goes past a stated size), or :class:`InputError`."""
    members = archive.infolist()
    if len(members) > MAX_MEMBERS:
        raise InputError(f"{path}: {len(members)} files in the archive (at most {MAX_MEMBERS})")
    total = max(path.stat().st_size, sum(m.file_size for m in members))
    if total > MAX_UNPACKED_BYTES:
        raise InputError(f"{path}: {total / 2**20:.0f} MiB unpacked (at most {MAX_UNPACKED_BYTES // 2**20} MiB)")


def _raw_description(path: Path) -> bytes:
    """The bytes of ``modelDescription.xml`` in the FMU file ``path``, or :class:`InputError`."""
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if not zipfile.is_zipfile(path):
        raise InputError(f"{path}: not an FMU (not a zip archive)")
    try:
        with zipfile.ZipFile(path) as archive:
            check_size(path, archive)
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
    with open(path, "rb") as file:
        sha256 = hashlib.file_digest(file, "sha256").hexdigest()
    return Fmu(path, description, sha256)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _remove_orphans(root: Path) -> None:
    """Remove the staging folders that killed processes of this host left in ``root`` (POSIX: signal 0)."""
    if os.name != "posix":
        return
    prefix = f"{STAGING}{socket.gethostname()}-"
    for folder in root.glob(f"{prefix}*"):
        pid = folder.name.removeprefix(prefix).partition("-")[0]
        if pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(folder, ignore_errors=True)


def unpacked(fmu: Fmu) -> Path:
    """The folder of ``fmu`` unpacked in the cache (``<cache>/fmu/<sha256>/``), unpacked first if it is absent.

    Of processes unpacking the same FMU at once, the first to rename its staging folder into place
    wins and the others use its folder. The bytes unpacked are checked against ``fmu.sha256``.
    """
    root = cache_dir() / "fmu"
    entry = root / fmu.sha256
    if entry.is_dir():
        return entry
    try:
        root.mkdir(parents=True, exist_ok=True)
        _remove_orphans(root)
        staging = Path(tempfile.mkdtemp(prefix=f"{STAGING}{socket.gethostname()}-{os.getpid()}-", dir=root))
    except OSError as e:
        raise RunFailure(f"{root}: cannot write the FMU cache ({e.strerror}); set XDG_CACHE_HOME") from None
    try:
        data = fmu.path.read_bytes()
        if hashlib.sha256(data).hexdigest() != fmu.sha256:
            raise InputError(f"{fmu.path}: changed since it was opened")
        fmpy.extract(io.BytesIO(data), unzipdir=staging)
        try:
            os.rename(staging, entry)
        except OSError:
            if not entry.is_dir():  # else another process renamed its complete copy into place first
                raise
    except OSError as e:  # a full disk, no permission
        raise RunFailure(f"{entry}: cannot unpack {fmu.path} into the FMU cache ({e.strerror or e})") from None
    except InputError:
        raise
    except Exception as e:  # illegal member paths, a truncated archive, a bad CRC
        raise InputError(f"{fmu.path}: cannot be unpacked ({first_line(e)})") from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)  # gone already after the rename
    return entry
