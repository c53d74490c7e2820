"""The one timing rule of the benchmarks: the best of a few repeats (the least disturbed by a noisy machine)."""

from __future__ import annotations

import time
from collections.abc import Callable


def best_time(fn: Callable[[], object], repeats: int = 5) -> float:
    """Best-of-``repeats`` wall time of ``fn()``, s."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best
