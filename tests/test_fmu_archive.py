"""FMU archives: size limits checked before unpacking, one unpacked folder per archive content in the user
cache, shared by every instance and process, and never a broken entry after a kill.

Each test gets an empty cache (``XDG_CACHE_HOME`` in ``tmp_path``); the kills and races run in
subprocesses that pause at the point under test (a patched ``os.rename`` or zip member writer).
"""

from __future__ import annotations

import hashlib
import re
import signal
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from evoplan_run import evoplan

from evoplan_cli.errors import InputError
from evoplan_cli.fmu import build_fmu, open_fmu, resolve_channels
from evoplan_cli.fmu.archive import MAX_MEMBERS, MAX_UNPACKED_BYTES, STAGING, unpacked
from evoplan_cli.fmu.cosim import CoSimulation
from evoplan_cli.paths import FMUS_DIR
from evoplan_cli.plant import Payload, Plant

DT = 1e-3


@pytest.fixture(scope="module")
def fmu_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_fmu(FMUS_DIR / "suction_gripper", tmp_path_factory.mktemp("fmu") / "suction_gripper.fmu")


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The FMU cache of this test (empty), for this process and its subprocesses."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache" / "evoplan" / "fmu"


def assert_complete(entry: Path, fmu_file: Path) -> None:
    """``entry`` holds exactly the archive's members, byte for byte."""
    with zipfile.ZipFile(fmu_file) as archive:
        members = {m.filename: archive.read(m) for m in archive.infolist() if not m.is_dir()}
    files = {p.relative_to(entry).as_posix(): p.read_bytes() for p in entry.rglob("*") if p.is_file()}
    assert files == members


def with_members(fmu_file: Path, target: Path, add) -> Path:
    """A copy of the FMU with extra members written by ``add(archive)``."""
    with zipfile.ZipFile(fmu_file) as source, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as copy:
        for name in source.namelist():
            copy.writestr(name, source.read(name))
        add(copy)
    return target


def zip_bomb(archive: zipfile.ZipFile) -> None:
    """One resource of zeros just over the limit: about 1000:1 deflated."""
    chunk = bytes(2**20)
    with archive.open("resources/zeros.bin", "w", force_zip64=True) as member:
        for _ in range(MAX_UNPACKED_BYTES // len(chunk) + 1):
            member.write(chunk)


def many_files(archive: zipfile.ZipFile) -> None:
    for i in range(MAX_MEMBERS):
        archive.writestr(f"resources/{i}.txt", "")


@pytest.mark.parametrize(("add", "message"), [(zip_bomb, "MiB unpacked (at most 256 MiB)"), (many_files, "files in")])
def test_an_archive_too_large_unpacked_is_refused_before_anything_is_read(fmu_file, tmp_path, cache, add, message):
    bomb = with_members(fmu_file, tmp_path / "bomb.fmu", add)
    assert bomb.stat().st_size < 2 * 2**20  # small on disk
    for command in ("info", "check"):
        result = evoplan("fmu", command, str(bomb))
        assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
        assert str(bomb) in result.stderr and message in result.stderr
    with pytest.raises(InputError, match=re.escape(message)):
        open_fmu(bomb)
    assert not cache.exists()


def cosimulation(fmu_file: Path, ur5: Plant, mass: float, seed: int) -> CoSimulation:
    fmu = open_fmu(fmu_file)
    channels = resolve_channels(fmu)
    cosim = CoSimulation(fmu, DT, channels.inputs, channels.outputs, channels.attached)
    rest = np.zeros(12)
    rest[5] = 9.81  # tool down at rest
    cosim.start(channels.payload_parameters(ur5, Payload(mass), seed), rest)
    return cosim


def test_instances_share_one_unpacked_folder_per_archive_content(fmu_file, ur5, tmp_path, cache, monkeypatch):
    extract = fmpy.extract
    calls = []
    monkeypatch.setattr(fmpy, "extract", lambda *a, **k: calls.append(a) or extract(*a, **k))
    first = cosimulation(fmu_file, ur5, 1.0, 0)
    copy = tmp_path / "elsewhere" / "same.fmu"
    copy.parent.mkdir()
    copy.write_bytes(fmu_file.read_bytes())
    second, third = cosimulation(fmu_file, ur5, 2.0, 1), cosimulation(copy, ur5, 3.0, 2)
    assert len(calls) == 1  # the second instance and the copy did not unpack again
    sha256 = hashlib.sha256(fmu_file.read_bytes()).hexdigest()
    assert [p.name for p in cache.iterdir()] == [sha256]
    assert (
        first.slave.unzipDirectory == second.slave.unzipDirectory == third.slave.unzipDirectory == str(cache / sha256)
    )
    assert_complete(cache / sha256, fmu_file)


def test_instances_of_one_loaded_binary_keep_their_own_state(fmu_file: Path, ur5: Plant, cache: Path) -> None:
    """Two instances stepped in turn give what each gives alone: the shared library keeps its state per instance."""
    steps = np.zeros((200, 12))
    steps[:, 5] = 9.81
    steps[:, 0] = np.where(np.arange(200) < 50, 3.0, -2.0)  # m/s^2 along the sensor's x
    light, heavy = cosimulation(fmu_file, ur5, 1.0, 0), cosimulation(fmu_file, ur5, 4.0, 7)
    interleaved = {"light": [], "heavy": []}
    for k in range(0, 200, 10):
        interleaved["light"].append(light.advance(steps[k : k + 10])[0])
        interleaved["heavy"].append(heavy.advance(steps[k : k + 10])[0])
    alone_light = cosimulation(fmu_file, ur5, 1.0, 0).advance(steps)[0]
    alone_heavy = cosimulation(fmu_file, ur5, 4.0, 7).advance(steps)[0]
    np.testing.assert_array_equal(np.vstack(interleaved["light"]), alone_light)
    np.testing.assert_array_equal(np.vstack(interleaved["heavy"]), alone_heavy)
    assert np.abs(alone_heavy[:, 0]).max() > 3 * np.abs(alone_light[:, 0]).max()  # the two differ


def test_an_fmu_that_allows_one_instance_per_process_gets_only_one(fmu_file, ur5, tmp_path, cache) -> None:
    once = tmp_path / "once.fmu"
    with zipfile.ZipFile(fmu_file) as source, zipfile.ZipFile(once, "w") as copy:
        for name in source.namelist():
            data = source.read(name)
            if name == "modelDescription.xml":
                data = data.replace(b"<CoSimulation ", b'<CoSimulation canBeInstantiatedOnlyOncePerProcess="true" ')
            copy.writestr(name, data)
    first = cosimulation(once, ur5, 1.0, 0)
    with pytest.raises(InputError, match="once.fmu: canBeInstantiatedOnlyOncePerProcess"):
        cosimulation(once, ur5, 1.0, 0)
    del first  # freed: the next one may start
    cosimulation(once, ur5, 1.0, 0)


#: A child process that unpacks sys.argv[1] and pauses, per sys.argv[2], where the test says.
CHILD = textwrap.dedent(
    """
    import os, sys, time, zipfile
    from pathlib import Path
    from evoplan_cli.fmu.archive import open_fmu, unpacked

    path, pause = sys.argv[1], sys.argv[2]
    rename, extract_member = os.rename, zipfile.ZipFile._extract_member

    def pause_here():
        print("paused", flush=True)
        time.sleep(600)

    def rename_when_all_staged(src, dst):  # pause == "race:FOLDER:N": rename once N processes have staged
        _, folder, n = pause.split(":")
        (Path(folder) / str(os.getpid())).touch()
        deadline = time.monotonic() + 60
        while len(list(Path(folder).iterdir())) < int(n) and time.monotonic() < deadline:
            time.sleep(0.01)
        rename(src, dst)

    extracted = []

    def second_member_pauses(self, *args):
        extracted.append(args[0])
        if len(extracted) == 2:
            pause_here()
        return extract_member(self, *args)

    if pause == "before-rename":
        os.rename = lambda src, dst: pause_here()
    elif pause == "mid-extract":
        zipfile.ZipFile._extract_member = second_member_pauses
    else:
        os.rename = rename_when_all_staged
    print(unpacked(open_fmu(path)), flush=True)
    """
)


def child(fmu_file: Path, pause: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", CHILD, str(fmu_file), pause], stdout=subprocess.PIPE, text=True)


def test_concurrent_unpacks_from_two_processes_give_one_complete_folder(fmu_file, tmp_path, cache) -> None:
    barrier = tmp_path / "staged"
    barrier.mkdir()
    children = [child(fmu_file, f"race:{barrier}:2") for _ in range(2)]
    entries = [c.communicate(timeout=120)[0].strip() for c in children]
    assert [c.returncode for c in children] == [0, 0]
    assert len(list(barrier.iterdir())) == 2  # both had unpacked when the first renamed
    sha256 = hashlib.sha256(fmu_file.read_bytes()).hexdigest()
    assert entries == [str(cache / sha256)] * 2
    assert [p.name for p in cache.iterdir()] == [sha256]  # the loser's staging folder is gone
    assert_complete(cache / sha256, fmu_file)


@pytest.mark.parametrize("pause", ["mid-extract", "before-rename"])
def test_a_kill_during_unpack_leaves_no_entry_and_the_next_unpack_is_complete(fmu_file, cache, pause) -> None:
    killed = child(fmu_file, pause)
    assert killed.stdout.readline() == "paused\n"
    killed.send_signal(signal.SIGKILL)
    killed.wait(timeout=30)
    (staging,) = cache.iterdir()
    assert staging.name.startswith(STAGING) and any(staging.rglob("*"))  # what the kill left: unpacked in part
    entry = unpacked(open_fmu(fmu_file))
    assert [p.name for p in cache.iterdir()] == [entry.name]  # the orphan is removed, never used
    assert_complete(entry, fmu_file)
