"""Learning curves and comparison charts (matplotlib, Agg), written as PNG."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

CURVE_METRICS = {
    "reward": "reward per episode",
    "secrecy_rate": "secrecy rate per step (bps/Hz)",
    "energy_j": "energy per step (J)",
    "penalty": "penalty per episode",
}
"""Axis labels of the usual curves; any other progress.csv column plots under its own name."""


def metric_label(metric: str) -> str:
    """Y-axis label: the description of a usual curve, else the column's name."""
    return CURVE_METRICS.get(metric, metric.replace("_", " "))


def figure(width: float = 6.0, height: float = 4.0):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def read_progress(run_dir: str | Path) -> dict[str, np.ndarray]:
    """Columns of a run's progress.csv as float arrays; an empty cell (a metric the
    algorithm lacks, or an episode without updates) is NaN."""
    path = Path(run_dir) / "progress.csv"
    if not path.exists():
        raise ValueError(f"{run_dir} has no progress.csv (is it a training run folder?)")
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise ValueError(f"{path} has no rows yet")
    return {k: np.array([float(r[k]) if r[k] not in ("", None) else np.nan for r in rows]) for k in rows[0]}


def train_wall_time(run_dir: str | Path) -> float:
    """s: a run's own training wall time, its last progress row (right on a resumed or finished run too)."""
    return float(read_progress(run_dir)["wall_time_s"][-1])


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over ``window`` episodes (shorter at the start).

    NaN entries (episodes without the figure) are left out of the averages, so a
    curve is not blanked from its first gap on; a window of only NaNs stays NaN."""
    if window <= 1:
        return values
    present = ~np.isnan(values)
    cumsum = np.cumsum(np.insert(np.where(present, values, 0.0), 0, 0.0))
    counts = np.cumsum(np.insert(present, 0, False))
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(idx - window, 0)
    n = counts[idx] - counts[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, (cumsum[idx] - cumsum[lo]) / n, np.nan)


def plot_curves(
    run_dirs: Sequence[str | Path],
    metric: str,
    out_png: str | Path,
    labels: Sequence[str] | None = None,
    window: int = 20,
) -> Path:
    """One line per run of ``metric`` (any progress.csv column) against the episode, smoothed
    over ``window``. ValueError (one line) for a metric a run does not log, naming the ones it
    does, or one that has no value at all in a run (e.g. ``alpha`` of a TD3 run)."""
    runs = [(run, read_progress(run)) for run in run_dirs]  # read all first: fail before drawing
    for run, data in runs:
        available = [k for k in data if k != "episode"]
        if metric not in available:
            raise ValueError(f"unknown metric {metric!r} for {run}; available: {', '.join(available)}")
        if np.all(np.isnan(data[metric])):
            raise ValueError(
                f"metric {metric!r} has no values in {run} (its algorithm does not report it, or no update ran yet)"
            )
    fig = figure()
    ax = fig.add_subplot(1, 1, 1)
    for i, (run, data) in enumerate(runs):
        label = labels[i] if labels else Path(run).name
        ax.plot(data["episode"], smooth(data[metric], window), label=label, lw=1.5)
    ax.set_xlabel("episode")
    ax.set_ylabel(metric_label(metric))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png)
    return out_png


def plot_validation_runs(runs: Sequence[str | Path], table: str, xlabel: str, out_png: str | Path) -> Path:
    """One line per run of the ``reward`` column of its ``table`` (a study's CSV, one row per validation
    evaluation, ``iteration`` its x) against the iteration."""
    fig = figure(6.5, 3.6)
    ax = fig.add_subplot(1, 1, 1)
    for run in runs:
        with open(Path(run) / table) as f:
            rows = list(csv.DictReader(f))
        ax.plot(
            [int(r["iteration"]) for r in rows], [float(r["reward"]) for r in rows], marker="o", label=Path(run).name
        )
    ax.set_xlabel(xlabel)
    ax.set_ylabel("team reward / episode (validation)")
    ax.legend(fontsize=7)
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110, bbox_inches="tight")
    return out_png


def plot_seed_bands(
    groups: Sequence[tuple[str, Sequence[str | Path]]], metric: str, window: int, out_png: str | Path
) -> Path:
    """Per ``(label, run_dirs)`` group the mean over its runs (seeds) of the smoothed ``metric``
    curve, with a min..max band where there are several; runs with no progress rows yet are
    skipped, and curves are cut to the shortest run of their group."""
    fig = figure(7.0, 4.2)
    ax = fig.add_subplot(1, 1, 1)
    for label, run_dirs in groups:
        curves = []
        for run_dir in run_dirs:
            try:
                data = read_progress(run_dir)
            except ValueError:  # no rows yet
                continue
            curves.append((data["episode"], smooth(data[metric], window)))
        if not curves:
            continue
        n = min(len(c[1]) for c in curves)
        stack = np.stack([c[1][:n] for c in curves])
        x = curves[0][0][:n]
        (line,) = ax.plot(x, stack.mean(axis=0), lw=1.5, label=label)
        if len(curves) > 1:
            ax.fill_between(x, stack.min(axis=0), stack.max(axis=0), color=line.get_color(), alpha=0.2, lw=0)
    ax.set_xlabel("episode")
    ax.set_ylabel(metric_label(metric))
    smoothing = f"smoothed over {window} episodes" if window > 1 else "not smoothed"
    ax.set_title(f"mean over seeds (band: min..max), {smoothing}", fontsize=9)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    out_png = Path(out_png)
    fig.savefig(out_png)
    return out_png


def plot_comparison(
    summaries: Mapping[str, Mapping[str, Mapping[str, float]]],
    out_png: str | Path,
    highlight: Sequence[str] = (),
) -> Path:
    """The policies in the plane of the paper's two objectives, and as bars.

    Left: horizontal bars of the secrecy rate and the energy per slot (mean +- std over episodes), each row
    named ``number. policy``, the ``highlight`` ones (the learned policies) in colour.  Right: secrecy rate
    against energy, one numbered point per policy with its spread in both."""
    names = list(summaries)
    marked = set(highlight)
    colour = ["tab:orange" if n in marked else "tab:gray" for n in names]
    fig = figure(12.0, 0.9 + 0.3 * max(len(names), 10))
    fig.set_layout_engine("constrained")
    grid = fig.add_gridspec(1, 3, width_ratios=(1.0, 0.7, 1.3))
    y = np.arange(len(names))[::-1]
    labels = [f"{i + 1}. {n}" for i, n in enumerate(names)]
    first = None
    for k, (metric, label) in enumerate([("secrecy_rate", "secrecy rate (bps/Hz)"), ("energy_j", "energy (J)")]):
        bars = fig.add_subplot(grid[0, k], sharey=first)
        first = first or bars
        means = [summaries[n][metric]["mean"] for n in names]
        stds = [summaries[n][metric]["std"] for n in names]
        bars.barh(y, means, xerr=stds, color=colour, capsize=2)
        bars.set_xlabel(label)
        bars.grid(axis="x", alpha=0.3)
        if k:
            bars.tick_params(labelleft=False)
    first.set_yticks(y)
    first.set_yticklabels(labels, fontsize=8)
    ax = fig.add_subplot(grid[0, 2])
    for i, n in enumerate(names):
        s, e = summaries[n]["secrecy_rate"], summaries[n]["energy_j"]
        ax.errorbar(e["mean"], s["mean"], xerr=e["std"], yerr=s["std"], fmt="o", color=colour[i], ms=5, capsize=2)
        ax.annotate(str(i + 1), (e["mean"], s["mean"]), fontsize=8, xytext=(4, 3), textcoords="offset points")
    ax.set_xlabel("energy per slot (J)")
    ax.set_ylabel("secrecy rate per slot (bps/Hz)")
    ax.grid(alpha=0.3)
    ax.set_title("numbers as in the bars; learned in orange", fontsize=9)
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    return out_png


__all__ = [
    "CURVE_METRICS",
    "figure",
    "metric_label",
    "plot_comparison",
    "plot_curves",
    "plot_seed_bands",
    "read_progress",
    "smooth",
    "train_wall_time",
]
