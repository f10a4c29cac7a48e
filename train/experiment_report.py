"""What ``swarmcb experiment`` reports once its runs are trained.

Group summaries (final evaluation, mean ± std over seeds), the training-curve figures,
the deployments table, ``results.csv`` and ``summary.md``.  Every learned group's
secrecy rate is also given as a fraction of the per-step optimiser's
(:mod:`swarm_env.controllers.optimizer`), both measured on the same first ``optimizer_episodes``
seeded evaluation episodes of the group's scenario, and as a fraction of the causal controller's
(:mod:`swarm_env.controllers.causal`, the ceiling without an oracle) on the group's own evaluation
episodes.  The optimiser's (and the causal controller's) evaluation is
cached in ``OUT/optimizer-<key>.json`` (keyed by the scenario, the episodes and the
optimiser's arguments), so an experiment started again does not pay for it twice.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from train.compare import METRICS, cell, failed_markdown, runs_markdown
from train.config import ConfigError
from train.logs import atomic_write_text
from train.plots import plot_comparison, plot_seed_bands
from train.references import _one_torch_thread, causal_reference, optimizer_reference


# ---------------------------------------------------------------------- group summaries
def group_summary(group, runs: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
    """Final evaluation (last eval.csv row) mean and population std over the group's seeds."""
    mine = [runs[s.name] for s in group.specs]
    ok = [r for r in mine if r["final"] is not None]
    summary: dict[str, Any] = {
        "label": group.label,
        "value": group.value,
        "seeds": len(mine),
        "finished": len(ok),
        "wall_time_s": sum(r["wall_time_s"] or 0.0 for r in mine),
    }
    for m in METRICS:
        vals = [r["final"][m] for r in ok]
        summary[m] = {"mean": float(np.mean(vals)), "std": float(np.std(vals))} if vals else None
    return summary


def plot_curves(groups: Sequence, runs: Mapping[str, dict[str, Any]], metric: str, window: int, out: Path) -> Path:
    """``curves_{metric}.png``: per group the mean over seeds of the smoothed progress.csv
    curve, with a min..max band over the seeds (as ``swarmcb compare``)."""
    bands = [(g.label, [s.run_dir for s in g.specs if runs[s.name]["status"] != "failed"]) for g in groups]
    return plot_seed_bands(bands, metric, window, out / f"curves_{metric}.png")


def add_causal_fractions(
    groups: Sequence, summaries: Sequence[dict[str, Any]], runs: Mapping[str, dict[str, Any]], out: Path
) -> None:
    """Set ``causal_secrecy`` (the causal controller on the group's evaluation episodes) and
    ``fraction_of_causal`` (the group's final secrecy rate over it) in each group summary."""
    from train.loop import load_run_config

    for group, summary in zip(groups, summaries):
        finished = [s for s in group.specs if runs[s.name]["final"] is not None]
        summary.update(causal_secrecy=None, fraction_of_causal=None)
        if not finished or summary["secrecy_rate"] is None:
            continue
        cfg = load_run_config(finished[0].run_dir)
        ceiling = causal_reference(cfg.evaluation_swarm_config(), cfg.eval_episodes, out)["secrecy_rate"]["mean"]
        summary.update(
            causal_secrecy=ceiling,
            fraction_of_causal=summary["secrecy_rate"]["mean"] / ceiling if ceiling > 0 else None,
        )


def trained_secrecy(run_dir: str, episodes: int) -> float:
    """Mean secrecy rate of a finished run's final checkpoint on the first ``episodes``
    evaluation episodes (deterministic policy, as in its eval.csv)."""
    from train.evaluate import evaluate, summarise
    from train.loop import evaluation_policy, load_run_config, load_trained

    with _one_torch_thread():
        cfg = load_run_config(run_dir)
        env, agent, _ = load_trained(run_dir, cfg)
        results = evaluate(env, evaluation_policy(agent, cfg), episodes)
    return summarise(results)["secrecy_rate"]["mean"]


def add_optimizer_fractions(
    groups: Sequence,
    summaries: Sequence[dict[str, Any]],
    runs: Mapping[str, dict[str, Any]],
    episodes: int,
    optimizer_args: Mapping[str, Any],
    out: Path,
) -> None:
    """Set ``optimizer_secrecy``, ``secrecy_on_optimizer_episodes`` and ``fraction_of_optimizer``
    in each group summary (None where no run finished or ``episodes`` is 0)."""
    from train.loop import load_run_config

    for group, summary in zip(groups, summaries):
        finished = [s for s in group.specs if runs[s.name]["final"] is not None]
        summary.update(optimizer_secrecy=None, secrecy_on_optimizer_episodes=None, fraction_of_optimizer=None)
        if not finished or episodes < 1:
            continue
        swarm = load_run_config(finished[0].run_dir).evaluation_swarm_config()
        reference = optimizer_reference(swarm, episodes, optimizer_args, out)["secrecy_rate"]["mean"]
        learned = float(np.mean([trained_secrecy(s.run_dir, episodes) for s in finished]))
        summary.update(
            optimizer_secrecy=reference,
            secrecy_on_optimizer_episodes=learned,
            fraction_of_optimizer=learned / reference if reference > 0 else None,
        )


def deployments_report(
    group,
    runs: Mapping[str, dict[str, Any]],
    optimizer_episodes: int,
    optimizer_args: Mapping[str, Any],
    out: Path,
    report: dict[str, Any],
) -> dict[str, Any]:
    """GDMTD3's final evaluation, the four deployments and the optimiser on the same seeded
    evaluation episodes; the fractions of the optimiser's secrecy rate use only the
    (fewer) episodes the optimiser ran, for every policy."""
    from train.evaluate import evaluate_baselines
    from train.loop import load_run_config

    trained = [s for s in group.specs if runs[s.name]["final"] is not None]
    if not trained:
        raise ConfigError("deployments: no GDMTD3 run finished; run the experiment again to retry")
    cfg = load_run_config(trained[0].run_dir)
    swarm, episodes = cfg.evaluation_swarm_config(), cfg.eval_episodes
    n_opt = min(optimizer_episodes, episodes)

    gdm = group_summary(group, runs)
    policies: dict[str, dict[str, Any]] = {"gdmtd3": {m: gdm[m] for m in METRICS}}
    policies.update(evaluate_baselines(swarm, episodes))
    policies["causal"] = causal_reference(swarm, episodes, out)
    ceiling = policies["causal"]["secrecy_rate"]["mean"]
    for s in policies.values():
        s["fraction_of_causal"] = s["secrecy_rate"]["mean"] / ceiling if ceiling > 0 else None
    on_subset: dict[str, float] = {}
    if n_opt:
        reference = optimizer_reference(swarm, n_opt, optimizer_args, out)
        policies["optimizer"] = {m: reference[m] for m in METRICS}
        report["optimizer_wall_time_s"] = reference["wall_time_s"]
        on_subset["optimizer"] = reference["secrecy_rate"]["mean"]
        # The same first n_opt episodes for the others (DeploymentPolicy's random stream restarts too).
        for pname, s in evaluate_baselines(swarm, n_opt).items():
            on_subset[pname] = s["secrecy_rate"]["mean"]
        on_subset["causal"] = causal_reference(swarm, n_opt, out)["secrecy_rate"]["mean"]
        on_subset["gdmtd3"] = float(np.mean([trained_secrecy(s.run_dir, n_opt) for s in trained]))
    for pname, s in policies.items():
        ref = on_subset.get("optimizer")
        s["fraction_of_optimizer"] = (on_subset[pname] / ref) if ref and pname in on_subset else None
    if n_opt:  # the optimiser ran only the first n_opt episodes: its causal fraction is taken there
        policies["optimizer"]["fraction_of_causal"] = on_subset["optimizer"] / on_subset["causal"]

    report["eval_episodes"], report["optimizer_episodes"] = episodes, n_opt
    report["figures"] = [str(plot_comparison(policies, out / "deployments.png"))]
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(
        [
            "policy",
            *[f"{m}_{s}" for m in METRICS for s in ("mean", "std")],
            "fraction_of_causal",
            "fraction_of_optimizer",
        ]
    )
    for pname, s in policies.items():
        stats = [f"{s[m][k]:.6g}" for m in METRICS for k in ("mean", "std")]
        fracs = [s["fraction_of_causal"], s["fraction_of_optimizer"]]
        writer.writerow([pname, *stats, *("" if f is None else f"{f:.6g}" for f in fracs)])
    atomic_write_text(out / "results.csv", buf.getvalue())
    return policies


# --------------------------------------------------------------------------- files
def _fraction(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.1%}"


def summary_markdown(report: Mapping[str, Any]) -> str:
    """``summary.md``: what ran, the per-group (or per-policy) table and the per-run table."""
    lines = [
        f"# {report['title']}",
        "",
        f"Experiment `{report['experiment']}`, preset `{report['preset']}`: {report['episodes']} training "
        f"episodes per run, seeds {', '.join(map(str, report['seeds']))}"
        + (f", overrides `{' '.join(report['overrides'])}`" if report["overrides"] else "")
        + ".",
        "",
    ]
    if "policies" in report:
        lines += [
            f"Final evaluation on the same {report['eval_episodes']} seeded episodes (GDMTD3: mean ± std "
            "over seeds of each run's last eval.csv row; deployments: over episodes); the optimiser ran "
            f"the first {report['optimizer_episodes']} of them, and every fraction of its secrecy rate is "
            "taken on those episodes; the causal controller (the ceiling without an oracle) ran all of them.",
            "",
            "| policy | secrecy rate | energy (J) | reward | secrecy / causal ceiling | secrecy / optimiser |",
            "|---|---|---|---|---|---|",
        ]
        for pname, s in report["policies"].items():
            lines.append(
                f"| {pname} | {cell(s['secrecy_rate'])} | {cell(s['energy_j'])} | "
                f"{cell(s['reward'])} | {_fraction(s.get('fraction_of_causal'))} | "
                f"{_fraction(s['fraction_of_optimizer'])} |"
            )
    else:
        lines += [
            "Final evaluation (last row of each run's eval.csv), mean ± std over seeds.  The last two "
            f"columns are measured on the first {report.get('optimizer_episodes', 0)} evaluation "
            "episodes: the per-step optimiser's secrecy rate there, and the group's (mean over seeds) "
            "as a fraction of it.  The causal columns: the causal controller (the ceiling without an "
            "oracle) on the group's own evaluation episodes, and the group's secrecy rate as a fraction of it.",
            "",
            "| group | seeds | secrecy rate | energy (J) | reward | wall time (s) | causal ceiling | "
            "secrecy / causal | optimiser secrecy | secrecy / optimiser |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for g in report["groups"]:
            ref, causal = g.get("optimizer_secrecy"), g.get("causal_secrecy")
            lines.append(
                f"| {g['label']} | {g['finished']}/{g['seeds']} | {cell(g['secrecy_rate'])} | "
                f"{cell(g['energy_j'])} | {cell(g['reward'])} | {g['wall_time_s']:.1f} | "
                f"{'n/a' if causal is None else f'{causal:.3f}'} | {_fraction(g.get('fraction_of_causal'))} | "
                f"{'n/a' if ref is None else f'{ref:.3f}'} | {_fraction(g.get('fraction_of_optimizer'))} |"
            )
    lines += ["", *runs_markdown(report["runs"])]
    lines += ["", "Figures: " + ", ".join(Path(p).name for p in report["figures"]) + "."]
    lines += failed_markdown(report["runs"])
    return "\n".join(lines) + "\n"


def groups_csv(groups: Sequence[Mapping[str, Any]]) -> str:
    """``results.csv`` of a non-deployments experiment: one row per group."""
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(
        [
            "group",
            "value",
            "seeds",
            "finished",
            *[f"{m}_{s}" for m in METRICS for s in ("mean", "std")],
            "wall_time_s",
            "causal_secrecy",
            "fraction_of_causal",
            "optimizer_secrecy",
            "secrecy_on_optimizer_episodes",
            "fraction_of_optimizer",
        ]
    )
    for g in groups:
        stats = [("" if g[m] is None else f"{g[m][s]:.6g}") for m in METRICS for s in ("mean", "std")]
        extra = [
            ("" if g.get(k) is None else f"{g[k]:.6g}")
            for k in (
                "causal_secrecy",
                "fraction_of_causal",
                "optimizer_secrecy",
                "secrecy_on_optimizer_episodes",
                "fraction_of_optimizer",
            )
        ]
        writer.writerow([g["label"], g["value"], g["seeds"], g["finished"], *stats, f"{g['wall_time_s']:.3f}", *extra])
    return buf.getvalue()


__all__ = [
    "add_causal_fractions",
    "add_optimizer_fractions",
    "causal_reference",
    "deployments_report",
    "group_summary",
    "groups_csv",
    "optimizer_reference",
    "plot_curves",
    "summary_markdown",
    "trained_secrecy",
]
