"""The grid of a sweep: seeds x recipe settings, one run per combination.

``--seeds 0-4`` (or ``0,2,7``) and ``--set train.lr=1e-3,3e-4`` (comma-separated values, each parsed
as YAML by the recipe loader) expand to runs named by their settings, e.g. ``seed=0,train.lr=0.001``;
the name is the run's partition value in the merged dataset and its folder under ``runs/``.
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass, field

from evoplan_cli.errors import InputError
from evoplan_cli.inputs import SEED_MAX

#: The most runs a sweep may have (seeds x settings).
MAX_RUNS = 10_000


@dataclass(frozen=True)
class RunSpec:
    seed: int
    settings: tuple[tuple[str, str], ...] = field(default=())  # swept (key, value text), in --set order

    @property
    def run_id(self) -> str:
        return ",".join([f"seed={self.seed}", *(f"{k}={v}" for k, v in self.settings)])

    @property
    def folder_name(self) -> str:
        """``run_id`` with every character a file system or a hive partition dislikes replaced."""
        return re.sub(r"[^A-Za-z0-9._=,+-]", "_", self.run_id)

    def overrides(self) -> list[str]:
        return [f"seed={self.seed}", *(f"{k}={v}" for k, v in self.settings)]


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` -> [0, 1, 2, 3, 4]; ``"0,2,7"`` -> [0, 2, 7]; ranges and lists may mix.

    Seeds lie in [0, :data:`~evoplan_cli.inputs.SEED_MAX`] and a sweep has at most :data:`MAX_RUNS` of them.
    """
    seeds: list[int] = []
    try:
        for part in text.split(","):
            low, sep, high = part.strip().partition("-")
            first, last = (int(low), int(high)) if sep else (int(low), int(low))
            if not 0 <= first <= last <= SEED_MAX:
                raise InputError(f"--seeds: {part.strip()}: need seeds 0 <= low <= high <= {SEED_MAX}")
            if len(seeds) + last - first + 1 > MAX_RUNS:
                raise InputError(f"--seeds: more than {MAX_RUNS} seeds in '{text}'")
            seeds.extend(range(first, last + 1))
    except ValueError:
        raise InputError(f"--seeds: expected e.g. 0-4 or 0,2,7, got '{text}'") from None
    if len(set(seeds)) != len(seeds):
        raise InputError(f"--seeds: need distinct seeds, got '{text}'")
    return seeds


def parse_grid(sets: tuple[str, ...] | list[str]) -> list[tuple[str, list[str]]]:
    """``["train.lr=1e-3,3e-4"]`` -> ``[("train.lr", ["1e-3", "3e-4"])]``."""
    grid = []
    for text in sets:
        key, sep, values = text.partition("=")
        if not sep or not key or not values:
            raise InputError(f"--set {text}: expected key.sub=v1,v2,...")
        if key == "seed":
            raise InputError("--set seed=...: sweep seeds with --seeds")
        grid.append((key, values.split(",")))
    return grid


def expand(seeds: list[int], grid: list[tuple[str, list[str]]]) -> list[RunSpec]:
    """Every combination: settings outermost, seeds innermost (at most :data:`MAX_RUNS`)."""
    if math.prod([len(seeds), *(len(values) for _, values in grid)]) > MAX_RUNS:
        raise InputError(f"--seeds, --set: more than {MAX_RUNS} runs in the grid")
    keys = [k for k, _ in grid]
    combos = itertools.product(*(values for _, values in grid))
    return [RunSpec(seed, tuple(zip(keys, combo))) for combo in combos for seed in seeds]
