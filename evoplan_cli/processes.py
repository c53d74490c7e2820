"""Worker processes that die with their parent, interrupts as one exception, and the cores a command may use.

Every worker process (training environments, evaluation episodes, sweep runs) is started with the
``spawn`` method and calls :func:`die_with_parent` first: on Linux the kernel kills it (SIGKILL) when
its parent ends (``prctl(PR_SET_PDEATHSIG)``), elsewhere, and as a second line on Linux, a thread
ends it within :data:`POLL_S` of its parent-pid changing (a dead parent's children are re-parented).
Workers are started with SIGINT ignored (inherited through ``exec``), so that Ctrl-C, which a
terminal sends to the whole process group, reaches only the main process: :func:`signals_raise`
turns SIGINT and SIGTERM there into :class:`Interrupted`, the pools kill their workers on the way
out (:class:`WorkerPool`), and the command line exits with ``128 + signal`` and one line.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from pathlib import Path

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
