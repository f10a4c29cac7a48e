"""``swarmcb compare``: train a grid of settings x algorithms x seeds and compare them.

    swarmcb compare --settings flat,ctde,independent --algos gdmtd3,td3 --uavs 8 \\
        --seeds 0,1,2 --episodes 500 --jobs 2 --out runs/cmp [--backend ray] [--set env.episode_length=20]

Every (setting, algo, seed) trains into its own folder ``OUT/runs/{setting}-{algo}-s{seed}``
through :func:`train.runner.run_all`, so an interrupted comparison is simply
started again: finished runs are skipped and the others resume.  Then ``OUT``
gets ``curves_{metric}.png`` (learning curves, mean over seeds with a min..max
band), ``results.md`` / ``results.csv`` (final evaluation, mean ± std over
seeds, and wall times), ``runs.csv`` (one row per run) and ``compare.json``
(everything).
"""

from __future__ import annotations

import argparse
import csv
import io
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from train.config import ConfigError, apply_overrides, from_mapping
from train.logs import atomic_write_text, write_json
from train.plots import plot_seed_bands
from train.runner import BACKENDS, RunResult, RunSpec, complete_rows, run_all

METRICS = ("reward", "secrecy_rate", "energy_j")
"""The metrics compared: curves from progress.csv, final values from eval.csv's last row."""

# The grid sets these itself; a --set of one would make every run of a group identical
# (or contradict --episodes / --uavs), so it is refused.
GRID_KEYS = {
    "algo": "--algos",
    "setting": "--settings",
    "seed": "--seeds",
    "episodes": "--episodes",
    "env.num_uavs": "--uavs",
}


def run_name(setting: str, algo: str, seed: int) -> str:
    return f"{setting}-{algo}-s{seed}"


def _check_list(name: str, values: Sequence[Any], allowed: Sequence[Any] | None = None) -> None:
    if not values:
        raise ConfigError(f"{name}: give at least one value")
    if len(set(values)) != len(values):
        raise ConfigError(f"{name}: {list(values)} repeats a value")
    for v in values:
        if allowed is not None and v not in allowed:
            raise ConfigError(f"{name}: unknown value {v!r}; choose from {', '.join(map(str, allowed))}")


def _check_count(name: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")


def build_specs(
    settings: Sequence[str],
    algos: Sequence[str],
    seeds: Sequence[int],
    uavs: int,
    episodes: int,
    out: Path,
    base: Mapping[str, Any] | None = None,
    overrides: Sequence[str] = (),
) -> list[RunSpec]:
    """One validated :class:`RunSpec` per (setting, algo, seed).

    Each run's mapping is ``base`` (a TrainConfig mapping), then the grid values,
    then the ``--set`` style ``overrides``.  Every mapping goes through
    :func:`from_mapping` here, so bad input fails before any run starts.
    """
    from agents.registry import ALGORITHMS
    from train.config import SETTINGS  # read now: the supported settings grow

    _check_list("settings", settings, SETTINGS)
    _check_list("algos", algos, ALGORITHMS)
    _check_list("seeds", seeds)
    for seed in seeds:
        _check_count("seed", seed, 0)
    _check_count("uavs", uavs, 1)
    _check_count("episodes", episodes, 1)
    for item in overrides:
        key = item.split("=", 1)[0].strip()
        if key in GRID_KEYS:
            raise ConfigError(f"--set {key}=... clashes with the grid; use {GRID_KEYS[key]}")

    base = dict(base or {})
    specs = []
    for setting in settings:
        for algo in algos:
            for seed in seeds:
                values = {
                    **base,
                    "setting": setting,
                    "algo": algo,
                    "seed": seed,
                    "episodes": episodes,
                    "env": {**base.get("env", {}), "num_uavs": uavs},
                    "agent": dict(base.get("agent", {})),
                }
                values = apply_overrides(values, list(overrides))
                name = run_name(setting, algo, seed)
                try:
                    from_mapping(values)
                except ConfigError as exc:
                    raise ConfigError(f"{name}: {exc}") from None
                specs.append(RunSpec(name, values, str(out / "runs" / name)))
    return specs


def compare(
    settings: list[str],
    algos: list[str],
    seeds: list[int],
    uavs: int,
    episodes: int,
    out: Path,
    jobs: int = 2,
    backend: str = "local",
    ray_address: str | None = None,
    base: dict | None = None,
    overrides: Sequence[str] = (),
    window: int | None = None,
    progress: bool = False,
) -> dict:
    """Train the grid (skipping finished runs), then write the figures and tables into ``out``.

    base: TrainConfig mapping applied to every run (e.g. ``{"env": {"episode_length": 20},
    "agent": {"learning_starts": 100}, "eval_every": 5}``); overrides: ``key=value``
    strings applied after it, as ``swarmcb train --set``.  window: smoothing of the
    curves in episodes (default episodes // 20, between 1 and 50).
    Returns the content of ``compare.json``; failed runs are listed there and
    left out of the means.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
    _check_count("jobs", jobs, 1)
    out = Path(out)
    specs = build_specs(settings, algos, seeds, uavs, episodes, out, base, overrides)
    start = time.perf_counter()
    results = run_all(specs, backend=backend, jobs=jobs, ray_address=ray_address, progress=progress)
    elapsed = time.perf_counter() - start

    runs = [run_summary(spec, result) for spec, result in zip(specs, results)]
    groups = _group_summaries(runs, settings, algos)
    _add_causal_ceiling(groups, runs, out)
    window = window or max(1, min(50, episodes // 20))
    out.mkdir(parents=True, exist_ok=True)
    pngs = [str(_plot_metric(runs, settings, algos, metric, window, out)) for metric in METRICS]

    total = sum(r["wall_time_s"] or 0.0 for r in runs)
    report = {
        "settings": list(settings),
        "algos": list(algos),
        "seeds": list(seeds),
        "uavs": uavs,
        "episodes": episodes,
        "backend": backend,
        "jobs": jobs,
        "smoothing_window": window,
        "groups": groups,
        "runs": runs,
        "total_train_wall_time_s": total,
        "this_call_wall_time_s": elapsed,
        "files": {
            "figures": pngs,
            "table_md": str(out / "results.md"),
            "table_csv": str(out / "results.csv"),
            "runs_csv": str(out / "runs.csv"),
        },
    }
    atomic_write_text(out / "results.md", results_markdown(report))
    atomic_write_text(out / "results.csv", _groups_csv(groups))
    atomic_write_text(out / "runs.csv", runs_csv(runs))
    write_json(out / "compare.json", report)
    return report


# ---------------------------------------------------------------------------- summaries
def run_summary(spec: RunSpec, result: RunResult) -> dict[str, Any]:
    """A run's figures from its folder: the final evaluation and its training wall time."""
    cfg = spec.config
    run: dict[str, Any] = {
        "name": spec.name,
        "setting": cfg["setting"],
        "algo": cfg["algo"],
        "seed": cfg["seed"],
        "run_dir": result.run_dir,
        "status": result.status,
        "error": result.error,
        "call_wall_time_s": result.wall_time_s,
        "wall_time_s": None,
        "final": None,
        "final_episode": None,
    }
    if result.status == "failed":
        return run
    progress = complete_rows(Path(result.run_dir) / "progress.csv")
    evals = complete_rows(Path(result.run_dir) / "eval.csv")
    # train.loop's wall_time_s carries over resumes, so it is the run's whole training time.
    run["wall_time_s"] = float(progress[-1]["wall_time_s"]) if progress else None
    if evals:
        run["final"] = {m: float(evals[-1][m]) for m in METRICS}
        run["final_episode"] = int(evals[-1]["episode"])
    return run


def _group_summaries(runs: list[dict[str, Any]], settings: Sequence[str], algos: Sequence[str]) -> list[dict]:
    """Per (setting, algo): mean and std over the seeds that finished (population std, as
    :func:`train.evaluate.summarise`; 0 for a single seed)."""
    groups = []
    for setting in settings:
        for algo in algos:
            mine = [r for r in runs if r["setting"] == setting and r["algo"] == algo]
            ok = [r for r in mine if r["final"] is not None]
            group: dict[str, Any] = {
                "setting": setting,
                "algo": algo,
                "seeds": len(mine),
                "finished": len(ok),
                "wall_time_s": sum(r["wall_time_s"] or 0.0 for r in mine),
            }
            for m in METRICS:
                values = [r["final"][m] for r in ok]
                group[m] = {"mean": float(np.mean(values)), "std": float(np.std(values))} if values else None
            groups.append(group)
    return groups


def _add_causal_ceiling(groups: list[dict[str, Any]], runs: list[dict[str, Any]], out: Path) -> None:
    """Per group: ``causal_secrecy``, the causal controller on the runs' evaluation episodes (the ceiling
    without an oracle, cached in ``out``), and ``fraction_of_causal``, the group's secrecy rate over it."""
    from train.loop import load_run_config
    from train.references import causal_reference

    for g in groups:
        g["causal_secrecy"] = g["fraction_of_causal"] = None
        done = [r for r in runs if r["setting"] == g["setting"] and r["algo"] == g["algo"] and r["final"] is not None]
        if not done:
            continue
        cfg = load_run_config(done[0]["run_dir"])
        ceiling = causal_reference(cfg.evaluation_swarm_config(), cfg.eval_episodes, out)["secrecy_rate"]["mean"]
        g["causal_secrecy"] = ceiling
        g["fraction_of_causal"] = g["secrecy_rate"]["mean"] / ceiling if ceiling > 0 else None


def cell(stat: Mapping[str, float] | None) -> str:
    return "n/a" if stat is None else f"{stat['mean']:.3f} ± {stat['std']:.3f}"


def results_markdown(report: Mapping[str, Any]) -> str:
    """The two tables of ``results.md``: per (setting, algo), then per run."""
    lines = [
        "# Comparison of settings and algorithms",
        "",
        f"K = {report['uavs']} UAVs, {report['episodes']} training episodes per run, seeds "
        f"{', '.join(map(str, report['seeds']))}. Final evaluation (last row of each run's eval.csv), "
        'mean ± std over seeds; wall time is the sum of the runs\' training times; "of causal ceiling" is '
        "the secrecy rate over the causal controller's on the same evaluation episodes.",
        "",
        "| setting/algo | seeds | secrecy rate | energy (J) | reward | wall time (s) | of causal ceiling |",
        "|---|---|---|---|---|---|---|",
    ]
    for g in report["groups"]:
        seeds = f"{g['finished']}/{g['seeds']}"
        frac = g.get("fraction_of_causal")
        lines.append(
            f"| {g['setting']}/{g['algo']} | {seeds} | {cell(g['secrecy_rate'])} | "
            f"{cell(g['energy_j'])} | {cell(g['reward'])} | {g['wall_time_s']:.1f} | "
            f"{'n/a' if frac is None else f'{frac:.1%}'} |"
        )
    lines += ["", *runs_markdown(report["runs"])]
    lines += [
        "",
        f"Total training wall time {report['total_train_wall_time_s']:.1f} s over {len(report['runs'])} "
        f"runs; this call took {report['this_call_wall_time_s']:.1f} s ({report['backend']} backend, "
        f"{report['jobs']} jobs).",
    ]
    lines += failed_markdown(report["runs"])
    return "\n".join(lines) + "\n"


def runs_markdown(runs: Sequence[Mapping[str, Any]]) -> list[str]:
    """Markdown table lines, one row per run: status, final evaluation, wall time."""
    lines = ["| run | status | secrecy rate | energy (J) | reward | wall time (s) |", "|---|---|---|---|---|---|"]
    for r in runs:
        f = r["final"]
        vals = [f"{f[m]:.3f}" for m in ("secrecy_rate", "energy_j", "reward")] if f else ["n/a"] * 3
        wall = f"{r['wall_time_s']:.1f}" if r["wall_time_s"] is not None else "n/a"
        lines.append(f"| {r['name']} | {r['status']} | {' | '.join(vals)} | {wall} |")
    return lines


def failed_markdown(runs: Sequence[Mapping[str, Any]]) -> list[str]:
    """Lines naming each failed run and its error (none when every run finished)."""
    failed = [r for r in runs if r["status"] == "failed"]
    if not failed:
        return []
    return [
        "",
        "Failed runs (run the command again to retry them):",
        "",
        *[f"- {r['name']}: {r['error']}" for r in failed],
    ]


def _groups_csv(groups: Sequence[Mapping[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(
        ["setting", "algo", "seeds", "finished"]
        + [f"{m}_{s}" for m in METRICS for s in ("mean", "std")]
        + ["wall_time_s", "causal_secrecy", "fraction_of_causal"]
    )
    for g in groups:
        stats = [("" if g[m] is None else f"{g[m][s]:.6g}") for m in METRICS for s in ("mean", "std")]
        causal = [("" if g.get(k) is None else f"{g[k]:.6g}") for k in ("causal_secrecy", "fraction_of_causal")]
        writer.writerow(
            [g["setting"], g["algo"], g["seeds"], g["finished"], *stats, f"{g['wall_time_s']:.3f}", *causal]
        )
    return buf.getvalue()


def runs_csv(runs: Sequence[Mapping[str, Any]]) -> str:
    """``runs.csv``: one row per run (status, final evaluation, wall time, folder)."""
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(["name", "setting", "algo", "seed", "status", *METRICS, "wall_time_s", "run_dir"])
    for r in runs:
        finals = [("" if r["final"] is None else f"{r['final'][m]:.6g}") for m in METRICS]
        wall = "" if r["wall_time_s"] is None else f"{r['wall_time_s']:.3f}"
        writer.writerow([r["name"], r["setting"], r["algo"], r["seed"], r["status"], *finals, wall, r["run_dir"]])
    return buf.getvalue()


# ------------------------------------------------------------------------------ figures
def _plot_metric(
    runs: list[dict[str, Any]], settings: Sequence[str], algos: Sequence[str], metric: str, window: int, out: Path
) -> Path:
    """``curves_{metric}.png``: per (setting, algo) the mean over seeds of the smoothed
    training curve, with a min..max band over the seeds."""
    groups = [
        (
            f"{setting}/{algo}",
            [r["run_dir"] for r in runs if r["setting"] == setting and r["algo"] == algo and r["status"] != "failed"],
        )
        for setting in settings
        for algo in algos
    ]
    return plot_seed_bands(groups, metric, window, out / f"curves_{metric}.png")


# ---------------------------------------------------------------------------------- CLI
def _split(name: str, text: str) -> list[str]:
    items = [t.strip() for t in text.split(",")]
    if not text.strip() or any(not t for t in items):
        raise ConfigError(f"--{name} {text!r}: give a comma-separated list such as a,b")
    return items


def _ints(name: str, text: str) -> list[int]:
    try:
        return [int(t) for t in _split(name, text)]
    except ValueError:
        raise ConfigError(f"--{name} {text!r}: give comma-separated integers such as 0,1,2") from None


def cmd_compare(args: argparse.Namespace) -> int:
    """Run ``compare`` from parsed arguments; prints the table and where the files are.

    Exit status 1 when a run failed (its error is in the table), 0 otherwise.
    """
    if args.ray_address is not None and args.backend != "ray":
        raise ConfigError("--ray-address needs --backend ray")
    report = compare(
        settings=_split("settings", args.settings),
        algos=_split("algos", args.algos),
        seeds=_ints("seeds", args.seeds),
        uavs=args.uavs,
        episodes=args.episodes,
        out=Path(args.out),
        jobs=args.jobs,
        backend=args.backend,
        ray_address=args.ray_address,
        overrides=args.overrides,
        progress=not args.no_progress,
    )
    out = Path(args.out)
    print(results_markdown(report))
    print(
        f"results in {out}/: results.md, results.csv, runs.csv, compare.json, "
        f"{', '.join(Path(p).name for p in report['files']['figures'])}; run folders in {out / 'runs'}/"
    )
    return 1 if any(r["status"] == "failed" for r in report["runs"]) else 0


def add_compare_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``compare`` on a ``parser.add_subparsers()`` object; sets ``func=cmd_compare``."""
    p = subparsers.add_parser(
        "compare", help="train settings x algorithms x seeds and compare them", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("--settings", default="flat,ctde,independent", help="comma-separated settings")
    p.add_argument("--algos", default="gdmtd3,td3", help="comma-separated algorithms")
    p.add_argument("--seeds", default="0,1,2", help="comma-separated seeds")
    p.add_argument("--uavs", type=int, default=8, help="number of UAVs K")
    p.add_argument("--episodes", type=int, default=500, help="training episodes per run")
    p.add_argument(
        "--jobs",
        type=int,
        default=2,
        help="runs at a time (local backend / local Ray; 1: in this process, one after the other)",
    )
    p.add_argument("--out", default="runs/cmp", help="output folder (run folders go to OUT/runs/)")
    p.add_argument("--backend", choices=BACKENDS, default="local", help="local processes or Ray tasks")
    p.add_argument("--ray-address", default=None, help="existing Ray cluster (default: start a local Ray)")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config field of every run: env.episode_length=20, "
        "agent.learning_starts=100, eval_every=5 (repeatable)",
    )
    p.add_argument("--no-progress", action="store_true", help="no line per finished run")
    p.set_defaults(func=cmd_compare)
    return p


__all__ = [
    "GRID_KEYS",
    "METRICS",
    "add_compare_parser",
    "build_specs",
    "cmd_compare",
    "compare",
    "results_markdown",
    "run_name",
]
