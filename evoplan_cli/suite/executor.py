"""The suite's episodes run one task per transfer: in this process, a local process pool or as Ray tasks.

Every task is independent and seeded, and the results are gathered in task order, so the output does
not depend on the executor or the number of workers. A task's function keeps what it builds (the cell,
its runner, the policy) per process, so a worker builds them once.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from concurrent.futures.process import BrokenProcessPool
from contextlib import ExitStack
from typing import Any

from evoplan_cli.errors import RunFailure
from evoplan_cli.processes import WorkerPool, ray_map
from evoplan_cli.progress import Progress

EXECUTORS = ("local", "ray")


def map_transfers(
    function: Callable[..., list],
    calls: Sequence[tuple],
    stage: str,
    episodes: int,
    workers: int,
    executor: str = "local",
) -> list[list]:
    """``function(*call)`` for every call (one per transfer, each a list of per-episode results), in call
    order, on ``workers`` processes (1: this one) or a local Ray cluster of ``workers`` cores; a progress
    bar over the ``episodes`` episodes (the results' lengths)."""
    with ExitStack() as stack:
        results: Iterable[Any]
        if executor == "ray":
            results = ray_map(function, calls, None, workers)
        elif workers <= 1 or len(calls) <= 1:
            results = (function(*call) for call in calls)
        else:  # fresh interpreters that die with this one
            pool = stack.enter_context(WorkerPool(min(workers, len(calls))))
            results = pool.map(function, *zip(*calls))
        bar, done, gathered = Progress(stage, episodes, "episodes"), 0, []
        try:
            for result in results:
                gathered.append(result)
                done += len(result)
                bar.update(done)
        except BrokenProcessPool:
            raise RunFailure(
                f"{stage}: a worker process died (killed, or out of memory); rerun, or with --workers 1"
            ) from None
        bar.close()
        return gathered
