"""Progress of long work: a tqdm bar (count, rate, ETA) on stderr when stderr is a terminal; otherwise
nothing while the work runs and one summary line when it ends; nothing at all with ``quiet`` or after
:func:`set_quiet` (``evoplan --quiet COMMAND``)."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import IO, TypeVar

from tqdm import tqdm

T = TypeVar("T")
_quiet = False  # the command line's --quiet: no progress output anywhere in this process


def set_quiet(quiet: bool) -> None:
    """No progress bars or summary lines at all in this process (``evoplan --quiet``)."""
    global _quiet
    _quiet = quiet


class Progress:
    """``total`` steps of ``unit`` (e.g. episodes) named ``stage``; :meth:`update` with the steps done."""

    def __init__(self, stage: str, total: int, unit: str, quiet: bool = False, stream: IO[str] | None = None) -> None:
        self.stage, self.total, self.unit, self.quiet = stage, total, unit, quiet or _quiet
        self.stream = stream if stream is not None else sys.stderr
        self.started, self.done, self.first = time.perf_counter(), 0, None
        interactive = not self.quiet and self.stream.isatty()
        self.bar = (
            tqdm(total=total, desc=stage, unit=f" {unit}", file=self.stream, dynamic_ncols=True)
            if interactive
            else None
        )

    def update(self, done: int, **status: float | str) -> None:
        """``done`` steps finished so far (of ``total``); ``status`` shown beside the bar."""
        self.first = done if self.first is None else self.first
        if self.bar is not None:
            self.bar.update(done - self.bar.n)
            if status:
                self.bar.set_postfix(status, refresh=False)
        self.done = done

    def close(self) -> None:
        """End the bar, or print the stage's summary line (not a terminal, not quiet)."""
        if self.bar is not None:
            self.bar.close()
        elif not self.quiet:
            wall = time.perf_counter() - self.started
            rate = self.done / max(wall, 1e-9)
            print(
                f"{self.stage}: {self.done}/{self.total} {self.unit} in {wall:.1f} s ({rate:.2f} {self.unit}/s)",
                file=self.stream,
                flush=True,
            )

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def tracked(items: Iterable[T], stage: str, total: int, unit: str) -> Iterator[T]:
    """``items`` (``total`` of them), with their :class:`Progress` as they are consumed; the summary line
    only when all of them were (an exception in between prints none)."""
    bar = Progress(stage, total, unit)
    for done, item in enumerate(items, 1):
        yield item
        bar.update(done)
    bar.close()
