"""Benchmark-suite throughput: building a suite and scoring `proposed` on it, projected to the published
1000 x 10 suite (target: scoring in <= 30 min on 2 cores).

Prints JSON (and writes it to ``benchmarks/results/suite.json``). Builds a ``--transfers`` x ``--masses``
suite of ``--recipe`` (default 20 x 10 of the quickstart) with ``evoplan suite build --workers 2`` (or
reads ``--suite DIR``), then scores the trained model ``--model RUN`` (default ``runs/quickstart``, trained
there with ``evoplan train RECIPE`` if it has no model.pt) with ``evoplan suite score --workers 2``
(local executor). Measured: the build's wall time, the scoring's episodes/s as ``score.json`` reports it
(the episodes only), the whole command's wall time (start-up and suite check included) and the CPU
seconds per episode of the same work in this process (``--cpu-transfers`` transfers; independent of
the machine's other load, so the time on 2 idle cores is projected from it too); projected:
the time of the same work on 1000 x 10 cases, extrapolated linearly in the number of cases (at the same
masses per transfer the build's planning scales alike).

    python benchmarks/bench_suite.py [--transfers 20] [--masses 10] [--model runs/quickstart] [--suite DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).parent / "results" / "suite.json"
PUBLISHED = (1000, 10)  # transfers x masses of the published suite
TARGET_S = 1800.0  # scoring the published suite for `proposed` on 2 cores


def evoplan(*args: str) -> float:
    """Run ``evoplan ARGS`` (this interpreter), failing loudly; its wall time, s."""
    start = time.perf_counter()
    result = subprocess.run([sys.executable, "-m", "evoplan_cli.cli", "--quiet", *args], capture_output=True, text=True)
    if result.returncode:
        raise SystemExit(f"evoplan {' '.join(args)} failed: {result.stderr.strip()}")
    return time.perf_counter() - start


def cpu_seconds_per_episode(suite: Path, model: Path, transfers: int) -> float:
    """CPU seconds of this process per episode of ``model`` on the suite's first ``transfers`` transfers,
    scored in-process (the task the workers run; the load of other processes does not count)."""
    from evoplan_cli.suite.score import Entrant, score_transfer, suite_id

    entrant, identity = Entrant("model", str(model)), suite_id(suite)
    score_transfer(str(suite), identity, entrant, 0)  # the suite, model and first path built outside the timing
    start, episodes = time.process_time(), 0
    for transfer in range(1, transfers + 1):
        episodes += len(score_transfer(str(suite), identity, entrant, transfer))
    return (time.process_time() - start) / episodes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", default="recipes/quickstart.yaml")
    parser.add_argument("--transfers", type=int, default=20)
    parser.add_argument("--masses", type=int, default=10)
    parser.add_argument("--model", type=Path, default=Path("runs/quickstart"))
    parser.add_argument("--suite", type=Path, default=None, help="Score this suite instead of building one.")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cpu-transfers", type=int, default=5, help="Transfers scored in-process for the CPU time.")
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    if not (args.model / "model.pt").is_file():
        evoplan("train", args.recipe, "--out", str(args.model))
    with tempfile.TemporaryDirectory(prefix="bench-suite-") as temp:
        build_s = None
        suite = args.suite
        if suite is None:
            suite = Path(temp) / "suite"
            counts = ["--transfers", str(args.transfers), "--masses", str(args.masses)]
            build_s = evoplan(
                "suite", "build", args.recipe, *counts, "--workers", str(args.workers), "--out", str(suite)
            )
        info = json.loads((suite / "suite.json").read_text())
        out = Path(temp) / "score"
        score_s = evoplan(
            "suite", "score", str(suite), "--model", str(args.model), "--workers", str(args.workers), "--out", str(out)
        )
        score = json.loads((out / "score.json").read_text())
        cpu_per_episode = cpu_seconds_per_episode(suite, args.model, args.cpu_transfers)
    cases, published = info["cases"], PUBLISHED[0] * PUBLISHED[1]
    rate = score["throughput"]["episodes_per_s"]
    projected = published / rate
    result = {
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "load_average_1min": {"before": load_before, "after": os.getloadavg()[0]},  # other jobs on the machine
        },
        "recipe": args.recipe,
        "suite": {"transfers": info["transfers"], "masses": info["masses"], "cases": cases, "limit": info["limit"]},
        "build_wall_s": build_s,
        "score": {
            "method": score["method"],
            "workers": score["throughput"]["workers"],
            "episodes_per_s": rate,
            "episodes_wall_s": score["throughput"]["wall_s"],
            "command_wall_s": score_s,
            "time_ratio": score["time_ratio"],
            "cpu_s_per_episode_in_process": cpu_per_episode,
        },
        "projected_1000x10": {
            "note": f"extrapolated linearly from the {cases} cases measured here",
            "score_s": projected,
            "score_command_s": score_s * published / cases,
            "build_s": build_s * published / cases if build_s is not None else None,
            "score_on_2_idle_cores_s": published * cpu_per_episode / 2,
            "target_score_s": TARGET_S,
            "meets_target": projected <= TARGET_S,
        },
    }
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
