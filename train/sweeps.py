"""``swarmcb experiment pareto`` and ``swarmcb experiment robustness``: sweeps beyond the paper's one setting.

    swarmcb experiment pareto --preset quick [--out runs/experiments/pareto] [--jobs 2]
    swarmcb experiment robustness --preset quick [--out runs/experiments/robustness] [--jobs 2]

**pareto** - the paper's problem is multi-objective, solved at one weighting.  This sweeps the energy
weight omega_2 of eq. (20) (and the causal reference controller's cruise speed) and plots the secrecy
rate against the energy per slot for the causal controller, the deployments (the paper's LAA / PAA / CAA
and the strong ones of :mod:`swarm_env.controllers.strong`; their actions do not depend on omega_2, so
they are evaluated once) and the learned policy (the main job's recipe, trained once per omega_2).  It
reports the non-dominated front and the hypervolume it dominates (:func:`hypervolume`) against the
stated reference point (:data:`REFERENCE_ENERGY_FACTOR` x the hovering swarm's energy per slot, 0 bps/Hz).

**robustness** - secrecy rate against the position error (``SwarmConfig.position_error_std_m``), the
phase-synchronisation error (``phase_error_std_rad``), the propagation model and the number of
eavesdroppers, for LAA, the end-fire binomial line, the line with per-slot optimal weights (its weights null
every eavesdropper), the causal controller, the E-null controller
(:class:`swarm_env.controllers.multinull.MultiNullController`: a formation with a zero on every eavesdropper),
the same controller error-aware (it places the formation by the secrecy rate the condition's errors leave) and
the learned policy (the
recipe, trained once in the paper's model and run unchanged in every condition: it never sees the
imperfections; with E > 1 it observes the eavesdropper with the strongest channel,
:class:`swarm_env.flat.TargetEavesdropperView`, and the other controllers null her), and the learned policy of
each condition's world (:func:`world_specs`: the recipe trained under 1 cm and under 10 degrees, and on the
E-null teacher under spherical waves and for each E).

Both evaluate on the project's evaluation episodes (:data:`swarm_env.evaluation.EVAL_SEED_BASE` + i; the
robustness sweep from ``--set experiment.eval_seed_base=N``) and write
``OUT/results.csv``, ``OUT/summary.md``, ``OUT/experiment.json`` and a figure; the learned policies train
into ``OUT/runs/`` through :func:`train.runner.run_all`, so a second call reuses them.
"""

from __future__ import annotations

import csv
import io
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Sequence

from swarm_env import FlatSwarmEnv, SwarmConfig
from swarm_env.controllers.multinull import MultiNullController
from swarm_env.evaluation import EVAL_SEED_BASE, evaluate_controller
from swarm_env.links import secrecy_bound_in_area
from train.config import ConfigError
from train.evaluate import POLICY_LABELS, evaluate, evaluate_deployment, summarise
from train.logs import atomic_write_text, write_json
from train.runner import RunSpec, train_all

#: The sweeps ``swarmcb experiment`` runs beside the paper's experiments.
SWEEPS = ("pareto", "robustness")
REFERENCE_ENERGY_FACTOR = 1.5
"""The hypervolume's reference point: this many times the hovering swarm's energy per slot, 0 bps/Hz."""
UTILITY_WEIGHTS = 11
"""Expected utility's weights: ``(w, 1 - w)`` for w equally spaced in [0, 1] (MORL-Baselines' 2-objective set)."""


@dataclass(frozen=True)
class SweepPlan:
    """The budget of a sweep: evaluation episodes per point, the learned policy's training episodes and
    demonstration episodes, the swept values (m for position errors, degrees for phase errors), the Adam
    steps per slot of the deployments' per-slot optimal weights (as the main job's ``weight_iterations``) and
    the slots MORL-Baselines' CAPQL trains on in the Pareto sweep (0: not run; it needs the ``mo`` extra) and the
    episodes of the main job's mission learner (GDMTD3, centralised critic, a residual on a ctde clone of the
    recipe) per energy weight in the Pareto sweep (0: not run)."""

    eval_episodes: int
    train_episodes: int
    demonstrations: int
    energy_weights: tuple[float, ...] = ()
    cruise_speeds: tuple[float | None, ...] = ()
    position_errors_m: tuple[float, ...] = ()
    phase_errors_deg: tuple[float, ...] = ()
    eavesdroppers: tuple[int, ...] = ()
    weight_iterations: int = 200
    capql_steps: int = 0
    mission_episodes: int = 0
    eval_seed_base: int = EVAL_SEED_BASE
    """The robustness sweep's first evaluation episode's seed (episodes ``eval_seed_base + i``; the evaluation
    range by default, ``4_000_000_000`` the range the project keeps for checks on seeds it never uses)."""


QUICK_SWEEPS = {
    "pareto": SweepPlan(
        5,
        200,
        50,
        energy_weights=(0.25, 1.0, 4.0),
        cruise_speeds=(4.0, None, 16.0),
        capql_steps=5000,
        mission_episodes=40,
    ),
    "robustness": SweepPlan(
        5,
        300,
        100,
        position_errors_m=(0.0, 0.002, 0.005, 0.01, 0.02, 0.05),
        phase_errors_deg=(5.0, 10.0, 20.0, 30.0),
        eavesdroppers=(2, 3),
    ),
}
"""Sized to run in well under 30 minutes each on the 2-core machine (measured: see the README)."""
PAPER_SWEEPS = {
    "pareto": SweepPlan(
        20,
        1500,
        100,
        energy_weights=(0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0),
        cruise_speeds=(2.0, 4.0, 8.0, None, 14.0, 18.0),
        capql_steps=50_000,
        mission_episodes=40,
    ),
    "robustness": SweepPlan(
        20,
        1500,
        100,
        position_errors_m=(0.0, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05),
        phase_errors_deg=(2.0, 5.0, 10.0, 20.0, 30.0),
        eavesdroppers=(2, 3),
    ),
}


# ------------------------------------------------------------------------------ the front
def pareto_front(points: Sequence[tuple[float, float]]) -> list[tuple[float, float]]:
    """The non-dominated ``(energy J, secrecy bps/Hz)`` points (less energy and more secrecy are better),
    sorted by energy."""
    front: list[tuple[float, float]] = []
    for energy, secrecy in sorted(points, key=lambda p: (p[0], -p[1])):
        if not front or secrecy > front[-1][1]:
            front.append((energy, secrecy))
    return front


def hypervolume(points: Sequence[tuple[float, float]], reference: tuple[float, float]) -> float:
    """(J x bps/Hz): the area of the objective plane that ``points`` dominate and that dominates
    ``reference = (energy, secrecy)``, i.e. the union of the rectangles ``[e, e_ref] x [s_ref, s]``."""
    e_ref, s_ref = reference
    area, below = 0.0, s_ref
    for energy, secrecy in pareto_front([p for p in points if p[0] < e_ref and p[1] > s_ref]):
        area += (e_ref - energy) * (secrecy - below)
        below = secrecy
    return area


def expected_utility(points: Sequence[tuple[float, float]], energy_scale: float, n: int = UTILITY_WEIGHTS) -> float:
    """The expected utility of a front (Zintgraf et al. 2015): the mean over the weights ``(w, 1 - w)``, w equally
    spaced in [0, 1], of the best point's ``w * secrecy - (1 - w) * energy / energy_scale``; points
    ``(energy J, secrecy bps/Hz)``, ``energy_scale`` J (the hovering swarm's energy per slot, eq. (20)'s unit),
    so the utility is eq. (20)'s per-slot reward without the penalty at weights (w, 1 - w)."""
    if not points:
        raise ValueError("expected_utility: no points")
    if n < 2:
        raise ValueError(f"expected_utility: n must be >= 2, got {n}")
    weights = [i / (n - 1) for i in range(n)]
    return sum(max(w * s - (1 - w) * e / energy_scale for e, s in points) for w in weights) / n


# --------------------------------------------------------------------------- the policies
def _learned_spec(name: str, plan: SweepPlan, env: dict[str, Any], out: Path, cfg=None) -> RunSpec:
    """The run ``name`` in ``OUT/runs/``: ``cfg`` (default the recipe; the DAgger recipe needs no prior
    demonstrations) in its world changed by ``env``, evaluated four times while it trains."""
    from train.main_job import recipe_config

    cfg = recipe_config(plan.train_episodes) if cfg is None else cfg
    cfg = replace(cfg, env={**cfg.env, **env}, eval_every=max(1, plan.train_episodes // 4))
    return RunSpec(name, cfg.to_dict(), str(out / "runs" / name))


def _evaluate_learned(
    run_dir: str,
    changes: dict[str, Any] | None,
    episodes: int,
    seed_base: int = EVAL_SEED_BASE,
    strongest_only: bool = True,
) -> dict:
    """The trained run's deterministic policy: in its own evaluation env (``changes`` None: any setting, ctde runs
    observe per UAV), or, for a flat run, in its evaluation env with the SwarmConfig ``changes`` (a condition's
    error replaces the one it trained under).  ``strongest_only``: it observes only the eavesdropper with the
    strongest channel (:class:`swarm_env.flat.TargetEavesdropperView`, for a policy trained with one against E > 1;
    nothing changes at E = 1); False: it observes every eavesdropper, as it was trained to."""
    import torch

    from swarm_env.flat import TargetEavesdropperView
    from train.loop import evaluation_policy, load_run_config, load_trained

    torch.set_num_threads(1)
    cfg = load_run_config(run_dir)
    env, agent, _ = load_trained(run_dir, cfg)
    agent.seed_evaluation()
    if changes is not None:
        env = FlatSwarmEnv(cfg.evaluation_swarm_config().replace(**changes))
        env = TargetEavesdropperView(env) if strongest_only else env
    return summarise(evaluate(env, evaluation_policy(agent, cfg), episodes, seed_base))


def _evaluate_causal(swarm: SwarmConfig, episodes: int, seed_base: int | None = None, **controller_args: Any) -> dict:
    from swarm_env.evaluation import evaluate_causal

    return summarise(evaluate_causal(swarm, episodes, seed_base, **controller_args))


def _mean(summary: dict, metric: str) -> float:
    return summary[metric]["mean"]


# --------------------------------------------------------------------------------- pareto
def _clone_spec(plan: SweepPlan, out: Path) -> RunSpec | None:
    """The ctde clone of the recipe the mission's fine-tunes start from (DAgger reads no reward: one clone serves
    every weight); None where the plan runs no mission."""
    if plan.mission_episodes < 1:
        return None
    from train.main_job import clone_config

    clone = replace(clone_config(plan.train_episodes), eval_every=max(1, plan.train_episodes // 4))
    return RunSpec("ctde clone", clone.to_dict(), str(out / "runs" / "ctde_clone"))


def _mission_specs(plan: SweepPlan, clone: RunSpec | None, out: Path) -> list[RunSpec]:
    """The mission's fine-tune from the trained ``clone`` at each energy weight."""
    if clone is None:
        return []
    from train.finetune import mission_config

    specs = []
    for w in plan.energy_weights:
        cfg = mission_config(clone.run_dir, plan.mission_episodes)
        cfg = replace(cfg, env={**cfg.env, "energy_weight": w})
        specs.append(RunSpec(f"mission_w{w:g}", cfg.to_dict(), str(out / "runs" / f"mission_w{w:g}")))
    return specs


def run_pareto(plan: SweepPlan, out: Path, jobs: int, progress: bool, echo: Callable[[str], None]) -> dict:
    swarm = SwarmConfig()
    specs = [_learned_spec(f"recipe_w{w:g}", plan, {"energy_weight": w}, out) for w in plan.energy_weights]
    clone_spec = _clone_spec(plan, out)
    echo(
        f"pareto: training the recipe at energy weights {list(plan.energy_weights)} ({plan.train_episodes} "
        f"episodes each)"
        + (f", a ctde clone and the mission's fine-tune ({plan.mission_episodes} episodes each)" if clone_spec else "")
        + f", then evaluating {plan.eval_episodes} episodes per point"
    )
    train_all(specs + ([clone_spec] if clone_spec else []), jobs, progress)
    mission_specs = _mission_specs(plan, clone_spec, out)
    train_all(mission_specs, jobs, progress)
    from swarm_env.controllers.causal import min_power_speed

    rows = []
    for w, spec in zip(plan.energy_weights, specs):
        rows.append(
            dict(
                family="learned (recipe)",
                policy=f"recipe, w2 = {w:g}",
                energy_weight=w,
                cruise_speed=None,
                **_figures(_evaluate_learned(spec.run_dir, {}, plan.eval_episodes)),
            )
        )
    for w, spec in zip(plan.energy_weights, mission_specs):
        rows.append(
            dict(
                family="learned (GDMTD3, centralised critic)",
                policy=f"mission, w2 = {w:g}",
                energy_weight=w,
                cruise_speed=None,
                **_figures(_evaluate_learned(spec.run_dir, None, plan.eval_episodes)),
            )
        )
    for w in plan.energy_weights:
        for speed in plan.cruise_speeds:
            shown = min_power_speed(swarm) if speed is None else speed
            summary = _evaluate_causal(swarm.replace(energy_weight=w), plan.eval_episodes, cruise_speed=speed)
            rows.append(
                dict(
                    family="causal controller",
                    policy=f"causal, w2 = {w:g}, {shown:.1f} m/s",
                    energy_weight=w,
                    cruise_speed=shown,
                    **_figures(summary),
                )
            )
    for name in ("laa", "paa", "caa", "endfire_binomial", "line_opt", "cube_opt"):
        rows.append(
            dict(
                family="deployments",
                policy=POLICY_LABELS[name],
                energy_weight=None,
                cruise_speed=None,
                **_figures(
                    evaluate_deployment(name, swarm, plan.eval_episodes, weight_iterations=plan.weight_iterations)
                ),
            )
        )
    # The E-null controller's actions do not depend on omega_2 either: one point, beside the deployments.
    enull = summarise(evaluate_controller(swarm, MultiNullController(swarm), plan.eval_episodes))
    rows.append(
        dict(
            family="deployments",
            policy=_ROBUST_LABELS["multinull"],
            energy_weight=None,
            cruise_speed=None,
            **_figures(enull),
        )
    )
    rows += _capql_rows(plan, swarm, echo)
    reference = (REFERENCE_ENERGY_FACTOR * swarm.energy_scale, 0.0)
    points = {
        family: [(r["energy_j"], r["secrecy_rate"]) for r in rows if r["family"] == family]
        for family in dict.fromkeys(r["family"] for r in rows)
    }
    volumes = {family: hypervolume(p, reference) for family, p in points.items()}
    volumes["all"] = hypervolume([p for ps in points.values() for p in ps], reference)
    utilities = {family: expected_utility(p, swarm.energy_scale) for family, p in points.items()}
    utilities["all"] = expected_utility([p for ps in points.values() for p in ps], swarm.energy_scale)
    front = pareto_front([(r["energy_j"], r["secrecy_rate"]) for r in rows])
    for r in rows:
        r["on_front"] = (r["energy_j"], r["secrecy_rate"]) in front
    figure = _plot_pareto(rows, front, out / "pareto.png")
    lines = [
        f"Pareto front over {plan.eval_episodes} evaluation episodes per point (K = {swarm.num_uavs}); "
        f"hypervolume against the reference point ({reference[0]:.0f} J/slot, 0 bps/Hz) = "
        f"{REFERENCE_ENERGY_FACTOR} x the hovering swarm's energy per slot:",
        "",
    ]
    lines += [
        f"- {family}: {v:.1f} J·bps/Hz, expected utility {utilities[family]:.3f}" for family, v in volumes.items()
    ]
    return dict(
        rows=rows,
        hypervolume=volumes,
        expected_utility=utilities,
        reference_point=list(reference),
        front=front,
        figure=str(figure),
        text="\n".join(lines),
    )


def _capql_rows(plan: SweepPlan, swarm: SwarmConfig, echo: Callable[[str], None]) -> list[dict]:
    """MORL-Baselines' CAPQL (one policy conditioned on the weights) at 5 weight vectors over the three objectives."""
    from train.mo_learners import capql_available, capql_weights, evaluate_capql, train_capql

    if plan.capql_steps < 1:
        return []
    if not capql_available():
        echo("pareto: MORL-Baselines is not installed (pip install 'swarmcb[mo]'): no CAPQL points")
        return []
    echo(f"pareto: training MORL-Baselines' CAPQL for {plan.capql_steps} slots")
    agent = train_capql(swarm, plan.capql_steps)
    weights = capql_weights(5)
    return [
        dict(
            family="MORL-Baselines CAPQL",
            policy="CAPQL, w = (" + ", ".join(f"{x:.2f}" for x in w) + ")",
            energy_weight=None,
            cruise_speed=None,
            **_figures(summary),
        )
        for w, summary in zip(weights, evaluate_capql(agent, swarm, weights, plan.eval_episodes))
    ]


def _figures(summary: dict) -> dict[str, float]:
    return dict(
        secrecy_rate=_mean(summary, "secrecy_rate"),
        secrecy_std=summary["secrecy_rate"]["std"],
        energy_j=_mean(summary, "energy_j"),
        collisions=_mean(summary, "collisions"),
    )


def _plot_pareto(rows: list[dict], front: list[tuple[float, float]], path: Path) -> Path:
    from train.plots import figure

    fig = figure(7, 4.5)
    ax = fig.add_subplot()
    markers = {
        "causal controller": "o",
        "deployments": "s",
        "learned (recipe)": "^",
        "learned (GDMTD3, centralised critic)": "D",
        "MORL-Baselines CAPQL": "v",
    }
    for family, marker in markers.items():
        mine = [r for r in rows if r["family"] == family]
        ax.scatter([r["energy_j"] for r in mine], [r["secrecy_rate"] for r in mine], marker=marker, label=family)
    ax.plot(*zip(*front), "k--", lw=1, label="non-dominated front")
    for r in rows:
        if r["family"] == "deployments":
            ax.annotate(
                r["policy"], (r["energy_j"], r["secrecy_rate"]), fontsize=6, xytext=(3, 3), textcoords="offset points"
            )
    ax.set_xlabel("energy per slot (J)")
    ax.set_ylabel("secrecy rate (bps/Hz per slot)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


# ------------------------------------------------------------------------------ robustness
ROBUSTNESS_POLICIES = (
    "laa",
    "endfire_binomial",
    "line_opt",
    "causal",
    "multinull",
    "multinull_aware",
    "learned",
    "learned_in_world",
)
#: The world each condition's "learned in its world" policy trains in: one run per axis (the position errors at
#: 1 cm and the phase errors at 10 degrees with the error-aware E-null teacher, spherical waves and each E with
#: the E-null teacher; the colluding
#: eavesdroppers fly the policy of their E), the paper model's being the recipe itself.
WORLD_POSITION_ERROR_M, WORLD_PHASE_ERROR_DEG = 0.01, 10.0
#: The spherical world's teacher: the E-null one flying as the E-null controller does (under the ceiling,
#: assembling where every UAV reaches its place), whose end-fire line the env's exact phase snap keeps zeroed; on 5
#: validation episodes it flies 8.799 bps/Hz there against the end-fire demonstrator's 8.520.  Its clone assembles
#: in one slot as it does, close enough to meet (1.0 collisions per episode in the first slots on 10 validation
#: episodes), so that run flies behind the collision shield of the larger swarms (``SHIELD_CLEARANCE_M``): 0
#: collisions and 8.408 against 8.286 on 20 validation episodes.
SPHERICAL_TEACHER_FLIGHT = {"altitude": "ceiling", "assembly": "reachable"}


def robustness_conditions(plan: SweepPlan) -> list[tuple[str, str, dict[str, Any]]]:
    """``(axis, value label, SwarmConfig changes)`` of every condition, the ideal one first."""
    conditions = [("ideal", "paper model", {})]
    conditions += [
        ("position error", f"{1000 * s:g} mm", {"position_error_std_m": s}) for s in plan.position_errors_m if s > 0
    ]
    conditions += [
        ("phase error", f"{d:g} deg", {"phase_error_std_rad": math.radians(d)}) for d in plan.phase_errors_deg if d > 0
    ]
    conditions.append(("propagation", "spherical", {"propagation": "spherical"}))
    conditions += [("eavesdroppers", f"E = {e}", {"num_eavesdroppers": e}) for e in plan.eavesdroppers if e > 1]
    if any(e > 1 for e in plan.eavesdroppers):  # the largest E again, the eavesdroppers combining their signals
        e = max(plan.eavesdroppers)
        conditions.append(
            ("eavesdroppers", f"E = {e} colluding", {"num_eavesdroppers": e, "eavesdropper_combining": "colluding"})
        )
    return conditions


def world_specs(plan: SweepPlan, out: Path) -> dict[str, RunSpec]:
    """The runs of the "learned in its world" column, by world (:data:`WORLD_POSITION_ERROR_M`): under each
    imperfection the plan sweeps the recipe on the error-aware E-null teacher
    (:func:`train.main_job.error_aware_recipe_config`: the end-fire recipe trained there is the recipe bit for bit,
    its teacher planning for exact positions), and the recipe on the E-null teacher
    (:func:`train.main_job.enull_recipe_config`) under spherical waves (flying :data:`SPHERICAL_TEACHER_FLIGHT`) and,
    in the factored formation mode (``factored=True``: the product-array phase channels, behind the collision
    shield), for each E > 1."""
    from train.main_job import SHIELD_CLEARANCE_M, enull_recipe_config, error_aware_recipe_config

    specs = {}
    for axis, name, errors, sweeps in (
        (
            "position error",
            "enull_position_error",
            {"position_error_std_m": WORLD_POSITION_ERROR_M},
            plan.position_errors_m,
        ),
        (
            "phase error",
            "enull_phase_error",
            {"phase_error_std_rad": math.radians(WORLD_PHASE_ERROR_DEG)},
            plan.phase_errors_deg,
        ),
    ):
        if any(v > 0 for v in sweeps):
            specs[axis] = _learned_spec(name, plan, {}, out, error_aware_recipe_config(plan.train_episodes, errors))
    teacher = enull_recipe_config(1, plan.train_episodes)
    teacher = replace(
        teacher, demonstrator={**teacher.demonstrator, **SPHERICAL_TEACHER_FLIGHT}, shield=SHIELD_CLEARANCE_M
    )
    specs["propagation"] = _learned_spec("enull_spherical", plan, {"propagation": "spherical"}, out, teacher)
    for e in sorted({e for e in plan.eavesdroppers if e > 1}):
        factored = enull_recipe_config(e, plan.train_episodes, factored=True)
        specs[f"E = {e}"] = _learned_spec(f"enull_factored_e{e}", plan, {}, out, factored)
    return specs


def _world_run(specs: dict[str, RunSpec], axis: str, changes: dict[str, Any], recipe: RunSpec) -> RunSpec:
    """The run trained in this condition's world: its axis's, its E's for the eavesdroppers, the recipe's in the
    paper model."""
    if axis == "eavesdroppers":
        return specs[f"E = {changes['num_eavesdroppers']}"]
    return specs.get(axis, recipe)


def run_robustness(plan: SweepPlan, out: Path, jobs: int, progress: bool, echo: Callable[[str], None]) -> dict:
    swarm = SwarmConfig()
    spec = _learned_spec("recipe", plan, {}, out)
    worlds = world_specs(plan, out)
    echo(
        f"robustness: training the recipe and {len(worlds)} recipes in their worlds ({plan.train_episodes} episodes "
        f"each), then {len(robustness_conditions(plan))} conditions x {len(ROBUSTNESS_POLICIES)} policies x "
        f"{plan.eval_episodes} episodes"
    )
    train_all([spec, *worlds.values()], jobs, progress)
    rows, bounds = [], {}
    n, base = plan.eval_episodes, plan.eval_seed_base
    for axis, label, changes in robustness_conditions(plan):
        cfg = swarm.replace(**changes)
        bounds[label] = secrecy_bound_in_area(cfg)  # what the physics allows under this condition, any policy
        for policy in ROBUSTNESS_POLICIES:
            if policy == "causal":
                summary = _evaluate_causal(cfg, n, base)
            elif policy in ("multinull", "multinull_aware"):
                controller = MultiNullController(cfg, error_aware=policy == "multinull_aware")
                summary = summarise(evaluate_controller(cfg, controller, n, base))
            elif policy == "learned":
                summary = _evaluate_learned(spec.run_dir, changes, n, base)
            elif policy == "learned_in_world":
                run = _world_run(worlds, axis, changes, spec).run_dir
                summary = _evaluate_learned(run, changes, n, base, strongest_only=False)
            else:
                summary = evaluate_deployment(policy, cfg, n, weight_iterations=plan.weight_iterations, seed_base=base)
            rows.append(dict(axis=axis, condition=label, policy=_ROBUST_LABELS[policy], **_figures(summary)))
    ideal = {r["policy"]: r["secrecy_rate"] for r in rows if r["axis"] == "ideal"}
    for r in rows:
        r["of_ideal"] = r["secrecy_rate"] / ideal[r["policy"]] if ideal[r["policy"]] > 0 else float("nan")
        r["bound"] = bounds[r["condition"]]
        r["of_bound"] = r["secrecy_rate"] / r["bound"]
    figure = _plot_robustness(rows, out / "robustness.png")
    return dict(
        rows=rows,
        figure=str(figure),
        text=f"secrecy rate over {plan.eval_episodes} evaluation episodes (seeds {base} + i) per "
        f"cell (K = {swarm.num_uavs}); each cell's fraction of the policy's own paper-model figure, then of the "
        f"condition's bound (swarm_env.links.secrecy_bound_in_area: the expected-secrecy bound under the "
        f"condition's errors at the best place of the area; it does not depend on E or the propagation model)",
    )


_ROBUST_LABELS = {
    "laa": "LAA",
    "endfire_binomial": "end-fire binomial line",
    "line_opt": "line + optimal weights (nulls every eavesdropper)",
    "causal": "causal controller",
    "multinull": "E-null controller (a zero on every eavesdropper)",
    "multinull_aware": "E-null controller, error-aware (places itself by the expected secrecy)",
    "learned": "learned (recipe)",
    "learned_in_world": "learned in its world (E-null teachers: error-aware under 1 cm and 10 deg, spherical, per E)",
}


def _plot_robustness(rows: list[dict], path: Path) -> Path:
    from train.plots import figure

    axes_order = ["position error", "phase error", "propagation", "eavesdroppers"]
    fig = figure(12, 3.4)
    axes = fig.subplots(1, 4)
    for ax, axis in zip(axes, axes_order):
        for policy in _ROBUST_LABELS.values():
            mine = [r for r in rows if r["policy"] == policy and r["axis"] in ("ideal", axis)]
            ax.plot([r["condition"] for r in mine], [r["secrecy_rate"] for r in mine], "o-", label=policy, ms=3)
        ax.set_title(axis, fontsize=9)
        ax.tick_params(axis="x", labelsize=6, rotation=30)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("secrecy rate (bps/Hz per slot)")
    axes[0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


# ---------------------------------------------------------------------------------- entry
def run_sweep(
    name: str,
    preset: str,
    out: Path,
    jobs: int = 2,
    progress: bool = False,
    overrides: Sequence[str] = (),
    echo: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run the sweep ``name`` (:data:`SWEEPS`) with ``preset``; writes ``OUT/results.csv``, ``summary.md``,
    ``experiment.json`` and the figure; returns the report."""
    if name not in SWEEPS:
        raise ConfigError(f"unknown sweep {name!r}; choose from {', '.join(SWEEPS)}")
    plan = (QUICK_SWEEPS if preset == "quick" else PAPER_SWEEPS)[name]
    plan = _apply(plan, overrides)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    report = (run_pareto if name == "pareto" else run_robustness)(plan, out, jobs, progress, echo)
    report.update(
        experiment=name,
        preset=preset,
        plan=vars(plan),
        overrides=list(overrides),
        this_call_wall_time_s=time.perf_counter() - start,
        figures=[report["figure"]],
    )
    atomic_write_text(out / "results.csv", _csv(report["rows"]))
    atomic_write_text(out / "summary.md", sweep_markdown(report))
    write_json(out / "experiment.json", report)
    return report


def _apply(plan: SweepPlan, overrides: Sequence[str]) -> SweepPlan:
    """``--set experiment.KEY=VALUE`` for the plan's fields (``eval_episodes=2``, ``energy_weights=[1,4]``)."""
    import json

    changes: dict[str, Any] = {}
    for item in overrides:
        key, sep, raw = item.partition("=")
        field = key.removeprefix("experiment.")
        if not sep or field not in vars(plan):
            raise ConfigError(f"{item!r}: this sweep takes experiment.KEY=VALUE with KEY one of {sorted(vars(plan))}")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            raise ConfigError(f"{item!r}: the value must be JSON (a number or a list such as [1, 4])") from None
        current = getattr(plan, field)
        if isinstance(current, tuple):
            if not isinstance(value, list):
                raise ConfigError(f"{item!r}: experiment.{field} takes a list, got {raw}")
            value = tuple(value)
        elif isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ConfigError(f"{item!r}: experiment.{field} takes an integer >= 1, got {raw}")
        changes[field] = value
    return replace(plan, **changes)


def _csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def sweep_markdown(report: dict) -> str:
    """The sweep's table as markdown (the summary.md body)."""
    rows = report["rows"]
    lines = [f"# {report['experiment']} ({report['preset']} preset)", "", report["text"], ""]
    if report["experiment"] == "pareto":
        lines += [
            "| family | points | secrecy rate (bps/Hz) | energy (J/slot) | hypervolume (J·bps/Hz) | expected utility |"
        ]
        lines += ["|---|---|---|---|---|---|"]
        for family in report["hypervolume"]:
            mine = rows if family == "all" else [r for r in rows if r["family"] == family]
            sec, en = [r["secrecy_rate"] for r in mine], [r["energy_j"] for r in mine]
            lines.append(
                f"| {family} | {len(mine)} | {min(sec):.3f}-{max(sec):.3f} | {min(en):.0f}-{max(en):.0f} | "
                f"{report['hypervolume'][family]:.1f} | {report['expected_utility'][family]:.3f} |"
            )
        lines += [
            "",
            "| family | policy | energy (J/slot) | secrecy rate (bps/Hz) | on the front |",
            "|---|---|---|---|---|",
        ]
        lines += [
            f"| {r['family']} | {r['policy']} | {r['energy_j']:.1f} | {r['secrecy_rate']:.3f} ± "
            f"{r['secrecy_std']:.3f} | {'yes' if r['on_front'] else ''} |"
            for r in rows
        ]
    else:
        policies = list(dict.fromkeys(r["policy"] for r in rows))
        lines += ["| condition | bound | " + " | ".join(policies) + " |", "|---|---|" + "---|" * len(policies)]
        for condition in dict.fromkeys(r["condition"] for r in rows):
            cells = {r["policy"]: r for r in rows if r["condition"] == condition}
            bound = next(iter(cells.values()))["bound"]
            lines.append(
                f"| {condition} | {bound:.3f} | "
                + " | ".join(
                    f"{cells[p]['secrecy_rate']:.3f} ({100 * cells[p]['of_ideal']:.0f} % of ideal, "
                    f"{100 * cells[p]['of_bound']:.0f} % of bound)"
                    for p in policies
                )
                + " |"
            )
    lines += ["", f"This call took {report['this_call_wall_time_s']:.0f} s."]
    return "\n".join(lines) + "\n"


__all__ = [
    "PAPER_SWEEPS",
    "QUICK_SWEEPS",
    "REFERENCE_ENERGY_FACTOR",
    "SWEEPS",
    "SweepPlan",
    "expected_utility",
    "hypervolume",
    "pareto_front",
    "robustness_conditions",
    "run_sweep",
    "sweep_markdown",
]
