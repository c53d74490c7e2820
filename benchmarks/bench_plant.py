"""Strut-wrench throughput beside a bare `pinocchio.rnea` loop, measured in the same run.

Prints JSON. The figure of merit is the ratio (wrench evaluations per second / rnea calls per second),
since absolute rates on a shared 2-core machine are noisy.
    python benchmarks/bench_plant.py [--n 20000]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pinocchio as pin
from timer import best_time

from evoplan_cli.plant import load_plant, strut_wrench


def _rate(fn, n: int, repeats: int = 5) -> float:
    """Best-of-``repeats`` calls per second of ``fn`` that handles ``n`` samples per call."""
    return n / best_time(fn, repeats)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--n", type=int, default=20000)
    parser.add_argument("--robot", default="ur5")
    args = parser.parse_args()
    plant = load_plant(args.robot)
    plant.set_payload(2.5)
    rng = np.random.default_rng(0)
    q, v, a = (rng.uniform(-2, 2, size=(args.n, plant.nq)) for _ in range(3))
    model, data = plant.model, plant.data

    def bare_rnea() -> None:
        for i in range(args.n):
            pin.rnea(model, data, q[i], v[i], a[i])

    single_n = min(args.n, 2000)

    def single() -> None:
        for i in range(single_n):
            strut_wrench(plant, q[i], v[i], a[i])

    rnea = _rate(bare_rnea, args.n)
    batched = _rate(lambda: strut_wrench(plant, q, v, a), args.n)
    one = _rate(single, single_n)
    print(
        json.dumps(
            {
                "robot": args.robot,
                "samples": args.n,
                "rnea_calls_per_s": round(rnea),
                "strut_wrench_batched_per_s": round(batched),
                "strut_wrench_single_per_s": round(one),
                "ratio_batched_to_rnea": round(batched / rnea, 3),
                "ratio_single_to_rnea": round(one / rnea, 3),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
