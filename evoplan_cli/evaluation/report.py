"""The report (`evoplan report`): ``report.md`` with the claims checked, the tables and the figures.

RUN_DIR is a training run folder with an ``eval/`` folder inside (what ``evoplan eval`` writes by
default), or an evaluation folder itself. Figures go to ``<eval>/figures/``; ``report.md`` to RUN_DIR.
An evaluation with ``summary.json`` gets the Section IV report; one with ``transfer_study.json`` (the
weights study, :mod:`evoplan_cli.evaluation.transfer_study`) the Section V report. The evaluation
folder must match its ``meta/manifest.json`` (:func:`~evoplan_cli.data.verify_manifest`); the figures
are published as a result of their own (``figures/meta/manifest.json``).
"""

from __future__ import annotations

import os
from pathlib import Path

from evoplan_cli.data import atomic_write, publish, read_manifest, read_table, settle, verify_manifest
from evoplan_cli.errors import InputError
from evoplan_cli.evaluation.figures import (
    action_rates_figure,
    force_at_case_figure,
    gap_figure,
    plants_figure,
    sensor_by_mass_figure,
    transport_time_figure,
    weights_figure,
)
from evoplan_cli.evaluation.runner import METHODS
from evoplan_cli.evaluation.summary import HELDOUT, MEANDER, SUMMARY_FILE, rate_text, read_summary, summary_bins
from evoplan_cli.evaluation.transfer_study import STUDY_FILE, read_study

FIGURES = {  # file name -> caption
    "fig7_action_rate_by_mass.png": "Selected action rate by mass (paper Fig. 7)",
    "fig8_sensor_by_mass.png": "Mean peak acceleration and force by mass, original vs proposed (paper Fig. 8)",
    "fig9_force_at_case.png": "Strut force over time at the case mass (paper Fig. 9)",
    "transport_time_by_mass.png": "Transport time by mass, every method",
    "plants_by_mass.png": "Time and peak shear against mass per plant, with the plant's limit",
}


def eval_folder(run_dir: Path) -> tuple[Path, str]:
    """The evaluation folder of ``run_dir`` (``run_dir/eval``, or ``run_dir`` itself) and its contract
    file (``summary.json`` or ``transfer_study.json``), checked against the folder's manifest."""
    for folder in (run_dir / "eval", run_dir):
        settle(folder)
        listed = read_manifest(folder)
        for contract in (SUMMARY_FILE, STUDY_FILE):
            if contract in listed if listed is not None else (folder / contract).is_file():
                verify_manifest(folder, (contract, "episodes.parquet", "ticks.parquet"), remedy="re-run `evoplan eval`")
                return folder, contract
    raise InputError(
        f"{run_dir}: no {SUMMARY_FILE} or {STUDY_FILE} in it or in {run_dir / 'eval'} (run `evoplan eval` first)"
    )


def _final(path: Path, staging: Path, folder: Path) -> Path:
    """Where a file drawn into ``staging`` lies once published in ``folder``."""
    return folder / path.relative_to(staging)


def _value(x: object) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.3g}" if abs(x) < 1e-2 or abs(x) >= 1e3 else f"{x:.2f}"
    return str(x)


def _table(header: list[str], rows: list[list[object]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_value(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def _bin(b: dict) -> str:
    return f"{b['mass_lo_kg']:.1f}–{b['mass_hi_kg']:.1f}"


def _verdict(passed: bool | None) -> str:
    return {True: "**pass**", False: "**FAIL**", None: "not measurable"}[passed]


PATH_SET_TITLES = {MEANDER: "the meander (random trials)", HELDOUT: "the held-out RRT transfers"}


def _share(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.0f} %"


def path_set_table(path_set: dict, methods: list[str]) -> str:
    """Every method per mass bin (and over all masses) on one path set: time over the plant's limit's,
    violating runs and drops with 95 % Wilson intervals, violating runs where the method can and cannot reach the
    limit, and (proposed) its share of strongest actions where it cannot."""
    header = [
        "mass (kg)",
        "method",
        "runs",
        f"T / {path_set['limit']}",
        "violating runs",
        "drops",
        "violating, reachable",
        "violating, unreachable",
        "strongest action, unreachable",
    ]
    groups = [(_bin(b), b["methods"]) for b in path_set["by_mass"]] + [("all", path_set["methods"])]
    rows = [
        [
            label,
            m,
            st["runs"],
            st["time_over_limit"],
            rate_text(st["violating"]),
            rate_text(st["drops"]),
            rate_text(st["violating_reachable"]),
            rate_text(st["violating_unreachable"]),
            _share(st["strongest_share_unreachable"]),
        ]
        for label, stats in groups
        for m, st in ((m, stats[m]) for m in methods if m in stats)
        if st["runs"]
    ]
    return _table(header, rows)


def path_sets_text(summary: dict, methods: list[str]) -> str:
    """The path-set section of the report: one table per path set."""
    parts = []
    for name, path_set in summary["path_sets"].items():
        title = PATH_SET_TITLES.get(name, name)
        count = path_set["transfers"]
        asked = f" (of {summary['heldout_requested']} asked for)" if name == HELDOUT else ""
        parts.append(f"### On {title}: {count} path{'s' * (count != 1)}{asked}\n\n{path_set_table(path_set, methods)}")
    return "\n\n".join(parts)


def plants_text(summary: dict, methods: list[str]) -> str:
    """One table per plant the trials ran on (its limit, the FMU parameters the recipe set)."""
    parts = []
    for name, plant in summary["plants"].items():
        set_ = ", ".join(f"{k} = {v:g}" for k, v in plant["parameters"].items()) or "none"
        parts.append(
            f"### The {name} plant (limit `{plant['limit']}`; parameters set: {set_})\n\n"
            f"{path_set_table(plant['meander'], methods)}"
        )
    return "\n\n".join(parts)


def report_text(summary: dict, figures: dict[str, str]) -> str:
    """The report as Markdown; ``figures`` maps captions to paths relative to the report."""
    s, labels = summary, summary["action_labels"]
    case_mass = s["case"]["mass_kg"]
    methods = [m for m in METHODS if m in s["methods"]]
    claims = _table(
        ["claim", "paper", "measured", "result"],
        [
            [
                c["statement"],
                c["paper"],
                ", ".join(f"{k} = {_value(v)}" for k, v in c["measured"].items()),
                _verdict(c["passed"]),
            ]
            for c in s["claims"]
        ],
    )
    stats = _table(
        [
            "method",
            "completed",
            "mean T (s)",
            "max T (s)",
            "max abs F_x (N)",
            "max abs F_y (N)",
            "violating waypoints",
            "drops",
        ],
        [
            [
                m,
                f"{st['completed']}/{st['episodes']}",
                st["mean_time_s"],
                st["max_time_s"],
                st["max_abs_fx_n"],
                st["max_abs_fy_n"],
                st["violations"],
                st["drops"],
            ]
            for m, st in ((m, s["methods"][m]) for m in methods)
        ],
    )
    case = _table(
        ["method", "T (s)", "peak abs F_x (N)", "peak abs F_y (N)", "violating waypoints", "dropped"],
        [
            [m, c["time_s"], c["peak_fx_n"], c["peak_fy_n"], c["violations"], c["dropped"]]
            for m, c in ((m, s["case"]["methods"][m]) for m in methods)
        ],
    )
    actions = _table(
        ["mass (kg)", "episodes", *labels],
        [
            [
                _bin(b),
                b["episodes"],
                *([f"{100 * r:.0f} %" for r in b["rates"]] if b["rates"] else [None] * len(labels)),
            ]
            for b in s["action_rate_by_mass"]
        ],
    )
    ratios = _table(
        ["mass (kg)", "episodes", f"proposed / {s['limit']}", "proposed / speed-adjust"],
        [[_bin(b), b["episodes"], b["proposed_over_limit"], b["proposed_over_speed_adjust"]] for b in s["ratios"]],
    )
    passed = sum(c["passed"] is True for c in s["claims"])
    pictures = "\n\n".join(f"![{caption}]({path})\n\n*{caption}.*" for caption, path in figures.items())
    return f"""# Evaluation report

Recipe `{s["recipe"]}`, model `{s["model"]}`, robot `{s["robot"]}`, path `{s["path"]}` (never used in training).
{s["trials"]} trials with random masses, plus the paper's {case_mass:g} kg case; limits: violation
±{s["violation_n"]:g} N, drop ±{s["drop_n"]:g} N on the strut shear F_x, F_y (sensor frame). The
original timing takes {s["planned_time_s"]:.3f} s. Times are transport times of completed runs.

## Claims ({passed} of {len(s["claims"])} pass)

{claims}

## Methods over the {s["trials"]} trials

{stats}

## The {case_mass:g} kg case (Fig. 9)

{case}

## Actions of {s["learned"]} by mass (Fig. 7)

{actions}

## Time ratios by mass (mean of per-trial ratios, completed runs)

{ratios}

## Path sets: the meander and the held-out transfers

Held-out transfers are RRT paths of their own seed stream, none in a training pool of the model
(waypoint hashes), each run with every trial's mass. Per 0.5 kg bin: T / limit is the mean over the
completed runs of the time over the plant's limit on the same path and mass (`{s["limit"]}` on the
{s["plant"]} plant); rates are
k/n runs with their 95 % Wilson interval. A run is *reachable* where the method's strongest uniform
acceleration scale (proposed: its largest reduction; original: none; the others: any override) meets
the limit at the known mass (the override `speed-adjust` needs); where it is not, no action of the
method could have prevented a violation, and the last column says how often `proposed` chose its
strongest action there.

{path_sets_text(s, methods)}

## Per plant: the meander trials against each plant's limit

{plants_text(s, methods)}

## Figures

{pictures}
"""


def _arrow(a: float | None, b: float | None, digits: int = 1) -> str:
    """``a → b`` with ``digits`` decimals (– for a missing value)."""
    return " → ".join("–" if x is None else f"{x:.{digits}f}" for x in (a, b))


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{x:+.1f} %"


DROPPED_MARK = "†"  # a dropped original's peak stops at the drop: the reduction against it is understated


def weights_table(plant: dict, learned: str) -> str:
    """Paper Fig. 11's table on one plant: the ``learned`` method against original per mass (a reduction
    against an original that dropped in some runs is marked with :data:`DROPPED_MARK`)."""
    original, mine = (plant["by_mass"][m] for m in ("original", learned))
    rows = []
    for r, o, p in zip(plant["table"], original, mine):
        mark = DROPPED_MARK if o["drops"] else ""
        rows.append(
            [
                f"{r['n_weights']:g}",
                f"{r['mass_kg']:.2f}",
                _arrow(o["mean_peak_fx_n"], p["mean_peak_fx_n"]),
                _pct(r["force_reduction_x_pct"]) + mark,
                _arrow(o["mean_peak_fy_n"], p["mean_peak_fy_n"]),
                _pct(r["force_reduction_y_pct"]) + mark,
                _arrow(r["original_time_s"], p["mean_time_s"], 3),
                _pct(r["time_increase_pct"]),
                f"{o['violating_runs']} → {p['violating_runs']}",
                f"{o['drops']} → {p['drops']}",
            ]
        )
    header = [
        "weights",
        "mass (kg)",
        f"peak abs F_x (N), original → {learned}",
        "F_x reduction",
        f"peak abs F_y (N), original → {learned}",
        "F_y reduction",
        f"T (s), original → {learned}",
        "time increase",
        "violating runs",
        "drops",
    ]
    return _table(header, rows)


def gap_tables(study: dict) -> tuple[str, str]:
    """The sim-to-real gap: every method on every plant over all runs, and the learned method per mass side
    by side."""
    plants = study["plants"]
    methods = [m for m in METHODS if m in next(iter(plants.values()))["methods"]]
    overall = _table(
        [
            "method",
            "plant",
            "completed",
            "mean T (s)",
            "max abs F_x (N)",
            "max abs F_y (N)",
            "violating waypoints",
            "violating runs",
            "drops",
        ],
        [
            [
                m,
                role,
                f"{st['completed']}/{st['episodes']}",
                st["mean_time_s"],
                st["max_abs_fx_n"],
                st["max_abs_fy_n"],
                st["violations"],
                st["violating_episodes"],
                st["drops"],
            ]
            for m in methods
            for role, st in ((role, plant["methods"][m]) for role, plant in plants.items())
        ],
    )
    roles = list(plants)
    per_mass = zip(*(plants[role]["by_mass"][study["learned"]] for role in roles))
    header = ["mass (kg)"] + [
        f"{q}, {' / '.join(roles)}"
        for q in ("mean T (s)", "mean peak abs F_x (N)", "mean peak abs F_y (N)", "violating runs", "drops")
    ]
    rows = [
        [
            f"{cells[0]['mass_kg']:.2f}",
            *(
                " / ".join(_value(c[key]) for c in cells)
                for key in ("mean_time_s", "mean_peak_fx_n", "mean_peak_fy_n", "violating_runs", "drops")
            ),
        ]
        for cells in per_mass
    ]
    return overall, _table(header, rows)


def study_report_text(study: dict, figures: dict[str, str]) -> str:
    """The Section V report as Markdown; ``figures`` maps captions to paths relative to the report."""
    s, roles = study, list(study["plants"])
    plants = "; ".join(
        f"`{role}`: {p['plant']['kind']}"
        + (f" `{p['plant']['fmu']}`" if p["plant"]["fmu"] else "")
        + (f" with {p['plant']['parameters']}" if p["plant"]["parameters"] else "")
        for role, p in s["plants"].items()
    )
    paper = _table(
        ["quantity", "paper (real RV-7FL)", *roles],
        [[c["quantity"], c["paper"], *(_pct(c["measured"][r]) for r in roles)] for c in s["comparisons"]],
    )
    learned = s["learned"]
    tables = "\n\n".join(f"### On the {role}\n\n{weights_table(plant, learned)}" for role, plant in s["plants"].items())
    overall, per_mass = gap_tables(s)
    pictures = "\n\n".join(f"![{caption}]({path})\n\n*{caption}.*" for caption, path in figures.items())
    masses = ", ".join(f"{m:g}" for m in s["masses_kg"])
    return f"""# Transfer study report (paper Section V)

Recipe `{s["recipe"]}`, model `{s["model"]}`, robot `{s["robot"]}`, path `{s["path"]}` (never used in training).
Masses {masses} kg ({s["weight_kg"]:g} kg weights), {s["repeats"]} runs each with different sensor-noise
seeds, the same masses and seeds on every plant. Plants: {plants} (the plant of training: `{roles[0]}`).
Limits: violation ±{s["violation_n"]:g} N, drop ±{s["drop_n"]:g} N on the strut shear F_x, F_y (sensor frame);
peaks are means over the runs (a dropped run's up to its drop), times those of the completed runs; the
original timing takes {s["planned_time_s"]:.3f} s. A force reduction is 1 − {learned} / original of the mean
peaks ({DROPPED_MARK}: the original dropped in some runs; a dropped run's peak stops at the drop, so the reduction
is understated); the time increase is against the original's mean time (its planned duration where every
original run dropped).

## Paper against measured

{paper}

## {learned} against original by number of weights (Fig. 11)

{tables}

## Sim-to-real gap

Every method over all runs:

{overall}

The learned method, {learned}, per mass:

{per_mass}

## Figures

{pictures}
"""


def run_study_report(run_dir: Path, folder: Path) -> Path:
    """Draw the weights study's figures into ``folder/figures`` and write ``run_dir/report.md``."""
    study = read_study(folder)
    episodes = read_table(folder / "episodes.parquet").to_pandas()
    with publish(folder / "figures") as staging:
        drawn = {
            f"Force and transport time by number of weights on the {role} (paper Fig. 11)": weights_figure(
                episodes, study, role, staging / f"fig11_{role}.png"
            )
            for role in study["plants"]
        }
        drawn["Sim-to-real gap: every method on every plant"] = gap_figure(
            episodes, study, staging / "sim_to_real_gap.png"
        )
    figures = {
        caption: os.path.relpath(_final(path, staging, folder / "figures"), run_dir) for caption, path in drawn.items()
    }
    text = study_report_text(study, figures).encode()
    return atomic_write(run_dir / "report.md", lambda file: file.write(text))


def run_report(run_dir: Path) -> Path:
    """Draw the figures and write ``run_dir/report.md`` (the ``evoplan report`` command); returns its path."""
    run_dir = Path(run_dir)
    folder, contract = eval_folder(run_dir)
    if contract == STUDY_FILE:
        return run_study_report(run_dir, folder)
    summary = read_summary(folder)
    episodes = read_table(folder / "episodes.parquet").to_pandas()
    meander = episodes[episodes.path_set == MEANDER]
    episodes = meander[meander.plant == summary["plant"]]  # the paper's figures: the meander, evaluation plant
    case_ids = episodes.episode_index[episodes.case].tolist()
    ticks = read_table(
        folder / "ticks.parquet",
        columns=["episode_index", "timestamp", "force"],
        filters=[("episode_index", "in", case_ids)],
    ).to_pandas()
    paths = list(FIGURES)
    with publish(folder / "figures") as staging:
        drawn = [
            action_rates_figure(summary, staging / paths[0]),
            sensor_by_mass_figure(episodes, summary, summary_bins(summary), staging / paths[1]),
            force_at_case_figure(episodes, ticks, summary, staging / paths[2]),
            transport_time_figure(episodes, summary, staging / paths[3]),
            plants_figure(meander, summary, staging / paths[4]),
        ]
    figures = {FIGURES[p.name]: os.path.relpath(_final(p, staging, folder / "figures"), run_dir) for p in drawn}
    text = report_text(summary, figures).encode()
    return atomic_write(run_dir / "report.md", lambda file: file.write(text))
