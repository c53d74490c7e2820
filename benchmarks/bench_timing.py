"""Timing throughput: time parameterization, retimer segments, 1 kHz sampling.

Prints JSON. A random smooth 6-axis path (seeded random walk through joint space) with the DESIGN.md
limits (pi rad/s, 8 rad/s^2) and the default grid (10 intervals per segment). Medians of repeated
calls; absolute figures on a shared machine are noisy.
    python benchmarks/bench_timing.py [--waypoints 50] [--repeats 200]
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

from evoplan_cli.timing import JointPath, Retimer, time_parameterize
from evoplan_cli.timing.actions import PAPER_ACTIONS

ACTION_SCALES = tuple(float(c) for c in PAPER_ACTIONS.scales)


def _median_seconds(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--waypoints", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    waypoints = np.cumsum(rng.normal(scale=0.3, size=(args.waypoints, 6)), axis=0)
    velocity, acceleration = np.full(6, np.pi), np.full(6, 8.0)
    path = JointPath(waypoints)

    parameterize_s = _median_seconds(lambda: time_parameterize(path, velocity, acceleration), args.repeats)
    spline_s = _median_seconds(lambda: JointPath(waypoints), args.repeats)
    retimer_s = _median_seconds(lambda: Retimer(path, velocity, acceleration), max(args.repeats // 4, 1))

    retimer = Retimer(path, velocity, acceleration)
    new_scale_s = _median_seconds(lambda: retimer.constraints.at_scale(np.full(retimer.grid.n_intervals, 0.55)), 50)
    for scale in ACTION_SCALES:
        retimer.limits(scale)
    scales = rng.choice(ACTION_SCALES, retimer.n_segments)

    def stream() -> None:
        sdot = 0.0
        for k, scale in enumerate(scales):
            sdot = retimer.segment(k, sdot, scale).sdot_end

    segment_s = _median_seconds(stream, max(args.repeats // 4, 1)) / retimer.n_segments

    trajectory = retimer.original
    ticks = np.arange(0.0, trajectory.duration, 1e-3)
    sample_s = _median_seconds(lambda: trajectory.sample(ticks), max(args.repeats // 4, 1))

    print(
        json.dumps(
            {
                "machine": platform.processor() or platform.machine(),
                "numpy": np.__version__,
                "waypoints": args.waypoints,
                "grid_points": retimer.grid.n_intervals + 1,
                "trajectory_duration_s": trajectory.duration,
                "time_parameterize_median_ms": 1e3 * parameterize_s,
                "joint_path_spline_median_ms": 1e3 * spline_s,
                "retimer_construction_median_ms": 1e3 * retimer_s,
                "retimer_new_scale_median_ms": 1e3 * new_scale_s,
                "retimer_segment_median_us": 1e6 * segment_s,
                "retimer_segments_per_s": 1.0 / segment_s,
                "sample_ticks": len(ticks),
                "sample_call_median_ms": 1e3 * sample_s,
                "samples_per_s": len(ticks) / sample_s,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
