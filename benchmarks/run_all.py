"""Run every benchmark, keep its JSON in ``benchmarks/results/``, and rewrite ``benchmarks/README.md``.

    python benchmarks/run_all.py            # all benchmarks (several minutes on 2 cores)
    python benchmarks/run_all.py --only plant timing
    python benchmarks/run_all.py --summarize-only

Each ``bench_<name>.py`` prints one JSON object; ratios in it are measured side by side in the same run.
The page lists, per benchmark, what it measures (the script's first docstring paragraph), the command, and
its scalar figures (nested keys joined by dots); the full JSON stays in ``results/<name>.json``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"


def _flatten(value: object, prefix: str = "") -> list[tuple[str, object]]:
    if isinstance(value, dict):
        return [item for key, v in value.items() for item in _flatten(v, f"{prefix}{key}.")]
    if isinstance(value, (int, float, str, bool)) or value is None:
        return [(prefix[:-1], value)]
    return []  # lists (per-mass tables) stay in the JSON file


def _first_paragraph(script: Path) -> str:
    text = script.read_text()
    return " ".join(text.split('"""')[1].strip().split("\n\n")[0].split()) if '"""' in text else ""


def summarize() -> str:
    lines = [
        "# Benchmarks",
        "",
        "Latest results of every benchmark script on this project's machine (2 cores). Rerun with",
        "`python benchmarks/run_all.py`; each figure comes from `results/<name>.json`. Rates vary with machine",
        "load; ratios are measured side by side in one run.",
        "",
    ]
    for script in sorted(HERE.glob("bench_*.py")):
        name = script.stem.removeprefix("bench_")
        result = RESULTS / f"{name}.json"
        lines += [f"## {name}", "", _first_paragraph(script), "", f"`python benchmarks/{script.name}`", ""]
        if not result.is_file():
            lines += ["(not run yet)", ""]
            continue
        data = json.loads(result.read_text())
        lines += ["| figure | value |", "|---|---|"]
        for key, value in _flatten(data):
            shown = f"{value:.4g}" if isinstance(value, float) else str(value)
            lines.append(f"| `{key}` | {shown} |")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--only", nargs="*", default=None, help="Benchmark names (e.g. plant timing).")
    parser.add_argument("--summarize-only", action="store_true")
    args = parser.parse_args()
    RESULTS.mkdir(exist_ok=True)
    if not args.summarize_only:
        for script in sorted(HERE.glob("bench_*.py")):
            name = script.stem.removeprefix("bench_")
            if args.only and name not in args.only:
                continue
            print(f"running {script.name} ...", file=sys.stderr, flush=True)
            proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=HERE.parent)
            if proc.returncode != 0:
                print(f"{script.name} failed:\n{proc.stderr[-2000:]}", file=sys.stderr)
                continue
            data = json.loads(proc.stdout[proc.stdout.index("{") :])
            data.setdefault("measured_at", datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"))
            (RESULTS / f"{name}.json").write_text(json.dumps(data, indent=1) + "\n")
    (HERE / "README.md").write_text(summarize())


if __name__ == "__main__":
    main()
