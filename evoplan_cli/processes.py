"""Worker processes that die with their parent, interrupts as one exception, and the cores a command may use.

Every worker process (training environments, evaluation episodes, sweep runs) is started with the
``spawn`` method and calls :func:`die_with_parent` first: on Linux the kernel kills it (SIGKILL) when
its parent ends (``prctl(PR_SET_PDEATHSIG)``), elsewhere, and as a second line on Linux, a thread
ends it within :data:`POLL_S` of its parent-pid changing (a dead parent's children are re-parented).
Workers are started with SIGINT ignored (inherited through ``exec``), so that Ctrl-C, which a
terminal sends to the whole process group, reaches only the main process: :func:`signals_raise`
turns SIGINT and SIGTERM there into :class:`Interrupted`, the pools kill their workers on the way
out (:class:`WorkerPool`), and the command line exits with ``128 + signal`` and one line.

Ray tasks (``sweep`` and ``suite score`` with ``--executor ray``) go through :func:`ray_map`, on a fresh
local cluster whose head is a :func:`child_process` (:func:`local_ray_cluster`) or on a given one.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

from evoplan_cli.errors import InputError, RunFailure

POLL_S = 0.2  # s between two looks at the parent's pid
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def cores() -> int:
    """The CPU cores this process may run on (its affinity mask, e.g. a container's or ``taskset``'s share)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


class Interrupted(BaseException):
    """SIGINT (Ctrl-C) or SIGTERM received by the main process; a BaseException, so that no ``except
    Exception`` (a failed sweep run, a worker's error report) mistakes it for a failure."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def _interrupt(signum: int, frame: object) -> None:
    raise Interrupted(signum)


@contextmanager
def signals_raise() -> Iterator[None]:
    """In the main thread: inside, SIGINT and SIGTERM raise :class:`Interrupted` where it is."""
    previous = {signum: signal.signal(signum, _interrupt) for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


@contextmanager
def signals_deferred() -> Iterator[Callable[[], None]]:
    """In the main thread: inside, SIGINT and SIGTERM are only noted; the yielded ``check()`` raises
    :class:`Interrupted` for the first one where it is called (around waits inside extension code, such
    as Ray's, which an exception raised by a handler in the middle would break)."""
    received: list[int] = []
    previous = {
        signum: signal.signal(signum, lambda number, frame: received.append(number))
        for signum in (signal.SIGINT, signal.SIGTERM)
    }

    def check() -> None:
        if received:
            raise Interrupted(received[0])

    try:
        yield check
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _watch(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(POLL_S)
    os._exit(1)


def _signal_at_parent_death(signum: int, parent_pid: int) -> None:
    """This process gets ``signum`` when its parent ends (Linux; kept across ``exec``); it ends now
    if its parent, process ``parent_pid``, has already."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signum, 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before the line above
        os._exit(1)


def die_with_parent(parent_pid: int) -> None:
    """In a worker process (first thing): end when process ``parent_pid`` ends; leave Ctrl-C to it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _signal_at_parent_death(signal.SIGKILL, parent_pid)
    threading.Thread(target=_watch, args=(parent_pid,), name="watch-parent", daemon=True).start()


@contextmanager
def child_process(args: list[str], log: Path, stop_s: float = 10.0) -> Iterator[subprocess.Popen]:
    """The command ``args`` (output into the file ``log``) in a process group of its own, so that a
    terminal's Ctrl-C reaches only this process; sent SIGTERM when this process ends, however it ends
    (Linux, ``PR_SET_PDEATHSIG``), and when the block ends, after which whatever is left of its group
    ``stop_s`` seconds later is killed. For a program that stops its own children on SIGTERM."""
    parent = os.getpid()
    with open(log, "wb") as out:
        process = subprocess.Popen(
            args,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT,
            process_group=0,
            preexec_fn=lambda: _signal_at_parent_death(signal.SIGTERM, parent),
        )
    try:
        yield process
    finally:
        process.terminate()
        try:
            process.wait(stop_s)
        except subprocess.TimeoutExpired:
            pass
        try:
            os.killpg(process.pid, signal.SIGKILL)  # the group keeps its id while any member lives
        except ProcessLookupError:
            pass
        process.wait()


@contextmanager
def sigint_ignored_by_children() -> Iterator[None]:
    """Processes started inside start with SIGINT ignored (a disposition ``exec`` keeps, and which Python
    then leaves alone), so a Ctrl-C during their start-up prints nothing; the main thread only."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _start(parent_pid: int, initializer: Callable[..., None] | None, initargs: tuple) -> None:
    die_with_parent(parent_pid)
    if initializer is not None:
        initializer(*initargs)


class WorkerPool(ProcessPoolExecutor):
    """A process pool of fresh interpreters (``spawn``) whose workers die with this process and are
    killed when the ``with`` block ends by an exception (an interrupt, a failed task): nothing of
    theirs keeps running or writing. ``map`` and ``submit`` as in :class:`ProcessPoolExecutor`."""

    def __init__(self, workers: int, initializer: Callable[..., None] | None = None, initargs: tuple = ()) -> None:
        context = multiprocessing.get_context("spawn")
        super().__init__(workers, context, initializer=_start, initargs=(os.getpid(), initializer, initargs))

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[no-untyped-def, override]
        with sigint_ignored_by_children():  # the pool starts its workers here, on demand
            return super().submit(fn, *args, **kwargs)

    def kill(self) -> None:
        """Kill every worker now and cancel what is queued."""
        processes = list((self._processes or {}).values())
        self.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.kill()
        for process in processes:
            process.join()

    def __exit__(self, exc_type, exc, traceback):  # type: ignore[no-untyped-def]
        if exc_type is not None:
            self.kill()
        return super().__exit__(exc_type, exc, traceback)


@contextmanager
def local_ray_cluster(cpus: int, start_s: float = 300.0) -> Iterator[str]:
    """A fresh single-node Ray cluster of ``cpus`` cores, every process of which ends with this one
    (kill -9 included); yields its address. Its head, ``ray start --block``, is a
    :func:`child_process` (it stops the cluster on SIGTERM) with a temporary
    folder of its own under ``RAY_TMPDIR`` or /tmp (short: Ray's socket paths have a length limit), where
    it writes its address once the cluster is up (within ``start_s`` seconds)."""
    temp = Path(tempfile.mkdtemp(prefix="evoplan-ray-", dir=os.environ.get("RAY_TMPDIR", "/tmp")))
    log = temp / "head.log"
    ray_start = [sys.executable, "-m", "ray.scripts.scripts", "start", "--head", "--block", "--disable-usage-stats"]
    options = {
        "port": 0,
        "num-cpus": cpus,
        "num-gpus": 0,
        "temp-dir": temp,
        "node-ip-address": "127.0.0.1",
        "include-dashboard": "false",
    }
    try:
        with child_process([*ray_start, *(f"--{k}={v}" for k, v in options.items())], log) as head:
            started = time.monotonic()
            address_file = temp / "ray_current_cluster"
            while not (address_file.is_file() and address_file.read_text().strip()):
                if head.poll() is not None or time.monotonic() - started > start_s:
                    lines = log.read_text(errors="replace").strip().splitlines() or ["no output"]
                    raise RunFailure(f"--executor ray: the local Ray cluster did not start: {lines[-1]}")
                time.sleep(0.1)
            yield address_file.read_text().strip()
    finally:
        shutil.rmtree(temp, ignore_errors=True)


def ray_map(
    function: Callable[..., Any], calls: Sequence[tuple], address: str | None, cluster_cpus: int, task_cpus: int = 1
) -> Iterator[Any]:
    """``function(*call)`` for every call as Ray tasks of ``task_cpus`` cores each, the results yielded in
    call order: on a fresh local cluster of ``cluster_cpus`` cores (:func:`local_ray_cluster`), or on the
    cluster at ``address`` (which has its own cores, and which nothing here stops); a caller's own Ray
    connection is used as it is. A task's :class:`InputError` or :class:`RunFailure` is raised here as
    itself; SIGINT and SIGTERM as :class:`Interrupted` between Ray's short waits."""
    try:
        import ray
    except ImportError:
        raise InputError('--executor ray: Ray is not installed (pip install -e ".[ray]")') from None
    with ExitStack() as stack:
        if not ray.is_initialized():  # else a caller's own connection
            joined = address or stack.enter_context(local_ray_cluster(cluster_cpus))
            ray.init(address=joined, log_to_driver=False, configure_logging=False)  # never what RAY_ADDRESS names
            stack.callback(ray.shutdown)  # before the cluster stops
        interrupted = stack.enter_context(signals_deferred())  # (ray.init also replaced our handlers)
        task = ray.remote(num_cpus=task_cpus)(function)
        refs = [task.remote(*call) for call in calls]
        for ref in refs:
            while not ray.wait([ref], timeout=0.5)[0]:  # short waits: a signal is raised here, between them
                interrupted()
            try:
                result = ray.get(ref)
            except ray.exceptions.RayTaskError as e:
                if isinstance(e.cause, (InputError, RunFailure)):
                    raise e.cause from None
                raise
            interrupted()
            yield result
