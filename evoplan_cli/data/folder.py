"""Output folders that hold either their complete previous result or their complete new one.

A folder's *result* (a "unit") is the set of files one command writes into it, listed with their size
and SHA-256 in ``meta/manifest.json``. A unit is written by :func:`publish` in three steps:

1. every file goes into a staging folder inside the folder, ``.staging-<host>-<pid>-<token>/``
   (the owner in its name);
2. the manifest is written there, with ``.remove.json`` (the files of the previous manifest that the
   new one does not list), and the staging folder is renamed to ``.commit/``: the commit point, one
   atomic rename;
3. each file is moved into place, the removed ones are deleted, the manifest moves last and
   ``.commit/`` goes.

A kill before step 2 leaves the previous result as it was (the staging folder of the dead process is
removed by the next command on the folder); a kill during step 3 is finished by the next command or
reader of the folder (:func:`settle`). Files that no manifest lists (a user's, and nested units such as
a run folder's ``eval/`` or ``pools/000/``, which have their own manifests) are never touched.

Readers check the manifest (:func:`verify_manifest`): a missing manifest (a folder written before
manifests existed, or never finished), a listed file that is missing or differs, or a file the reader
needs that the result does not list is refused with one :class:`~evoplan_cli.errors.InputError` line.

Every unit is written under an exclusive lock (:class:`FolderLock`: ``fcntl.flock`` on ``.evoplan.lock``
inside the folder, re-entrant within a process): a second command on the folder is refused at once,
naming the holder's pid, host, command and start time. The kernel drops the lock with its process, so
kill -9 never leaves a stale lock. :class:`FileLock` is the same for a single output file (``fmu build``).
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import secrets
import shlex
import shutil
import socket
import sys
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path, PurePosixPath
from typing import Any, ClassVar

from evoplan_cli.data.io import atomic_write, fsync_dir, pause_point
from evoplan_cli.errors import InputError

MANIFEST = "meta/manifest.json"
MANIFEST_FORMAT = "evoplan-manifest/1"
LOCK_FILE = ".evoplan.lock"
COMMIT = ".commit"
STAGING_PREFIX = ".staging-"
REMOVALS = ".remove.json"  # in .commit/: the previous result's files the new one does not list
RERUN = "re-run the command that writes it"


def _holder() -> dict[str, Any]:
    """Who holds a lock: pid, host, command line and start time."""
    return {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "command": shlex.join(["evoplan", *sys.argv[1:]])[:300],
        "started": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }


def _holder_text(fd: int) -> str:
    """The holder recorded in an open lock file (it writes it just after locking: retried briefly)."""
    for _ in range(10):
        try:
            info = json.loads(os.pread(fd, 4096, 0).decode())
            return f"pid {info['pid']} on {info['host']} ({info['command']}, started {info['started']})"
        except (ValueError, KeyError, TypeError, UnicodeDecodeError):
            time.sleep(0.05)
    return "another process"


class _Lock:
    """An exclusive ``flock`` on ``lock_path`` for ``label`` (what the refusal names), re-entrant in a
    process; the lock file is removed on release (safe: an acquirer checks that the file it locked is
    still the one at the path)."""

    _held: ClassVar[dict[str, list[int]]] = {}  # real lock path -> [fd, depth], in this process

    def __init__(self, lock_path: Path, label: Path) -> None:
        self.lock_path, self.label = lock_path, label
        self.key = ""

    def _open_locked(self) -> int:
        while True:
            try:
                fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o666)
            except OSError as e:
                raise InputError(f"{self.label}: cannot lock it ({e.strerror or type(e).__name__})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _holder_text(fd)
                os.close(fd)
                raise InputError(
                    f"{self.label}: in use by {holder}; wait for it to finish or use another folder"
                ) from None
            try:
                same = os.stat(self.lock_path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                return fd
            os.close(fd)  # the holder removed it between our open and our lock: take the new one

    def _acquired(self) -> None:
        """Called once per process when the lock is first taken."""

    def _released(self) -> None:
        """Called just before the lock is finally released."""

    def __enter__(self) -> _Lock:
        self.key = os.path.realpath(self.lock_path)
        held = self._held.get(self.key)
        if held is not None:
            held[1] += 1
            return self
        fd = self._open_locked()
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(_holder()).encode(), 0)
        self._held[self.key] = [fd, 1]
        try:
            self._acquired()
        except BaseException:
            self.__exit__()
            raise
        pause_point("locked")
        return self

    def __exit__(self, *exc: object) -> None:
        held = self._held[self.key]
        held[1] -= 1
        if held[1]:
            return
        try:
            self._released()
            os.unlink(self.lock_path)
        except OSError:
            pass
        finally:
            del self._held[self.key]
            os.close(held[0])


class FolderLock(_Lock):
    """The exclusive lock of an output folder (created if missing; removed again on release if this
    lock created it and nothing was written). Taking it settles the folder: a commit that a killed
    process left is finished, the staging folders of dead processes are removed."""

    def __init__(self, folder: str | Path) -> None:
        folder = Path(folder)
        super().__init__(folder / LOCK_FILE, folder)
        self.folder, self.created = folder, False

    def __enter__(self) -> FolderLock:
        if self.folder.exists() and not self.folder.is_dir():
            raise InputError(f"{self.folder}: is a file, not a folder")
        if not self.folder.exists():
            try:
                self.folder.mkdir(parents=True)
                self.created = True
            except FileExistsError:
                pass
            except OSError as e:
                raise InputError(
                    f"{self.folder}: cannot create the folder ({e.strerror or type(e).__name__})"
                ) from None
        super().__enter__()
        return self

    def _acquired(self) -> None:
        if (self.folder / COMMIT).is_dir():
            _roll_forward(self.folder)
        for stale in self.folder.glob(f"{STAGING_PREFIX}*"):
            shutil.rmtree(stale, ignore_errors=True)  # we hold the lock: its owner is dead

    def _released(self) -> None:
        if self.created and [p.name for p in self.folder.iterdir()] == [LOCK_FILE]:
            os.unlink(self.lock_path)
            self.folder.rmdir()


class FileLock(_Lock):
    """The exclusive lock of an output file, on ``.<name>.lock`` beside it."""

    def __init__(self, path: str | Path) -> None:
        path = Path(path)
        super().__init__(path.with_name(f".{path.name}.lock"), path)


# --- the manifest ------------------------------------------------------------------------------


def sha256(path: Path) -> str:
    with open(path, "rb") as file:
        return hashlib.file_digest(file, "sha256").hexdigest()


def _files(folder: Path) -> list[str]:
    """Every file under ``folder`` as a relative POSIX path, sorted (the manifest's own excluded)."""
    found = (p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file() or p.is_symlink())
    return sorted(name for name in found if name not in (MANIFEST, REMOVALS))


def write_manifest(folder: str | Path, files: Iterable[str] | None = None) -> Path:
    """Write ``folder/meta/manifest.json`` (atomically) for ``files`` (default: every file under
    ``folder`` but hidden top-level entries): their size in bytes and SHA-256."""
    folder = Path(folder)
    names = sorted(files) if files is not None else [f for f in _files(folder) if not f.startswith(".")]
    entries = {name: {"size": (folder / name).stat().st_size, "sha256": sha256(folder / name)} for name in names}
    text = json.dumps({"format": MANIFEST_FORMAT, "written_by": _holder(), "files": entries}, indent=2).encode()
    return atomic_write(folder / MANIFEST, lambda file: file.write(text))


def _safe(name: object) -> bool:
    """A manifest entry names a file inside the folder (no absolute path, no ``..``, nothing hidden at the top)."""
    if not isinstance(name, str) or not name:
        return False
    path = PurePosixPath(name)
    return not path.is_absolute() and ".." not in path.parts and not path.parts[0].startswith(".")


def read_manifest(folder: str | Path) -> dict[str, dict] | None:
    """The files of ``folder``'s manifest (name -> size, sha256); None if it has none; an
    :class:`InputError` if it is not a manifest."""
    path = Path(folder) / MANIFEST
    if not path.is_file():
        return None
    try:
        manifest = json.loads(path.read_bytes().decode())
        files = manifest["files"]
        if manifest.get("format") != MANIFEST_FORMAT or not isinstance(files, dict):
            raise ValueError(f"format {manifest.get('format')!r}, expected {MANIFEST_FORMAT!r}")
        for name, entry in files.items():
            if not _safe(name) or not isinstance(entry["size"], int) or not isinstance(entry["sha256"], str):
                raise ValueError(f"bad entry {name!r}")
    except (ValueError, KeyError, TypeError, AttributeError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: not an evoplan manifest ({type(e).__name__}: {e})") from None
    return files


def has_result(folder: str | Path) -> bool:
    """Whether ``folder`` holds anything but the hidden entries of an unfinished first write."""
    folder = Path(folder)
    return folder.is_dir() and any(not p.name.startswith(".") or p.name == COMMIT for p in folder.iterdir())


def settle(folder: str | Path) -> None:
    """Finish the commit a killed writer left in ``folder`` (nothing to do when there is none); an
    :class:`InputError` naming the holder while a live writer is committing."""
    if (Path(folder) / COMMIT).is_dir():
        with FolderLock(folder):
            pass


def verify_manifest(
    folder: str | Path, required: Iterable[str] = (), remedy: str = RERUN, all_files: bool = True
) -> dict[str, dict]:
    """Check ``folder`` against its manifest: each of ``required`` part of the result, and every listed
    file (only the ``required`` ones unless ``all_files``) present with its size and SHA-256; returns the
    manifest's files. Any problem is one :class:`InputError` line naming the folder, the file and ``remedy``."""
    folder, required = Path(folder), list(required)
    settle(folder)
    files = read_manifest(folder)
    if files is None:
        raise InputError(f"{folder}: no {MANIFEST} (written by an older evoplan, or never finished): {remedy}")
    for name in required:
        if name not in files:
            raise InputError(f"{folder}: {name}: not part of the result listed in {MANIFEST}: {remedy}")
    for name, entry in files.items() if all_files else ((name, files[name]) for name in required):
        path = folder / name
        if not path.is_file():
            raise InputError(f"{folder}: {name}: no such file, yet {MANIFEST} lists it (incomplete folder): {remedy}")
        if path.stat().st_size != entry["size"] or sha256(path) != entry["sha256"]:
            raise InputError(
                f"{folder}: {name}: does not match {MANIFEST} (changed since it was written, or from another "
                f"run): {remedy}"
            )
    return files


# --- publishing a unit -------------------------------------------------------------------------


def _fsync_tree(folder: Path) -> None:
    for directory in [folder, *(p for p in folder.rglob("*") if p.is_dir())]:
        fsync_dir(directory)


def _roll_forward(folder: Path) -> None:
    """Step 3 of a commit (idempotent: a killed roll-forward is finished by running it again)."""
    commit = folder / COMMIT
    if (commit / MANIFEST).is_file():
        removals = json.loads((commit / REMOVALS).read_text()) if (commit / REMOVALS).is_file() else []
        parents = {folder}
        for name in _files(commit):
            target = folder / name
            target.parent.mkdir(parents=True, exist_ok=True)
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)  # a folder of the user's where the result has a file
            os.replace(commit / name, target)
            parents.add(target.parent)
            pause_point(f"replaced:{name}")
        for name in removals:
            if _safe(name):
                (folder / name).unlink(missing_ok=True)
        for parent in parents:
            fsync_dir(parent)
        (folder / "meta").mkdir(exist_ok=True)
        os.replace(commit / MANIFEST, folder / MANIFEST)
        fsync_dir(folder / "meta")
    shutil.rmtree(commit)
    fsync_dir(folder)


def _commit(folder: Path, staging: Path) -> None:
    """Steps 2 and 3: the staging folder's files become ``folder``'s result."""
    names = _files(staging)
    previous = read_manifest(folder) or {}
    removals = json.dumps(sorted(set(previous) - set(names))).encode()
    atomic_write(staging / REMOVALS, lambda file: file.write(removals))
    write_manifest(staging, names)
    _fsync_tree(staging)
    os.rename(staging, folder / COMMIT)
    fsync_dir(folder)
    pause_point("committed")
    _roll_forward(folder)


@contextmanager
def publish(folder: str | Path) -> Iterator[Path]:
    """Write ``folder``'s result: yields an empty staging folder to write every file into (under the names
    they have in ``folder``); on a clean exit its files replace the previous result, on an exception they
    are dropped and the previous result stays. Holds the folder's :class:`FolderLock` meanwhile."""
    folder = Path(folder)
    with FolderLock(folder):
        staging = folder / f"{STAGING_PREFIX}{socket.gethostname()}-{os.getpid()}-{secrets.token_hex(4)}"
        staging.mkdir()
        try:
            yield staging
            _commit(folder, staging)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
