"""Evaluation episodes: the same seeded episodes for every policy, and their summary."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from swarm_env import FlatSwarmEnv, SwarmConfig
from swarm_env.controllers.deployments import DEPLOYMENTS, DeploymentPolicy

# The episode helpers live on the env's side (the controllers use them); re-exported here, the training layer's API.
from swarm_env.evaluation import (
    EVAL_SEED_BASE,
    METRICS,
    evaluate,
    evaluate_batched,
    evaluate_controller,
    run_episode,
    summarise,
)

POLICY_LABELS = {
    "random": "random",
    "laa": "LAA",
    "paa": "PAA",
    "caa": "CAA",
    "endfire_binomial": "end-fire binomial line",
    "line_opt": "line + optimal weights",
    "grid_opt": "grid + optimal weights",
    "cube_opt": "cube + optimal weights",
}
"""Table names of the deployments: the paper's four, then :data:`swarm_env.controllers.strong.STRONG_DEPLOYMENTS`."""


def evaluate_deployment(
    name: str,
    swarm: SwarmConfig,
    episodes: int,
    seed: int = 0,
    weight_iterations: int = 200,
    seed_base: int = EVAL_SEED_BASE,
) -> dict[str, dict]:
    """The summary of one deployment of :data:`POLICY_LABELS` on ``swarm``'s evaluation episodes: the paper's
    four (:data:`DEPLOYMENTS`) in position mode, the null-steering ones of :mod:`swarm_env.controllers.strong`
    in velocity mode (``weight_iterations`` Adam steps per slot for the per-slot optimal weights; a formation
    that does not fit the area raises ``ValueError``); episodes seeded ``seed_base + i``."""
    if name in DEPLOYMENTS:
        paper = swarm.replace(action_mode="position")
        low, high = paper.uav_bounds
        policy = DeploymentPolicy(name, paper.num_uavs, low, high, spacing=0.5, seed=seed)
        return summarise(evaluate(FlatSwarmEnv(paper), policy.act, episodes, seed_base))
    from swarm_env.controllers.strong import StrongDeployment

    velocity = swarm.replace(action_mode="velocity")
    controller = StrongDeployment(name, velocity, iterations=weight_iterations)
    return summarise(evaluate_controller(velocity, controller, episodes, seed_base))


def evaluate_baselines(
    swarm: SwarmConfig, episodes: int, seed: int = 0, strong: bool = True, weight_iterations: int = 200
) -> dict[str, dict]:
    """Every deployment on the same evaluation episodes (:func:`evaluate_deployment`): the paper's four
    and, with ``strong``, the null-steering ones; a formation that does not fit the area is left out.
    Keys as in :data:`POLICY_LABELS`."""
    from swarm_env.controllers.strong import STRONG_DEPLOYMENTS, StrongDeployment

    out = {name: evaluate_deployment(name, swarm, episodes, seed) for name in DEPLOYMENTS}
    for name in STRONG_DEPLOYMENTS if strong else ():
        try:
            StrongDeployment(name, swarm.replace(action_mode="velocity"))
        except ValueError:  # a formation that does not fit this area is left out
            continue
        out[name] = evaluate_deployment(name, swarm, episodes, seed, weight_iterations)
    return out


def evaluate_optimizer(
    swarm: SwarmConfig, episodes: int, seed_base: int = EVAL_SEED_BASE, oracle: bool = True, **optimizer_args: Any
) -> list[dict[str, float]]:
    """The per-step optimiser (:class:`swarm_env.controllers.optimizer.PerStepOptimizer`, velocity mode) on the
    evaluation episodes.  It reads the env's joint state and the oracle ``next_eve_position()``:
    a reference ceiling, not a policy a UAV could run.  ``oracle=False`` plans against the
    eavesdropper's position at decision time instead (what a policy observes), to measure what
    the oracle is worth.  ``optimizer_args`` go to the optimiser."""
    from swarm_env.controllers.optimizer import PerStepOptimizer

    swarm = swarm.replace(action_mode="velocity")
    return evaluate_controller(swarm, PerStepOptimizer(swarm, **optimizer_args), episodes, seed_base, oracle=oracle)


def format_table(
    summaries: dict[str, dict[str, dict[str, float]]], ceiling: float | Mapping[str, float] | None = None
) -> str:
    """Markdown table: one row per policy, mean +- std of each metric; with ``ceiling`` (bps/Hz, the
    causal controller's mean secrecy rate on the same episodes, or one per policy name) a column of each
    policy's mean secrecy rate as a fraction of it."""
    header = (
        "| policy | secrecy rate (bps/Hz/step) | energy (J/step) | reward (per episode) | collisions (per episode) |"
    )
    rule = "|---|---|---|---|---|"
    if ceiling is not None:
        header, rule = header + " of causal ceiling |", rule + "---|"
    lines = [header, rule]
    for name, s in summaries.items():
        cells = [
            f"{s[m]['mean']:.3f} ± {s[m]['std']:.3f}" for m in ("secrecy_rate", "energy_j", "reward", "collisions")
        ]
        if ceiling is not None:
            ref = ceiling.get(name) if isinstance(ceiling, Mapping) else ceiling
            cells.append(f"{s['secrecy_rate']['mean'] / ref:.1%}" if ref else "n/a")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


__all__ = [
    "EVAL_SEED_BASE",
    "METRICS",
    "POLICY_LABELS",
    "evaluate",
    "evaluate_batched",
    "evaluate_baselines",
    "evaluate_controller",
    "evaluate_optimizer",
    "format_table",
    "run_episode",
    "summarise",
]
