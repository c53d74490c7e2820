"""The evaluation figures (PNG, matplotlib Agg): paper Figs. 7, 8, 9 and transport time against mass.

Each function draws one figure from ``episodes.parquet`` (and ``ticks.parquet`` for Fig. 9) and the
summary, writes it to ``path`` and returns the path. Forces are the strut shear in the sensor frame
(N), accelerations the accelerometer's (m/s^2), times in s, masses in kg.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from evoplan_cli.evaluation.runner import METHODS
from evoplan_cli.evaluation.summary import bin_index

STYLE = {  # colour and marker per method, the same in every figure
    "original": ("tab:red", "o"),
    "proposed": ("tab:blue", "s"),
    "proposed-shielded": ("tab:brown", "p"),
    "speed-adjust": ("tab:green", "^"),
    "speed-adjust-worst-case": ("tab:olive", "v"),
    "oracle": ("black", "D"),
    "identify-oracle": ("tab:purple", "x"),
    "oracle-compliant": ("tab:gray", "P"),
    "jerk-limited": ("tab:orange", "*"),
    "shear-budget": ("tab:cyan", "h"),
}
DPI = 120


def _save(figure: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(figure)
    return path


def _limit_lines(axis: plt.Axes, violation_n: float, drop_n: float, symmetric: bool) -> None:
    """Dashed violation limit and dotted drop threshold (both signs when ``symmetric``)."""
    for sign in (1, -1) if symmetric else (1,):
        axis.axhline(
            sign * violation_n,
            color="tab:orange",
            ls="--",
            lw=1,
            label=f"limit ±{violation_n:g} N" if sign == 1 else None,
        )
        axis.axhline(sign * drop_n, color="tab:red", ls=":", lw=1, label=f"drop ±{drop_n:g} N" if sign == 1 else None)


def action_rates_figure(summary: dict, path: Path) -> Path:
    """Paper Fig. 7: share of each action of the learned method (acceleration reduction 0..50 %, or shear
    budget) per mass bin, stacked."""
    bins, names = summary["action_rate_by_mass"], summary["action_labels"]
    labels = [f"{b['mass_lo_kg']:.1f}–{b['mass_hi_kg']:.1f}\nn={b['episodes']}" for b in bins]
    rates = np.array([b["rates"] or [0.0] * len(names) for b in bins])
    reducing = plt.get_cmap("YlOrRd")(np.linspace(0.25, 1.0, len(names) - 1))  # darker = stronger reduction
    colours = [(0.82, 0.82, 0.82, 1.0), *reducing]  # grey: the original acceleration
    figure, axis = plt.subplots(figsize=(8, 4.2))
    bottom = np.zeros(len(bins))
    for k, name in enumerate(names):
        axis.bar(labels, 100 * rates[:, k], bottom=bottom, color=colours[k], label=name)
        bottom += 100 * rates[:, k]
    axis.set(
        xlabel="object mass (kg), n = episodes",
        ylabel="share of waypoints (%)",
        ylim=(0, 100),
        title=f"Selected action rate by mass, {summary['learned']} (paper Fig. 7)",
    )
    axis.legend(
        title="acceleration" if summary["learned"] == "proposed" else "shear budget",
        bbox_to_anchor=(1.01, 1),
        loc="upper left",
        fontsize=9,
    )
    axis.tick_params(axis="x", labelsize=8)
    return _save(figure, path)


def sensor_by_mass_figure(episodes: pd.DataFrame, summary: dict, edges: np.ndarray, path: Path) -> Path:
    """Paper Fig. 8: mean peak |A_x|, |A_y| (accelerometer) and |F_x|, |F_y| per mass bin, original vs proposed."""
    trials = episodes[~episodes.case].assign(bin=lambda d: bin_index(d.mass_kg, edges))
    centre = 0.5 * (edges[:-1] + edges[1:])
    panels = [
        ("peak_ax_mps2", "mean peak |A_x| (m/s²)"),
        ("peak_ay_mps2", "mean peak |A_y| (m/s²)"),
        ("peak_fx_n", "mean peak |F_x| (N)"),
        ("peak_fy_n", "mean peak |F_y| (N)"),
    ]
    figure, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    for axis, (column, label) in zip(axes.flat, panels):
        for method in ("original", summary["learned"]):
            mean = trials[trials.method == method].groupby("bin")[column].mean()
            colour, marker = STYLE[method]
            axis.plot(centre[mean.index], mean.to_numpy(), color=colour, marker=marker, label=method)
        if column.endswith("_n"):
            _limit_lines(axis, summary["violation_n"], summary["drop_n"], symmetric=False)
        axis.set(ylabel=label)
        axis.grid(alpha=0.3)
    for axis in axes[1]:
        axis.set(xlabel="object mass (kg, bin centre)")
    axes[0, 0].legend()
    axes[1, 0].legend(fontsize=8)
    figure.suptitle("Sensor peaks by mass, averaged per bin (paper Fig. 8)")
    return _save(figure, path)


def force_at_case_figure(episodes: pd.DataFrame, ticks: pd.DataFrame, summary: dict, path: Path) -> Path:
    """Paper Fig. 9: strut shear F_x, F_y over time at the case mass for original, proposed, speed-adjust."""
    case = episodes[episodes.case].set_index("method")
    figure, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for method in [m for m in ("original", summary["learned"], "speed-adjust") if m in case.index]:
        row = case.loc[method]
        force = np.vstack(ticks.force[ticks.episode_index == row.episode_index].to_numpy())
        t = ticks.timestamp[ticks.episode_index == row.episode_index].to_numpy()
        colour, _ = STYLE[method]
        end = f"dropped at {row.executed_time_s:.2f} s" if row.dropped else f"T = {row.executed_time_s:.2f} s"
        for axis, component in zip(axes, range(2)):
            axis.plot(t, force[:, component], color=colour, lw=1.2, label=f"{method} ({end})")
        if row.dropped:  # on the axis whose shear crossed the drop threshold
            component = int(np.argmax(np.abs(force[-1, :2])))
            axes[component].plot(t[-1], force[-1, component], "X", color=colour, ms=10)
    for axis, name in zip(axes, ("F_x", "F_y")):
        _limit_lines(axis, summary["violation_n"], summary["drop_n"], symmetric=True)
        axis.set(ylabel=f"${name}$ on the strut (N)")
        axis.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncol=3, fontsize=9, bbox_to_anchor=(0.5, -0.06))
    axes[1].set(xlabel="time from motion start (s)")
    mass = summary["case"]["mass_kg"]
    figure.suptitle(f"Strut force at {mass:g} kg (paper Fig. 9; × marks the drop)")
    return _save(figure, path)


def transport_time_figure(episodes: pd.DataFrame, summary: dict, path: Path) -> Path:
    """Transport time against mass for every method; a drop is drawn hollow at the time it happened."""
    figure, axis = plt.subplots(figsize=(9, 5))
    for method in [m for m in METHODS if m in set(episodes.method)]:
        runs = episodes[episodes.method == method].sort_values("mass_kg")
        colour, marker = STYLE[method]
        done, dropped = runs[~runs.dropped], runs[runs.dropped]
        axis.plot(done.mass_kg, done.executed_time_s, color=colour, marker=marker, ms=5, lw=0.8, label=method)
        if len(dropped):
            axis.scatter(
                dropped.mass_kg,
                dropped.executed_time_s,
                facecolors="none",
                edgecolors=colour,
                marker="o",
                s=40,
                label=f"{method}: dropped (time of drop)",
            )
    axis.axhline(summary["planned_time_s"], color="gray", ls="--", lw=1, label="planned (original timing)")
    axis.set(
        xlabel="object mass (kg)", ylabel="transport time (s)", title="Transport time by mass on the evaluation meander"
    )
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8, bbox_to_anchor=(1.01, 1), loc="upper left")
    return _save(figure, path)


def plants_figure(episodes: pd.DataFrame, summary: dict, path: Path) -> Path:
    """Per plant of ``summary['plants']`` (a column each): transport time and peak shear max(|F_x|, |F_y|)
    against mass on the meander trials, every method; the plant's limit (its ``limit`` method) as a thick
    black curve; a drop hollow at the time and peak it happened."""
    plants = list(summary["plants"])
    figure, axes = plt.subplots(2, len(plants), figsize=(7 * len(plants), 8), sharex=True, squeeze=False)
    trials = episodes[~episodes.case]
    for column, plant in enumerate(plants):
        limit = summary["plants"][plant]["limit"]
        runs = trials[trials.plant == plant].assign(peak=lambda d: np.maximum(d.peak_fx_n, d.peak_fy_n))
        for method in [m for m in METHODS if m in set(runs.method)]:
            mine = runs[runs.method == method].sort_values("mass_kg")
            colour, marker = STYLE[method]
            wide = {"color": "black", "lw": 2.5, "zorder": 3} if method == limit else {"color": colour, "lw": 0.8}
            name = f"{method} (the limit)" if method == limit else method
            done, dropped = mine[~mine.dropped], mine[mine.dropped]
            for axis, value in zip(axes[:, column], ("executed_time_s", "peak")):
                axis.plot(done.mass_kg, done[value], marker=marker, ms=4, label=name, **wide)
                if len(dropped):
                    axis.scatter(dropped.mass_kg, dropped[value], facecolors="none", edgecolors=colour, s=40)
        _limit_lines(axes[1, column], summary["violation_n"], summary["drop_n"], symmetric=False)
        axes[0, column].set(title=f"{plant} plant (limit: {limit})", ylabel="transport time (s)")
        axes[1, column].set(xlabel="object mass (kg)", ylabel="peak shear max(|F_x|, |F_y|) (N)")
        for axis in axes[:, column]:
            axis.grid(alpha=0.3)
    axes[0, -1].legend(fontsize=7, bbox_to_anchor=(1.01, 1), loc="upper left")
    figure.suptitle("Time and peak shear against mass per plant (hollow: dropped, at the drop)")
    return _save(figure, path)


def _panels_by_weights(figure_title: str) -> tuple[plt.Figure, np.ndarray]:
    figure, axes = plt.subplots(3, 1, figsize=(9, 9.5), sharex=True)
    figure.suptitle(figure_title)
    return figure, axes


def _weights_axes(axes: np.ndarray, study: dict) -> None:
    """Labels, limit lines and a top axis in kg for the three panels of peak |F_x|, |F_y| and time."""
    for axis, label in zip(axes, ("mean peak |F_x| (N)", "mean peak |F_y| (N)", "transport time (s)")):
        axis.set(ylabel=label)
        axis.grid(alpha=0.3)
    for axis in axes[:2]:
        _limit_lines(axis, study["violation_n"], study["drop_n"], symmetric=False)
    axes[2].axhline(study["planned_time_s"], color="gray", ls="--", lw=1, label="original timing")
    lightest, weight = study["masses_kg"][0], study["weight_kg"]
    top = axes[0].secondary_xaxis("top", functions=(lambda n: lightest + weight * n, lambda m: (m - lightest) / weight))
    top.set_xlabel("object mass (kg)")
    axes[2].set(xlabel=f"number of {weight:g} kg weights added to {lightest:g} kg")


def weights_figure(episodes: pd.DataFrame, study: dict, plant: str, path: Path) -> Path:
    """Paper Fig. 11 on ``plant``: peak |F_x|, |F_y| (mean of the runs, bars min to max; a dropped run's
    peak up to its drop) and transport time (completed runs; a drop hollow at the time it happened)
    against the number of weights, for every method of the study."""
    runs = episodes[episodes.plant == plant]
    figure, axes = _panels_by_weights(f"Force and transport time by number of weights, {plant} (paper Fig. 11)")
    for method in [m for m in METHODS if m in set(runs.method)]:
        colour, marker = STYLE[method]
        mine = runs[runs.method == method]
        done, dropped = mine[~mine.dropped], mine[mine.dropped]
        for axis, column in zip(axes[:2], ("peak_fx_n", "peak_fy_n")):
            stats = mine.groupby("n_weights")[column].agg(["mean", "min", "max"])
            spread = np.clip([stats["mean"] - stats["min"], stats["max"] - stats["mean"]], 0, None)  # rounding
            axis.errorbar(
                stats.index, stats["mean"], yerr=spread, color=colour, marker=marker, ms=5, capsize=3, label=method
            )
            if len(dropped):
                axis.scatter(
                    dropped.n_weights,
                    dropped[column],
                    facecolors="none",
                    edgecolors=colour,
                    s=40,
                    label=f"{method}: dropped (peak up to the drop)",
                )
        time = done.groupby("n_weights").executed_time_s.mean()
        axes[2].plot(time.index, time.to_numpy(), color=colour, marker=marker, ms=5, label=method)
        if len(dropped):
            axes[2].scatter(
                dropped.n_weights,
                dropped.executed_time_s,
                facecolors="none",
                edgecolors=colour,
                s=40,
                label=f"{method}: dropped (time of drop)",
            )
    _weights_axes(axes, study)
    for axis in axes[::2]:  # F_y shares F_x's legend
        axis.legend(fontsize=7, bbox_to_anchor=(1.01, 1), loc="upper left")
    return _save(figure, path)


def gap_figure(episodes: pd.DataFrame, study: dict, path: Path) -> Path:
    """The sim-to-real gap: the panels of Fig. 11 (means of the runs), each method on every plant of the
    study (solid: the last plant, the machine; dashed: the first, the simulator)."""
    plants = list(study["plants"])
    figure, axes = _panels_by_weights(f"Sim-to-real gap: {' vs '.join(plants)}")
    for plant in plants:
        style = "-" if plant == plants[-1] else "--"
        runs = episodes[episodes.plant == plant]
        for method in [m for m in METHODS if m in set(runs.method)]:
            colour, marker = STYLE[method]
            mine = runs[runs.method == method]
            series = [mine.groupby("n_weights")[c].mean() for c in ("peak_fx_n", "peak_fy_n")]
            series.append(mine[~mine.dropped].groupby("n_weights").executed_time_s.mean())
            for axis, values in zip(axes, series):
                axis.plot(
                    values.index,
                    values.to_numpy(),
                    style,
                    color=colour,
                    marker=marker,
                    ms=4,
                    lw=1.2,
                    label=f"{method}, {plant}",
                )
    _weights_axes(axes, study)
    axes[0].legend(fontsize=7, bbox_to_anchor=(1.01, 1), loc="upper left")
    return _save(figure, path)
