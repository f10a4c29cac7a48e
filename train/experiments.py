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
pareto         secrecy against energy per slot over the energy weight      (:mod:`train.sweeps`)
               (and the causal controller's cruise speed): the front and
               its hypervolume
robustness     LAA, end-fire line, causal controller, the recipe under     (:mod:`train.sweeps`)
               position / phase errors, spherical propagation, E > 1,
               and a policy trained in each condition's world
=============  ==========================================================  =======================

Presets: ``paper`` is Table III as it stands (8000 episodes, K = 8, 3 seeds, 5 for
``seeds``); ``quick`` scales episodes, seeds and the compared values down so that each
experiment takes at most ~30 minutes on a 2-core machine (see :data:`QUICK`), and says so.

Every run trains into ``OUT/runs/NAME`` through :func:`train.runner.run_all`, so an
experiment started again skips its finished runs and resumes the others.  ``OUT`` then
holds ``summary.md``, ``results.csv`` (per group: final evaluation, mean ± std over
seeds), ``runs.csv`` (per run), ``curves_{reward,secrecy_rate,energy_j}.png`` (mean over
seeds of the smoothed training curves) and ``final.png`` (bars of the final evaluation);
``deployments`` writes ``deployments.png`` and ``results.csv`` per policy instead.  Every
learned group's (and policy's) secrecy rate is also reported as a fraction of the per-step
optimiser's on the same first ``experiment.optimizer_episodes`` evaluation episodes
(:mod:`train.experiment_report`).

``--set`` applies to every run, after the preset, so ``--set episodes=3`` wins over it.
Besides TrainConfig keys (``episodes``, ``env.*``, ``agent.*``; an ``agent.*`` key is
applied only to the algorithms that have it, e.g. not ``learning_starts`` to ppo) it takes

* ``experiment.seeds=[0,1]``: the seeds of every group;
* ``experiment.values=[2,3]``: the values compared (right-hand column above), e.g. a
  shorter K list for ``uavs``;
* ``experiment.optimizer_episodes=N``: evaluation episodes of the (slow) optimiser (0: none);
* ``optimizer.candidates|restarts|iterations|lr|sweeps=...``: :class:`swarm_env.controllers.optimizer.PerStepOptimizer`
  arguments (small values make it cheap in tests).

The keys the experiment varies itself (``algo``, ``setting``, ``seed`` and the experiment's
own axis, e.g. ``agent.schedule`` for ``schedules``) are refused: they would make every
group identical.  Use ``experiment.values`` / ``experiment.seeds`` for those.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from train.compare import METRICS, run_summary, runs_csv
from train.config import ConfigError, apply_overrides, from_mapping
from train.experiment_report import (
    add_causal_fractions,
    add_optimizer_fractions,
    deployments_report,
    group_summary,
    groups_csv,
    plot_curves,
    summary_markdown,
)
from train.logs import atomic_write_text, write_json
from train.plots import plot_comparison
from train.runner import BACKENDS, RunSpec, run_all

PRESETS = ("quick", "paper")
DEFAULT_OUT = Path("runs/experiments")


# ------------------------------------------------------------------------------ plans
@dataclass(frozen=True)
class Plan:
    """The budget of one experiment under one preset (before ``--set`` overrides).

    values: what the experiment compares (its axis); seeds: per group.
    learning_starts: ``agent.learning_starts`` for the algorithms that have it (None: their default).
    optimizer_episodes / optimizer: the per-step optimiser's reference episodes and arguments.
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


EXPERIMENTS: dict[str, Experiment] = {
    e.name: e
    for e in (
        Experiment(
            "deployments",
            "GDMTD3 vs deployment strategies and the per-step optimiser",
            None,
            lambda v: _gdm(),
            lambda v: "gdmtd3",
        ),
        Experiment(
            "drl", "GDMTD3 vs DRL benchmarks", "algo", lambda v: {"algo": v, "setting": "flat", "agent": {}}, str
        ),
        # One group per seed: the figure shows each seed's curve, not their mean.
        Experiment("seeds", "GDMTD3 with different random seeds", "seed", lambda v: _gdm(), lambda v: f"seed {v}"),
        Experiment(
            "schedules", "GDMTD3 with different noise schedules", "agent.schedule", lambda v: _gdm(schedule=v), str
        ),
        Experiment(
            "steps",
            "GDMTD3 with different denoising steps T",
            "agent.denoising_steps",
            lambda v: _gdm(denoising_steps=v),
            lambda v: f"T={v}",
        ),
        Experiment(
            "uavs",
            "GDMTD3 with different numbers of UAVs K",
            "env.num_uavs",
            lambda v: {**_gdm(), "env": {"num_uavs": v}},
            lambda v: f"K={v}",
        ),
        Experiment(
            "settings",
            "GDMTD3 as one agent (flat), CTDE or independent learners",
            "setting",
            lambda v: {"algo": "gdmtd3", "setting": v, "agent": {}},
            str,
        ),
    )
}

_ALGOS = ("gdmtd3", "td3", "ddpg", "sac", "ppo", "transformer_td3")
_PAPER_VALUES: dict[str, tuple[Any, ...]] = {
    "deployments": ("gdmtd3",),
    "drl": _ALGOS,
    "seeds": (0, 1, 2, 3, 4),
    "schedules": ("vp", "linear", "cosine"),
    "steps": tuple(range(1, 11)),
    "uavs": (4, 8, 12, 16),
    "settings": ("flat", "ctde", "independent"),
}

# Table III: M = 8000 episodes, K = 8, B = 128, gamma = 0.9, T = 4 (the algorithm defaults).
PAPER: dict[str, Plan] = {
    name: Plan(
        episodes=8000,
        seeds=(0, 1, 2),
        values=values,
        eval_every=50,
        eval_episodes=50 if name == "deployments" else 5,
        optimizer_episodes=10,
    )
    for name, values in _PAPER_VALUES.items()
}
PAPER["seeds"] = replace(PAPER["seeds"], seeds=(0,))  # the seeds are the values; each group is one seed

# Quick budgets, sized with the cost model below so that the seven experiments run back to
# back in about 100 minutes with 2 jobs on this 2-core machine (each well under 30);
# :func:`estimate_wall_time` prints the estimate.
_Q = dict(learning_starts=1000, eval_episodes=5, optimizer_episodes=2)
#: None
QUICK: dict[str, Plan] = {
    # 2 x 500 gdmtd3 episodes in parallel, then the deployments and the optimiser.
    "deployments": Plan(500, (0, 1), ("gdmtd3",), 50, 10, 1000, optimizer_episodes=3),
    # 6 algorithms x 1 seed x 300 episodes.
    "drl": Plan(300, (0,), _ALGOS, 30, **_Q),
    # 4 seeds x 300 episodes: 2 rounds of 2 parallel runs.
    "seeds": Plan(300, (0,), (0, 1, 2, 3), 30, **_Q),
    "schedules": Plan(200, (0, 1), ("vp", "linear", "cosine"), 20, **_Q),
    "steps": Plan(200, (0,), (1, 2, 4, 6, 10), 20, **_Q),
    "uavs": Plan(250, (0,), (4, 8, 12, 16), 25, **_Q),
    "settings": Plan(150, (0, 1), ("flat", "ctde", "independent"), 15, **_Q),
}


# ------------------------------------------------------------------------- cost model
# Seconds per 100-slot K=8 training episode with 2 runs sharing the 2 cores, measured in the
# quick-preset runs (runs.csv wall time / episodes): flat gdmtd3 1.46 (deployments), ctde
# gdmtd3 5.5 and independent 1.5 (settings); the others from the drl runs, which shared the cores with a test run
# (scaled by 0.67).  K barely matters: 250 episodes took 348 s at K=4 and 375 s at K=16.
_FLAT_COST = {"gdmtd3": 1.45, "td3": 0.9, "ddpg": 0.6, "sac": 1.35, "ppo": 0.4, "transformer_td3": 1.55}
_SETTING_FACTOR = {"flat": 1.0, "ctde": 5.5 / 1.45, "independent": 1.5 / 1.45}
_OPTIMIZER_SLOT_S = 0.11  # per slot at K=4..16 with the defaults (measured: 0.10-0.12 s, uavs)


def _episode_cost(config: Mapping[str, Any]) -> float:
    """Estimated seconds of one training episode of a run mapping (a rough model, for planning)."""
    from agents.registry import algorithm_defaults

    algo, agent, env = config["algo"], config.get("agent", {}), config.get("env", {})
    cost = _FLAT_COST[algo]
    if algo == "gdmtd3":  # the diffusion actor costs ~linearly in T on top of a td3
        steps = agent.get("denoising_steps", algorithm_defaults("gdmtd3")["denoising_steps"])
        cost = _FLAT_COST["td3"] + (cost - _FLAT_COST["td3"]) * steps / 4
    k = env.get("num_uavs", 8)
    return cost * _SETTING_FACTOR[config["setting"]] * (k / 8) ** 0.05 * env.get("episode_length", 100) / 100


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
            if not raw.isdigit():
                raise ConfigError(f"--set {item}: an integer >= 0")
            plan = replace(plan, optimizer_episodes=int(raw))
        elif key.startswith("optimizer."):
            name = key.split(".", 1)[1]
            if name not in ("candidates", "restarts", "iterations", "lr", "sweeps"):
                raise ConfigError(f"--set {key}: optimizer.candidates|restarts|iterations|lr|sweeps")
            try:
                optimizer[name] = float(raw) if name == "lr" else int(raw)
            except ValueError:
                raise ConfigError(f"--set {item}: expected a number") from None
        elif key.startswith("experiment."):
            raise ConfigError(
                f"unknown key {key!r}; experiment.seeds, experiment.values, experiment.optimizer_episodes"
            )
        elif key in ("algo", "setting", "seed") or key == exp.axis:
            raise ConfigError(
                f"--set {key}=... would make every group of {exp.name} the same; "
                "use --set experiment.values=... or experiment.seeds=..."
            )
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
        raise ConfigError(
            f"unknown algorithm(s) {sorted(algos - set(ALGORITHMS))}; choose from {', '.join(ALGORITHMS)}"
        )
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
            mapping = {
                **base,
                "seed": seed,
                "episodes": plan.episodes,
                "eval_every": plan.eval_every,
                "eval_episodes": plan.eval_episodes,
                "agent": agent,
                "env": dict(base.get("env", {})),
            }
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


def prepare_experiment(
    name: str, preset: str = "quick", out: str | Path | None = None, jobs: int = 2, overrides: Sequence[str] = ()
) -> Prepared:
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
    # The optimiser's reference runs once per distinct scenario (K) after the training.
    estimate += sum(
        _optimizer_cost(k, s.config, plan)
        for k, s in {s.config.get("env", {}).get("num_uavs", 8): s for s in specs}.items()
    )
    return Prepared(exp, preset, plan, groups, specs, estimate)


def run_experiment(
    name: str,
    preset: str = "quick",
    out: str | Path | None = None,
    jobs: int = 2,
    backend: str = "local",
    overrides: Sequence[str] = (),
    ray_address: str | None = None,
    progress: bool = False,
    echo: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Train (or skip) the experiment's runs, then write its figures, CSVs and ``summary.md``.

    Returns the content of ``experiment.json`` in the output folder.  ``echo`` receives
    the preset notice and the wall-time estimate before training starts.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
    prepared = prepare_experiment(name, preset, out, jobs, overrides)
    exp, plan, groups, specs, estimate = (
        prepared.experiment,
        prepared.plan,
        prepared.groups,
        prepared.specs,
        prepared.estimate_s,
    )
    out = Path(out) if out is not None else DEFAULT_OUT / name
    echo(_preset_notice(exp, preset, plan, specs, jobs, estimate))

    start = time.perf_counter()
    results = {
        r.name: r for r in run_all(specs, backend=backend, jobs=jobs, ray_address=ray_address, progress=progress)
    }
    runs = {s.name: run_summary(s, results[s.name]) for s in specs}
    summaries = [group_summary(g, runs) for g in groups]
    out.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {
        "experiment": name,
        "title": exp.title,
        "preset": preset,
        "episodes": max(s.config["episodes"] for s in specs),  # after --set episodes=
        "seeds": list(plan.seeds),
        "values": list(plan.values),
        "overrides": list(overrides),
        "groups": summaries,
        "runs": [runs[s.name] for g in groups for s in g.specs],
        "estimated_wall_time_s": estimate,
        "figures": [],
    }
    if name == "deployments":
        report["policies"] = deployments_report(groups[0], runs, plan.optimizer_episodes, plan.optimizer, out, report)
    else:
        window = max(1, min(50, plan.episodes // 20))
        report["smoothing_window"] = window
        report["figures"] = [str(plot_curves(groups, runs, m, window, out)) for m in METRICS]
        add_optimizer_fractions(groups, summaries, runs, plan.optimizer_episodes, plan.optimizer, out)
        add_causal_fractions(groups, summaries, runs, out)
        report["optimizer_episodes"] = plan.optimizer_episodes
        finals = {g["label"]: g for g in summaries if g["secrecy_rate"] is not None}
        if finals:
            report["figures"].append(str(plot_comparison(finals, out / "final.png")))
        atomic_write_text(out / "results.csv", groups_csv(summaries))
    report["this_call_wall_time_s"] = time.perf_counter() - start
    atomic_write_text(out / "runs.csv", runs_csv(report["runs"]))
    atomic_write_text(out / "summary.md", summary_markdown(report))
    write_json(out / "experiment.json", report)
    return report


def _optimizer_cost(num_uavs: int, config: Mapping[str, Any], plan: Plan) -> float:
    iterations = plan.optimizer.get("iterations", 40)
    slots = config.get("env", {}).get("episode_length", 100) * plan.optimizer_episodes
    return slots * (_OPTIMIZER_SLOT_S * iterations / 40 * max(1.0, num_uavs / 8) ** 0.5)


def _preset_notice(
    exp: Experiment, preset: str, plan: Plan, specs: Sequence[RunSpec], jobs: int, estimate: float
) -> str:
    """What is about to run; for the quick preset, what it scaled down from the paper's."""
    paper = PAPER[exp.name]
    episodes = sorted({s.config["episodes"] for s in specs})
    seeds, paper_seeds = (plan.values, paper.values) if exp.axis == "seed" else (plan.seeds, paper.seeds)
    lines = [
        f"experiment {exp.name} ({exp.title}), preset {preset}: {len(specs)} runs, "
        f"{'/'.join(map(str, episodes))} episodes each, estimated ~{estimate / 60:.0f} min with {jobs} jobs "
        "(1 thread per run, 100-slot K=8 costs measured on a 2-core machine)"
    ]
    if preset == "quick":
        scaled = [
            f"episodes {plan.episodes} (paper {paper.episodes})",
            f"seeds {list(seeds)} (paper {list(paper_seeds)})",
            f"agent.learning_starts {plan.learning_starts} (paper: the default, 10000)",
            f"eval every {plan.eval_every} episodes",
        ]
        if exp.axis not in (None, "seed") and tuple(plan.values) != paper.values:
            scaled.append(f"values {list(plan.values)} (paper {list(paper.values)})")
        scaled.append(f"optimiser episodes {plan.optimizer_episodes} (paper {paper.optimizer_episodes})")
        lines.append(
            "quick preset, scaled down from the paper's Table III: "
            + "; ".join(scaled)
            + " (--set overrides apply on top)"
        )
    return "\n".join(lines)


# ---------------------------------------------------------------------------------- CLI
def cmd_experiment(args: argparse.Namespace) -> int:
    """Run :func:`run_experiment` (or, for ``pareto`` / ``robustness``, :func:`train.sweeps.run_sweep`)
    from parsed arguments; exit status 1 when a run failed."""
    from train.sweeps import SWEEPS, run_sweep, sweep_markdown

    if args.name in SWEEPS:
        if args.preset not in PRESETS:
            raise ConfigError(f"unknown preset {args.preset!r}; choose from {', '.join(PRESETS)}")
        if args.backend != "local":
            raise ConfigError(f"experiment {args.name} runs on the local backend only")
        out = Path(args.out) if args.out else DEFAULT_OUT / args.name
        report = run_sweep(
            args.name, args.preset, out, jobs=args.jobs, progress=not args.no_progress, overrides=args.overrides
        )
        print(sweep_markdown(report))
        print(
            f"results in {out}/: summary.md, results.csv, experiment.json, {Path(report['figure']).name}; "
            f"trained runs in {out / 'runs'}/"
        )
        return 0
    if args.ray_address is not None and args.backend != "ray":
        raise ConfigError("--ray-address needs --backend ray")
    report = run_experiment(
        args.name,
        preset=args.preset,
        out=args.out,
        jobs=args.jobs,
        backend=args.backend,
        overrides=args.overrides,
        ray_address=args.ray_address,
        progress=not args.no_progress,
    )
    out = Path(args.out) if args.out else DEFAULT_OUT / args.name
    print(summary_markdown(report))
    print(
        f"results in {out}/: summary.md, results.csv, runs.csv, experiment.json, "
        f"{', '.join(Path(p).name for p in report['figures'])}; run folders in {out / 'runs'}/"
    )
    return 1 if any(r["status"] == "failed" for r in report["runs"]) else 0


def add_experiment_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``experiment`` on a ``parser.add_subparsers()`` object; sets ``func=cmd_experiment``.

    NAME and --preset are checked by :func:`run_experiment` (a ConfigError), not by argparse.
    """
    p = subparsers.add_parser(
        "experiment", help="reproduce one of the paper's figures (Section VI)", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("name", metavar="NAME", help=", ".join((*EXPERIMENTS, "pareto", "robustness")))
    p.add_argument("--preset", default="quick", help="quick (scaled to ~30 min on 2 cores, default) or paper")
    p.add_argument("--out", default=None, help=f"output folder (default {DEFAULT_OUT}/NAME)")
    p.add_argument(
        "--jobs",
        type=int,
        default=2,
        help="runs at a time (local backend / local Ray; 1: in this process, one after the other)",
    )
    p.add_argument("--backend", choices=BACKENDS, default="local", help="local processes or Ray tasks")
    p.add_argument("--ray-address", default=None, help="existing Ray cluster (default: start a local Ray)")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override every run (episodes=3, env.num_uavs=2, agent.batch_size=8) or the "
        "experiment (experiment.seeds=[0], experiment.values=[2,3], optimizer.iterations=5)",
    )
    p.add_argument("--no-progress", action="store_true", help="no line per finished run")
    p.set_defaults(func=cmd_experiment)
    return p


__all__ = [
    "EXPERIMENTS",
    "PAPER",
    "PRESETS",
    "QUICK",
    "Plan",
    "add_experiment_parser",
    "build_groups",
    "cmd_experiment",
    "estimate_wall_time",
    "run_experiment",
    "split_overrides",
    "summary_markdown",
]
