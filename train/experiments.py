"""``swarmcb experiment NAME``: reproduce one of the paper's Section VI figures.

    swarmcb experiment drl --preset quick [--out runs/experiments/drl] [--jobs 2] [--backend local|ray]
        [--set KEY=VALUE ...]

=============  ==========================================================  =======================
NAME           what is trained and compared                                ``experiment.values``
=============  ==========================================================  =======================
deployments    GDMTD3 (trained) vs random/LAA/PAA/CAA and the per-step     (none)
               optimiser, on the same seeded evaluation episodes
drl            gdmtd3, td3, ddpg, sac, ppo, transformer_td3                algorithms
seeds          GDMTD3 reward curves, one line per seed                     seeds
schedules      GDMTD3 with agent.schedule vp / linear / cosine             schedules
steps          GDMTD3 with agent.denoising_steps T                         T values
uavs           GDMTD3 at K = 4, 8, 12, 16                                  K values
settings       GDMTD3 flat vs ctde vs independent                          settings
=============  ==========================================================  =======================

Presets: ``paper`` is Table III as it stands (8000 episodes, K = 8, 3 seeds, 5 for
``seeds``); ``quick`` scales episodes, seeds and the compared values down so that each
experiment takes at most ~30 minutes on a 2-core machine (see :data:`QUICK`), and says so.

Every run trains into ``OUT/runs/NAME`` through :func:`train.runner.run_all`, so an
experiment started again skips its finished runs and resumes the others.  ``OUT`` then
holds ``summary.md``, ``results.csv`` (per group: final evaluation, mean ± std over
seeds), ``runs.csv`` (per run), ``curves_{reward,secrecy_rate,energy_j}.png`` (mean over
seeds of the smoothed training curves) and ``final.png`` (bars of the final evaluation);
``deployments`` writes ``deployments.png`` and ``results.csv`` per policy instead, with
each policy's secrecy rate as a fraction of the optimiser's.

``--set`` applies to every run, after the preset, so ``--set episodes=3`` wins over it.
Besides TrainConfig keys (``episodes``, ``env.*``, ``agent.*``; an ``agent.*`` key is
applied only to the algorithms that have it, e.g. not ``learning_starts`` to ppo) it takes

* ``experiment.seeds=[0,1]``: the seeds of every group;
* ``experiment.values=[2,3]``: the values compared (right-hand column above), e.g. a
  shorter K list for ``uavs``;
* ``experiment.optimizer_episodes=N``: evaluation episodes of the (slow) optimiser;
* ``optimizer.candidates|restarts|iterations|lr=...``: :class:`agents.optimizer.PerStepOptimizer`
  arguments (``deployments`` only; small values make it cheap in tests).

The keys the experiment varies itself (``algo``, ``setting``, ``seed`` and the experiment's
own axis, e.g. ``agent.schedule`` for ``schedules``) are refused: they would make every
group identical.  Use ``experiment.values`` / ``experiment.seeds`` for those.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from train.compare import METRICS, cell, failed_markdown, run_summary, runs_csv, runs_markdown
from train.config import ConfigError, apply_overrides, from_mapping
from train.logs import atomic_write_text, write_json
from train.plots import CURVE_METRICS, figure, plot_comparison, read_progress, smooth
from train.runner import BACKENDS, RunSpec, run_all

PRESETS = ("quick", "paper")
DEFAULT_OUT = Path("runs/experiments")


# ------------------------------------------------------------------------------ plans
@dataclass(frozen=True)
class Plan:
    """The budget of one experiment under one preset (before ``--set`` overrides).

    values: what the experiment compares (its axis); seeds: per group.
    learning_starts: ``agent.learning_starts`` for the algorithms that have it (None: their default).
    optimizer_episodes / optimizer: the per-step optimiser's episodes and arguments (deployments).
    """

    episodes: int
    seeds: tuple[int, ...]
    values: tuple[Any, ...]
    eval_every: int
    eval_episodes: int
    learning_starts: int | None = None
    optimizer_episodes: int = 0
    optimizer: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Experiment:
    """One figure of the paper: ``group(value)`` is the TrainConfig mapping of the group
    with that value (before seed, preset and overrides); ``axis`` is the config key it sets
    (refused in ``--set``); ``label(value)`` names the group in tables and legends."""

    name: str
    title: str
    axis: str | None
    group: Callable[[Any], dict[str, Any]]
    label: Callable[[Any], str]


def _gdm(**agent: Any) -> dict[str, Any]:
    return {"algo": "gdmtd3", "setting": "flat", "agent": dict(agent)}


EXPERIMENTS: dict[str, Experiment] = {e.name: e for e in (
    Experiment("deployments", "GDMTD3 vs deployment strategies and the per-step optimiser", None,
               lambda v: _gdm(), lambda v: "gdmtd3"),
    Experiment("drl", "GDMTD3 vs DRL benchmarks", "algo",
               lambda v: {"algo": v, "setting": "flat", "agent": {}}, str),
    # One group per seed: the figure shows each seed's curve, not their mean.
    Experiment("seeds", "GDMTD3 with different random seeds", "seed", lambda v: _gdm(), lambda v: f"seed {v}"),
    Experiment("schedules", "GDMTD3 with different noise schedules", "agent.schedule",
               lambda v: _gdm(schedule=v), str),
    Experiment("steps", "GDMTD3 with different denoising steps T", "agent.denoising_steps",
               lambda v: _gdm(denoising_steps=v), lambda v: f"T={v}"),
    Experiment("uavs", "GDMTD3 with different numbers of UAVs K", "env.num_uavs",
               lambda v: {**_gdm(), "env": {"num_uavs": v}}, lambda v: f"K={v}"),
    Experiment("settings", "GDMTD3 as one agent (flat), CTDE or independent learners", "setting",
               lambda v: {"algo": "gdmtd3", "setting": v, "agent": {}}, str),
)}

_ALGOS = ("gdmtd3", "td3", "ddpg", "sac", "ppo", "transformer_td3")
_PAPER_VALUES: dict[str, tuple[Any, ...]] = {
    "deployments": ("gdmtd3",), "drl": _ALGOS, "seeds": (0, 1, 2, 3, 4), "schedules": ("vp", "linear", "cosine"),
    "steps": tuple(range(1, 11)), "uavs": (4, 8, 12, 16), "settings": ("flat", "ctde", "independent"),
}

# Table III: M = 8000 episodes, K = 8, B = 128, gamma = 0.9, T = 4 (the algorithm defaults).
PAPER: dict[str, Plan] = {
    name: Plan(episodes=8000, seeds=(0, 1, 2), values=values, eval_every=50, eval_episodes=50 if
               name == "deployments" else 5, optimizer_episodes=10 if name == "deployments" else 0)
    for name, values in _PAPER_VALUES.items()
}
PAPER["seeds"] = replace(PAPER["seeds"], seeds=(0,))  # the seeds are the values; each group is one seed

# Quick budgets, sized with the measured cost of a 100-slot K=8 episode on one thread
# (flat gdmtd3 1.1 s, td3 0.4 s, ctde gdmtd3 3.3 s, independent 0.9 s; see _episode_cost)
# to finish within ~25 minutes with 2 jobs; :func:`estimate_wall_time` prints the estimate.
_Q = dict(learning_starts=1000, eval_episodes=5)
QUICK: dict[str, Plan] = {
    # 2 x 1000 gdmtd3 episodes in parallel (~19 min) + optimiser 3 x 100 slots (~1 min).
    "deployments": Plan(1000, (0, 1), ("gdmtd3",), 100, 10, 1000, optimizer_episodes=3),
    # 6 algorithms x 2 seeds x 300 episodes: ~4.1 s per episode of all six, on 2 cores.
    "drl": Plan(300, (0, 1), _ALGOS, 30, **_Q),
    # 4 seeds x 600 episodes: 2 rounds of 2 parallel runs.
    "seeds": Plan(600, (0,), (0, 1, 2, 3), 60, **_Q),
    "schedules": Plan(450, (0, 1), ("vp", "linear", "cosine"), 45, **_Q),
    "steps": Plan(400, (0,), (1, 2, 4, 6, 10), 40, **_Q),
    "uavs": Plan(400, (0,), (4, 8, 12, 16), 40, **_Q),
    "settings": Plan(250, (0, 1), ("flat", "ctde", "independent"), 25, **_Q),
}


# ------------------------------------------------------------------------- cost model
# Seconds per 100-slot K=8 episode on one thread (measured; sac/ppo/ddpg/transformer estimated).
_FLAT_COST = {"gdmtd3": 1.1, "td3": 0.4, "ddpg": 0.4, "sac": 0.7, "ppo": 0.5, "transformer_td3": 1.0}
_SETTING_FACTOR = {"flat": 1.0, "ctde": 3.3 / 1.1, "independent": 0.9 / 1.1}
_OPTIMIZER_SLOT_S = 0.2  # per slot at K=8 with the default 1024 candidates x 8 restarts x 100 iterations


def _episode_cost(config: Mapping[str, Any]) -> float:
    """Estimated seconds of one training episode of a run mapping (a rough model, for planning)."""
    from agents.registry import algorithm_defaults

    algo, agent, env = config["algo"], config.get("agent", {}), config.get("env", {})
    cost = _FLAT_COST[algo]
    if algo == "gdmtd3":  # the diffusion actor costs ~linearly in T on top of a td3
        steps = agent.get("denoising_steps", algorithm_defaults("gdmtd3")["denoising_steps"])
        cost = _FLAT_COST["td3"] + (cost - _FLAT_COST["td3"]) * steps / 4
    k = env.get("num_uavs", 8)
    return cost * _SETTING_FACTOR[config["setting"]] * max(0.5, (k / 8) ** 1.25) * env.get("episode_length", 100) / 100


def estimate_wall_time(costs: Sequence[float], jobs: int) -> float:
    """Makespan of runs costing ``costs`` seconds on ``jobs`` workers taking them in this order."""
    workers = [0.0] * max(1, jobs)
    for cost in costs:
        workers[workers.index(min(workers))] += cost
    return max(workers)


# --------------------------------------------------------------------------- overrides
def _parse_list(key: str, raw: str) -> tuple[Any, ...]:
    """``[1,2]``, ``1,2`` or ``vp,linear`` -> a tuple (numbers where they parse)."""
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = None
    if not isinstance(value, list):
        items = [t.strip() for t in raw.strip("[]").split(",")]
        if not raw.strip() or any(not t for t in items):
            raise ConfigError(f"--set {key}={raw!r}: give a list such as [1,2] or a,b")
        value = []
        for t in items:
            try:
                value.append(json.loads(t))
            except json.JSONDecodeError:
                value.append(t)
    if not value or len(set(map(str, value))) != len(value):
        raise ConfigError(f"--set {key}={raw!r}: give at least one value and no repeats")
    return tuple(value)


def split_overrides(exp: Experiment, plan: Plan, overrides: Sequence[str]) -> tuple[Plan, list[str]]:
    """Take the ``experiment.*`` and ``optimizer.*`` keys out of ``overrides`` into ``plan``;
    return it with the remaining (TrainConfig) overrides.  Refuses the experiment's own keys."""
    rest: list[str] = []
    optimizer = dict(plan.optimizer)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r} must look like key=value or section.key=value")
        key, raw = (s.strip() for s in item.split("=", 1))
        if key == "experiment.seeds" or (key == "experiment.values" and exp.axis == "seed"):
            seeds = _parse_list(key, raw)
            if any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds):
                raise ConfigError(f"--set {key}={raw!r}: seeds are integers >= 0")
            # For the seeds experiment the seeds are the compared values.
            plan = replace(plan, values=seeds) if exp.axis == "seed" else replace(plan, seeds=seeds)
        elif key == "experiment.values":
            if exp.axis is None:
                raise ConfigError(f"experiment {exp.name} compares no values; experiment.values does not apply")
            plan = replace(plan, values=_parse_list(key, raw))
        elif key == "experiment.optimizer_episodes":
            if exp.name != "deployments" or not raw.isdigit():
                raise ConfigError(f"--set {item}: an integer >= 0, for the deployments experiment only")
            plan = replace(plan, optimizer_episodes=int(raw))
        elif key.startswith("optimizer."):
            name = key.split(".", 1)[1]
            if exp.name != "deployments" or name not in ("candidates", "restarts", "iterations", "lr"):
                raise ConfigError(f"--set {key}: optimizer.candidates|restarts|iterations|lr, "
                                  "for the deployments experiment only")
            try:
                optimizer[name] = float(raw) if name == "lr" else int(raw)
            except ValueError:
                raise ConfigError(f"--set {item}: expected a number") from None
        elif key.startswith("experiment."):
            raise ConfigError(f"unknown key {key!r}; experiment.seeds, experiment.values, "
                              "experiment.optimizer_episodes")
        elif key in ("algo", "setting", "seed") or key == exp.axis:
            raise ConfigError(f"--set {key}=... would make every group of {exp.name} the same; "
                              "use --set experiment.values=... or experiment.seeds=...")
        else:
            rest.append(item)
    return replace(plan, optimizer=optimizer), rest


def _for_algo(algo: str, overrides: Sequence[str], agent_keys: set[str]) -> list[str]:
    """The overrides that apply to ``algo``: ``agent.X`` only where ``algo`` has X."""
    from agents.registry import algorithm_defaults

    defaults = algorithm_defaults(algo)
    out = []
    for item in overrides:
        key = item.split("=", 1)[0].strip()
        if key.startswith("agent."):
            if key[6:] not in agent_keys:
                raise ConfigError(f"unknown agent field {key[6:]!r} for any algorithm of this experiment")
            if key[6:] not in defaults:
                continue
        out.append(item)
    return out


# ------------------------------------------------------------------------------ specs
@dataclass(frozen=True)
class Group:
    """The runs of one compared value: its table/legend label and one RunSpec per seed."""

    label: str
    value: Any
    specs: list[RunSpec]


def build_groups(exp: Experiment, plan: Plan, overrides: Sequence[str], out: Path) -> list[Group]:
    """One validated RunSpec per (value, seed); bad input fails here, before any run starts."""
    from agents.registry import ALGORITHMS, algorithm_defaults

    values = plan.values
    algos = {exp.group(v)["algo"] for v in values}
    if not algos <= set(ALGORITHMS):
        raise ConfigError(f"unknown algorithm(s) {sorted(algos - set(ALGORITHMS))}; choose from {', '.join(ALGORITHMS)}")
    agent_keys = set().union(*(algorithm_defaults(a) for a in algos))
    groups = []
    for value in values:
        seeds = (value,) if exp.axis == "seed" else plan.seeds  # one group per seed
        specs = []
        for seed in seeds:
            base = exp.group(value)
            algo = base["algo"]
            agent = dict(base["agent"])
            if plan.learning_starts is not None and "learning_starts" in algorithm_defaults(algo):
                agent = {"learning_starts": plan.learning_starts, **agent}
            mapping = {**base, "seed": seed, "episodes": plan.episodes, "eval_every": plan.eval_every,
                       "eval_episodes": plan.eval_episodes, "agent": agent, "env": dict(base.get("env", {}))}
            name = _run_name(exp, value, seed)
            try:
                mapping = apply_overrides(mapping, _for_algo(algo, overrides, agent_keys))
                from_mapping(mapping)
            except ConfigError as exc:
                raise ConfigError(f"{exp.name}/{name}: {exc}") from None
            specs.append(RunSpec(name, mapping, str(out / "runs" / name)))
        groups.append(Group(exp.label(value), value, specs))
    return groups


def _run_name(exp: Experiment, value: Any, seed: int) -> str:
    """The run's folder name: ``gdmtd3-s0`` (deployments, seeds), ``td3-s0``, ``T4-s0``, ``K8-s0``..."""
    if exp.axis in (None, "seed"):
        return f"gdmtd3-s{seed}"
    prefix = {"agent.schedule": "schedule-", "agent.denoising_steps": "T", "env.num_uavs": "K"}.get(exp.axis, "")
    return f"{prefix}{value}-s{seed}"


# ------------------------------------------------------------------------- experiment
@dataclass(frozen=True)
class Prepared:
    """An experiment ready to run: its plan after ``--set``, groups, specs (longest first)
    and the estimated wall time in seconds."""

    experiment: Experiment
    preset: str
    plan: Plan
    groups: list[Group]
    specs: list[RunSpec]
    estimate_s: float


def prepare_experiment(name: str, preset: str = "quick", out: str | Path | None = None, jobs: int = 2,
                       overrides: Sequence[str] = ()) -> Prepared:
    """Validate everything and build the runs, without training (bad input: ConfigError)."""
    if name not in EXPERIMENTS:
        raise ConfigError(f"unknown experiment {name!r}; choose from {', '.join(EXPERIMENTS)}")
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose from {', '.join(PRESETS)}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ConfigError(f"jobs must be an integer >= 1, got {jobs!r}")
    exp = EXPERIMENTS[name]
    out = Path(out) if out is not None else DEFAULT_OUT / name
    plan, train_overrides = split_overrides(exp, (QUICK if preset == "quick" else PAPER)[name], overrides)
    groups = build_groups(exp, plan, train_overrides, out)
    # Longest runs first: the pool takes them in this order, so the short ones fill the gaps.
    costs = {s.name: _episode_cost(s.config) * s.config["episodes"] for s in (s for g in groups for s in g.specs)}
    specs = sorted((s for g in groups for s in g.specs), key=lambda s: -costs[s.name])
    estimate = estimate_wall_time([costs[s.name] for s in specs], jobs)
    if name == "deployments":
        estimate += _optimizer_cost(specs[0].config, plan)
    return Prepared(exp, preset, plan, groups, specs, estimate)


def run_experiment(name: str, preset: str = "quick", out: str | Path | None = None, jobs: int = 2,
                   backend: str = "local", overrides: Sequence[str] = (), ray_address: str | None = None,
                   progress: bool = False, echo: Callable[[str], None] = print) -> dict[str, Any]:
    """Train (or skip) the experiment's runs, then write its figures, CSVs and ``summary.md``.

    Returns the content of ``experiment.json`` in the output folder.  ``echo`` receives
    the preset notice and the wall-time estimate before training starts.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
    prepared = prepare_experiment(name, preset, out, jobs, overrides)
    exp, plan, groups, specs, estimate = (prepared.experiment, prepared.plan, prepared.groups, prepared.specs,
                                          prepared.estimate_s)
    out = Path(out) if out is not None else DEFAULT_OUT / name
    echo(_preset_notice(exp, preset, plan, specs, jobs, estimate))

    start = time.perf_counter()
    results = {r.name: r for r in run_all(specs, backend=backend, jobs=jobs, ray_address=ray_address,
                                          progress=progress)}
    runs = {s.name: run_summary(s, results[s.name]) for s in specs}
    summaries = [_group_summary(g, runs) for g in groups]
    out.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {
        "experiment": name, "title": exp.title, "preset": preset,
        "episodes": max(s.config["episodes"] for s in specs),  # after --set episodes=
        "seeds": list(plan.seeds), "values": list(plan.values), "overrides": list(overrides),
        "groups": summaries, "runs": [runs[s.name] for g in groups for s in g.specs],
        "estimated_wall_time_s": estimate, "figures": [],
    }
    if name == "deployments":
        report["policies"] = _deployments(groups[0], runs, plan, out, report)
    else:
        window = max(1, min(50, plan.episodes // 20))
        report["smoothing_window"] = window
        report["figures"] = [str(_plot_curves(groups, runs, m, window, out)) for m in METRICS]
        finals = {g["label"]: g for g in summaries if g["secrecy_rate"] is not None}
        if finals:
            report["figures"].append(str(plot_comparison(finals, out / "final.png")))
        atomic_write_text(out / "results.csv", _groups_csv(summaries))
    report["this_call_wall_time_s"] = time.perf_counter() - start
    atomic_write_text(out / "runs.csv", runs_csv(report["runs"]))
    atomic_write_text(out / "summary.md", summary_markdown(report))
    write_json(out / "experiment.json", report)
    return report


def _optimizer_cost(config: Mapping[str, Any], plan: Plan) -> float:
    env = config.get("env", {})
    iterations = plan.optimizer.get("iterations", 100)
    return (_OPTIMIZER_SLOT_S * iterations / 100 * env.get("num_uavs", 8) / 8 * env.get("episode_length", 100)
            * plan.optimizer_episodes)


def _preset_notice(exp: Experiment, preset: str, plan: Plan, specs: Sequence[RunSpec], jobs: int,
                   estimate: float) -> str:
    """What is about to run; for the quick preset, what it scaled down from the paper's."""
    paper = PAPER[exp.name]
    episodes = sorted({s.config["episodes"] for s in specs})
    seeds, paper_seeds = (plan.values, paper.values) if exp.axis == "seed" else (plan.seeds, paper.seeds)
    lines = [f"experiment {exp.name} ({exp.title}), preset {preset}: {len(specs)} runs, "
             f"{'/'.join(map(str, episodes))} episodes each, estimated ~{estimate / 60:.0f} min with {jobs} jobs "
             "(1 thread per run, 100-slot K=8 costs measured on a 2-core machine)"]
    if preset == "quick":
        scaled = [f"episodes {plan.episodes} (paper {paper.episodes})",
                  f"seeds {list(seeds)} (paper {list(paper_seeds)})",
                  f"agent.learning_starts {plan.learning_starts} (paper: the default, 10000)",
                  f"eval every {plan.eval_every} episodes"]
        if exp.axis not in (None, "seed") and tuple(plan.values) != paper.values:
            scaled.append(f"values {list(plan.values)} (paper {list(paper.values)})")
        if exp.name == "deployments":
            scaled.append(f"optimiser episodes {plan.optimizer_episodes} (paper {paper.optimizer_episodes})")
        lines.append("quick preset, scaled down from the paper's Table III: " + "; ".join(scaled)
                     + " (--set overrides apply on top)")
    return "\n".join(lines)


# ------------------------------------------------------------------------- summaries
def _group_summary(group: Group, runs: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
    """Final evaluation (last eval.csv row) mean and population std over the group's seeds."""
    mine = [runs[s.name] for s in group.specs]
    ok = [r for r in mine if r["final"] is not None]
    summary: dict[str, Any] = {"label": group.label, "value": group.value, "seeds": len(mine),
                               "finished": len(ok), "wall_time_s": sum(r["wall_time_s"] or 0.0 for r in mine)}
    for m in METRICS:
        vals = [r["final"][m] for r in ok]
        summary[m] = {"mean": float(np.mean(vals)), "std": float(np.std(vals))} if vals else None
    return summary


def _plot_curves(groups: Sequence[Group], runs: Mapping[str, dict[str, Any]], metric: str, window: int,
                 out: Path) -> Path:
    """``curves_{metric}.png``: per group the mean over seeds of the smoothed progress.csv
    curve, with a min..max band over the seeds (as ``swarmcb compare``)."""
    fig = figure(7.0, 4.2)
    ax = fig.add_subplot(1, 1, 1)
    for group in groups:
        curves = []
        for spec in group.specs:
            if runs[spec.name]["status"] == "failed":
                continue
            try:
                data = read_progress(spec.run_dir)
            except ValueError:  # no rows yet
                continue
            curves.append((data["episode"], smooth(data[metric], window)))
        if not curves:
            continue
        n = min(len(c[1]) for c in curves)
        stack = np.stack([c[1][:n] for c in curves])
        x = curves[0][0][:n]
        line, = ax.plot(x, stack.mean(axis=0), lw=1.5, label=group.label)
        if len(curves) > 1:
            ax.fill_between(x, stack.min(axis=0), stack.max(axis=0), color=line.get_color(), alpha=0.2, lw=0)
    ax.set_xlabel("episode")
    ax.set_ylabel(CURVE_METRICS[metric])
    ax.set_title(f"mean over seeds (band: min..max), smoothed over {window} episodes", fontsize=9)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / f"curves_{metric}.png"
    fig.savefig(path)
    return path


def _deployments(group: Group, runs: Mapping[str, dict[str, Any]], plan: Plan, out: Path,
                 report: dict[str, Any]) -> dict[str, Any]:
    """GDMTD3's final evaluation, the four deployments and the optimiser on the same seeded
    evaluation episodes; the fractions of the optimiser's secrecy rate use only the
    (fewer) episodes the optimiser ran, for every policy."""
    from train.evaluate import evaluate, evaluate_baselines, summarise
    from train.loop import load_run_config

    trained = [s for s in group.specs if runs[s.name]["final"] is not None]
    if not trained:
        raise ConfigError("deployments: no GDMTD3 run finished; run the experiment again to retry")
    cfg = load_run_config(trained[0].run_dir)
    swarm, episodes = cfg.swarm_config(), cfg.eval_episodes
    n_opt = min(plan.optimizer_episodes, episodes)

    gdm = _group_summary(group, runs)
    policies: dict[str, dict[str, Any]] = {"gdmtd3": {m: gdm[m] for m in METRICS}}
    policies.update(evaluate_baselines(swarm, episodes))
    on_subset: dict[str, float] = {}
    if n_opt:
        policies["optimizer"] = summarise(evaluate(*_optimizer_policy(swarm, plan), n_opt))
        on_subset["optimizer"] = policies["optimizer"]["secrecy_rate"]["mean"]
        # The same first n_opt episodes for the others (DeploymentPolicy's random stream restarts too).
        for pname, s in evaluate_baselines(swarm, n_opt).items():
            on_subset[pname] = s["secrecy_rate"]["mean"]
        on_subset["gdmtd3"] = float(np.mean([_trained_secrecy(s.run_dir, n_opt) for s in trained]))
    for pname, s in policies.items():
        ref = on_subset.get("optimizer")
        s["fraction_of_optimizer"] = (on_subset[pname] / ref) if ref and pname in on_subset else None

    report["eval_episodes"], report["optimizer_episodes"] = episodes, n_opt
    report["figures"] = [str(plot_comparison(policies, out / "deployments.png"))]
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(["policy", *[f"{m}_{s}" for m in METRICS for s in ("mean", "std")], "fraction_of_optimizer"])
    for pname, s in policies.items():
        stats = [f"{s[m][k]:.6g}" for m in METRICS for k in ("mean", "std")]
        frac = s["fraction_of_optimizer"]
        writer.writerow([pname, *stats, "" if frac is None else f"{frac:.6g}"])
    atomic_write_text(out / "results.csv", buf.getvalue())
    return policies


def _optimizer_policy(swarm, plan: Plan):
    """``(env, policy)`` for :func:`train.evaluate.evaluate`: the optimiser reads the env's
    exact joint state (it is a ceiling, not a policy a UAV could run)."""
    from agents.optimizer import PerStepOptimizer
    from swarm_env import FlatSwarmEnv

    swarm = swarm.replace(action_mode="velocity")  # the optimiser plans velocity-mode actions
    env = FlatSwarmEnv(swarm)
    optimizer = PerStepOptimizer(swarm, **plan.optimizer)

    def policy(_obs: np.ndarray) -> np.ndarray:
        positions, _weights, eve = env.joint_state()
        return optimizer.act(positions, eve).reshape(-1)

    return env, policy


def _trained_secrecy(run_dir: str, episodes: int) -> float:
    """Mean secrecy rate of a finished run's final checkpoint on the first ``episodes``
    evaluation episodes (deterministic policy, as in its eval.csv)."""
    import torch

    from train.evaluate import evaluate, summarise
    from train.loop import load_trained

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small networks: one thread is fastest, and the caller's setting is restored
    try:
        env, agent, _ = load_trained(run_dir)
        results = evaluate(env, lambda obs: agent.act(obs, explore=False), episodes)
    finally:
        torch.set_num_threads(threads)
    return summarise(results)["secrecy_rate"]["mean"]


def summary_markdown(report: Mapping[str, Any]) -> str:
    """``summary.md``: what ran, the per-group (or per-policy) table and the per-run table."""
    lines = [f"# {report['title']}", "",
             f"Experiment `{report['experiment']}`, preset `{report['preset']}`: {report['episodes']} training "
             f"episodes per run, seeds {', '.join(map(str, report['seeds']))}"
             + (f", overrides `{' '.join(report['overrides'])}`" if report["overrides"] else "") + ".", ""]
    if "policies" in report:
        lines += [f"Final evaluation on the same {report['eval_episodes']} seeded episodes (GDMTD3: mean ± std "
                  "over seeds of each run's last eval.csv row; deployments: over episodes); the optimiser ran "
                  f"the first {report['optimizer_episodes']} of them, and every fraction of its secrecy rate is "
                  "taken on those episodes.", "",
                  "| policy | secrecy rate | energy (J) | reward | secrecy / optimiser |", "|---|---|---|---|---|"]
        for pname, s in report["policies"].items():
            frac = "n/a" if s["fraction_of_optimizer"] is None else f"{s['fraction_of_optimizer']:.1%}"
            lines.append(f"| {pname} | {cell(s['secrecy_rate'])} | {cell(s['energy_j'])} | "
                         f"{cell(s['reward'])} | {frac} |")
    else:
        lines += ["Final evaluation (last row of each run's eval.csv), mean ± std over seeds.", "",
                  "| group | seeds | secrecy rate | energy (J) | reward | wall time (s) |",
                  "|---|---|---|---|---|---|"]
        for g in report["groups"]:
            lines.append(f"| {g['label']} | {g['finished']}/{g['seeds']} | {cell(g['secrecy_rate'])} | "
                         f"{cell(g['energy_j'])} | {cell(g['reward'])} | {g['wall_time_s']:.1f} |")
    lines += ["", *runs_markdown(report["runs"])]
    lines += ["", "Figures: " + ", ".join(Path(p).name for p in report["figures"]) + "."]
    lines += failed_markdown(report["runs"])
    return "\n".join(lines) + "\n"


def _groups_csv(groups: Sequence[Mapping[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(["group", "value", "seeds", "finished", *[f"{m}_{s}" for m in METRICS for s in ("mean", "std")],
                     "wall_time_s"])
    for g in groups:
        stats = [("" if g[m] is None else f"{g[m][s]:.6g}") for m in METRICS for s in ("mean", "std")]
        writer.writerow([g["label"], g["value"], g["seeds"], g["finished"], *stats, f"{g['wall_time_s']:.3f}"])
    return buf.getvalue()


# ---------------------------------------------------------------------------------- CLI
def cmd_experiment(args: argparse.Namespace) -> int:
    """Run :func:`run_experiment` from parsed arguments; exit status 1 when a run failed."""
    if args.ray_address is not None and args.backend != "ray":
        raise ConfigError("--ray-address needs --backend ray")
    report = run_experiment(args.name, preset=args.preset, out=args.out, jobs=args.jobs, backend=args.backend,
                            overrides=args.overrides, ray_address=args.ray_address, progress=not args.no_progress)
    out = Path(args.out) if args.out else DEFAULT_OUT / args.name
    print(summary_markdown(report))
    print(f"results in {out}/: summary.md, results.csv, runs.csv, experiment.json, "
          f"{', '.join(Path(p).name for p in report['figures'])}; run folders in {out / 'runs'}/")
    return 1 if any(r["status"] == "failed" for r in report["runs"]) else 0


def add_experiment_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``experiment`` on a ``parser.add_subparsers()`` object; sets ``func=cmd_experiment``.

    NAME and --preset are checked by :func:`run_experiment` (a ConfigError), not by argparse.
    """
    p = subparsers.add_parser("experiment", help="reproduce one of the paper's figures (Section VI)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("name", metavar="NAME", help=", ".join(EXPERIMENTS))
    p.add_argument("--preset", default="quick", help="quick (scaled to ~30 min on 2 cores, default) or paper")
    p.add_argument("--out", default=None, help=f"output folder (default {DEFAULT_OUT}/NAME)")
    p.add_argument("--jobs", type=int, default=2, help="runs at a time (local backend / local Ray)")
    p.add_argument("--backend", choices=BACKENDS, default="local", help="local processes or Ray tasks")
    p.add_argument("--ray-address", default=None, help="existing Ray cluster (default: start a local Ray)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override every run (episodes=3, env.num_uavs=2, agent.batch_size=8) or the "
                        "experiment (experiment.seeds=[0], experiment.values=[2,3], optimizer.iterations=5)")
    p.add_argument("--no-progress", action="store_true", help="no line per finished run")
    p.set_defaults(func=cmd_experiment)
    return p


__all__ = ["EXPERIMENTS", "PAPER", "PRESETS", "QUICK", "Plan", "add_experiment_parser", "build_groups",
           "cmd_experiment", "estimate_wall_time", "run_experiment", "split_overrides", "summary_markdown"]
