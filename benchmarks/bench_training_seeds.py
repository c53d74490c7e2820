"""The learned policy's quality over training seeds: this checkout against another, side by side.

For each training seed, ``evoplan train RECIPE --set train.seed=S`` with each checkout (in a child process,
that checkout's ``evoplan_cli`` first on PYTHONPATH; the transfer pool planned once and copied, it does not
depend on the training seed), then every model on the evaluation meander at ``--trials`` masses (``proposed``
and ``oracle``, this checkout's evaluation, one mass seed for all). Prints JSON: per run T / oracle (mean
time over the oracle's), the worst 0.5 kg bin, violating runs and drops, the 4.89 kg case; per checkout
mean and standard deviation over the seeds; and the learning curves (return, violating share, time ratio
per 1000 training episodes, mean over the seeds). A run folder that already holds a model is evaluated,
not retrained (``--keep``), so the comparison can be extended seed by seed.

    python benchmarks/bench_training_seeds.py --against MAIN_CHECKOUT --seeds 0-4 --out runs/seeds [--trials 200]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

REPOSITORY = Path(__file__).resolve().parents[1]  # the checkout this script belongs to


def seeds(text: str) -> list[int]:
    """``0-4`` or ``0,2,5``."""
    if "-" in text:
        low, high = text.split("-")
        return list(range(int(low), int(high) + 1))
    return [int(s) for s in text.split(",")]


def evoplan(code: Path, *arguments: str) -> None:
    """One ``evoplan`` command with the checkout ``code``, run in it; its stderr on failure."""
    environment = os.environ | {"PYTHONPATH": str(code.resolve())}
    done = subprocess.run(
        [sys.executable, "-m", "evoplan_cli.cli", *arguments], env=environment, capture_output=True, cwd=code
    )
    if done.returncode:
        raise SystemExit(f"{code}: evoplan {' '.join(arguments)} failed: {done.stderr.decode()[-2000:]}")


def train(code: Path, recipe: str, seed: int, out: Path, pools: Path | None, keep: bool) -> Path:
    """The model of ``seed`` trained with ``code`` into ``out`` (the pool copied from ``pools`` if given)."""
    if keep and (out / "model.pt").exists():
        return out
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    if pools is not None:
        shutil.copytree(pools, out / "pools")
    evoplan(code, "train", recipe, "--set", f"train.seed={seed}", "--out", str(out.resolve()), "--quiet")
    return out


def meander_quality(run: Path, recipe: str, trials: int) -> dict:
    """``run``'s model on the meander at ``trials`` masses beside the oracle (this checkout's evaluation)."""
    out = run.with_name(run.name + f"-meander{trials}")
    evoplan(
        REPOSITORY,
        "eval",
        recipe,
        "--model",
        str(run.resolve()),
        "--set",
        "eval.transfers=0",
        "--set",
        f"eval.trials={trials}",
        "--set",
        "eval.seed=7",
        "--set",
        "eval.methods=[proposed, oracle]",
        "--out",
        str(out.resolve()),
    )
    summary = json.loads((out / "summary.json").read_text())
    proposed, oracle = summary["methods"]["proposed"], summary["methods"]["oracle"]
    bins = [r.get("proposed_over_oracle", r.get("proposed_over_limit")) for r in summary["ratios"]]
    return {
        "t_over_oracle": proposed["mean_time_s"] / oracle["mean_time_s"],
        "mean_time_s": proposed["mean_time_s"],
        "worst_bin": max(bins),
        "per_bin": bins,
        "violating_runs": proposed["violating_episodes"],
        "drops": proposed["drops"],
        "case_4_89_kg_s": summary["case"]["methods"]["proposed"]["time_s"],
    }


def learning_curve(run: Path) -> dict[str, list[float]]:
    """Return, violating share and time ratio per 1000 training episodes."""
    log = pq.read_table(run / "train_log.parquet").to_pandas()
    block = log.episode_index // 1000
    return {
        "return": log["return"].groupby(block).mean().tolist(),
        "violating": (log.violations > 0).groupby(block).mean().tolist(),
        "time_ratio": log.time_ratio.groupby(block).mean().tolist(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", default="recipes/paper-ur5.yaml")
    parser.add_argument("--against", required=True, help="The other checkout (the old code).")
    parser.add_argument("--seeds", default="0-4", type=seeds)
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--out", default="runs/seeds", help="Folder of the runs (one per checkout and seed).")
    parser.add_argument("--pools", help="A run's pools/ folder to copy into every run (else each plans its own).")
    parser.add_argument("--keep", action="store_true", help="Evaluate a run folder that holds a model as it is.")
    args = parser.parse_args()
    codes = {"new": REPOSITORY, "old": Path(args.against)}
    pools = Path(args.pools) if args.pools else None
    report: dict = {
        "recipe": args.recipe,
        "trials": args.trials,
        "seeds": args.seeds,
        "code": {name: str(code.resolve()) for name, code in codes.items()},
        "runs": {},
        "summary": {},
    }
    for name, code in codes.items():
        runs = [train(code, args.recipe, s, Path(args.out) / f"{name}-s{s}", pools, args.keep) for s in args.seeds]
        quality = [meander_quality(run, args.recipe, args.trials) for run in runs]
        curves = [learning_curve(run) for run in runs]
        report["runs"][name] = {str(s): {**q, "learning_curve": c} for s, q, c in zip(args.seeds, quality, curves)}
        report["summary"][name] = {
            key: {"mean": float(np.mean([q[key] for q in quality])), "std": float(np.std([q[key] for q in quality]))}
            for key in ("t_over_oracle", "worst_bin", "violating_runs", "drops", "case_4_89_kg_s")
        } | {
            "learning_curve_mean": {
                key: np.mean([c[key] for c in curves], axis=0).round(5).tolist() for key in curves[0]
            }
        }
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
