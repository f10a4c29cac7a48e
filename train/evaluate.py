"""Evaluation episodes: the same seeded episodes for every policy, and their summary."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Callable

import numpy as np

from swarm_env.controllers.deployments import DEPLOYMENTS, DeploymentPolicy
from swarm_env import FlatSwarmEnv, SwarmConfig

# Evaluation episodes use their own seeds, disjoint from any training episode's
# (see train.loop.episode_seed), and the same ones for every policy compared.
EVAL_SEED_BASE = 3_000_000_000

METRICS = ("secrecy_rate", "energy_j", "reward", "collisions", "out_of_area", "penalty")


def run_episode(env, policy: Callable[[Any], np.ndarray], seed: int) -> dict[str, float]:
    """One episode on a :class:`FlatSwarmEnv` or a :class:`SwarmArrayEnv` (its team reward);
    returns per-step means of secrecy rate (bps/Hz) and energy (J), and per-episode
    sums of reward, collisions, out-of-area events and penalty."""
    obs, _ = env.reset(seed=seed)
    secrecy, energy, reward, collisions, out_of_area, penalty, steps = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0
    done = False
    while not done:
        obs, r, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
        secrecy += info["secrecy_rate"]
        energy += info["energy_j"]
        reward += info.get("team_reward", r)
        collisions += info["collisions"]
        out_of_area += info["out_of_area"]
        penalty += info["penalty"]
        steps += 1
    return {
        "secrecy_rate": secrecy / steps,
        "energy_j": energy / steps,
        "reward": reward,
        "collisions": collisions,
        "out_of_area": out_of_area,
        "penalty": penalty,
    }


def evaluate(env, policy: Callable[[Any], np.ndarray], episodes: int,
             seed_base: int = EVAL_SEED_BASE) -> list[dict[str, float]]:
    """``episodes`` evaluation episodes with seeds ``seed_base + i``."""
    return [run_episode(env, policy, seed_base + i) for i in range(episodes)]


def summarise(results: list[dict[str, float]]) -> dict[str, dict[str, float]]:
    """Mean and std over episodes of every metric."""
    return {
        m: {"mean": float(np.mean([r[m] for r in results])), "std": float(np.std([r[m] for r in results]))}
        for m in METRICS
    }


POLICY_LABELS = {
    "random": "random", "laa": "LAA", "paa": "PAA", "caa": "CAA",
    "endfire_binomial": "end-fire binomial line", "line_opt": "line + optimal weights",
    "grid_opt": "grid + optimal weights", "cube_opt": "cube + optimal weights",
}
"""Table names of the deployments: the paper's four, then :data:`swarm_env.controllers.strong.STRONG_DEPLOYMENTS`."""


def evaluate_controller(swarm: SwarmConfig, controller: Any, episodes: int,
                        seed_base: int = EVAL_SEED_BASE, action_mode: str = "velocity") -> list[dict[str, float]]:
    """A controller ``act(positions (K, 3), eve_position (3,)) -> (K, A)`` with ``reset()`` (its actions in
    ``action_mode``) on the evaluation episodes; it reads the env's joint state (the UAV positions and the
    eavesdropper's current position, what a policy observes), never ``next_eve_position()``."""
    env = FlatSwarmEnv(swarm.replace(action_mode=action_mode))

    def policy(_obs: np.ndarray) -> np.ndarray:
        positions, _weights, eve_now = env.joint_state()
        return controller.act(positions, eve_now).reshape(-1)

    results = []
    for i in range(episodes):
        controller.reset()
        results.append(run_episode(env, policy, seed_base + i))
    return results


def evaluate_deployment(name: str, swarm: SwarmConfig, episodes: int, seed: int = 0,
                        weight_iterations: int = 200, seed_base: int = EVAL_SEED_BASE) -> dict[str, dict]:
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


def evaluate_baselines(swarm: SwarmConfig, episodes: int, seed: int = 0, strong: bool = True,
                       weight_iterations: int = 200) -> dict[str, dict]:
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


def evaluate_optimizer(swarm: SwarmConfig, episodes: int, seed_base: int = EVAL_SEED_BASE, oracle: bool = True,
                       **optimizer_args: Any) -> list[dict[str, float]]:
    """The per-step optimiser (:class:`swarm_env.controllers.optimizer.PerStepOptimizer`, velocity mode) on the
    evaluation episodes.  It reads the env's joint state and the oracle ``next_eve_position()``:
    a reference ceiling, not a policy a UAV could run.  ``oracle=False`` plans against the
    eavesdropper's position at decision time instead (what a policy observes), to measure what
    the oracle is worth.  ``optimizer_args`` go to the optimiser."""
    from swarm_env.controllers.optimizer import PerStepOptimizer

    swarm = swarm.replace(action_mode="velocity")
    env = FlatSwarmEnv(swarm)
    optimizer = PerStepOptimizer(swarm, **optimizer_args)

    def policy(_obs: np.ndarray) -> np.ndarray:
        positions, _weights, eve_now = env.joint_state()
        return optimizer.act(positions, env.next_eve_position() if oracle else eve_now).reshape(-1)

    return evaluate(env, policy, episodes, seed_base)


def format_table(summaries: dict[str, dict[str, dict[str, float]]],
                 ceiling: float | Mapping[str, float] | None = None) -> str:
    """Markdown table: one row per policy, mean +- std of each metric; with ``ceiling`` (bps/Hz, the
    causal controller's mean secrecy rate on the same episodes, or one per policy name) a column of each
    policy's mean secrecy rate as a fraction of it."""
    header = "| policy | secrecy rate (bps/Hz/step) | energy (J/step) | reward (per episode) | collisions (per episode) |"
    rule = "|---|---|---|---|---|"
    if ceiling is not None:
        header, rule = header + " of causal ceiling |", rule + "---|"
    lines = [header, rule]
    for name, s in summaries.items():
        cells = [f"{s[m]['mean']:.3f} ± {s[m]['std']:.3f}" for m in ("secrecy_rate", "energy_j", "reward", "collisions")]
        if ceiling is not None:
            ref = ceiling.get(name) if isinstance(ceiling, Mapping) else ceiling
            cells.append(f"{s['secrecy_rate']['mean'] / ref:.1%}" if ref else "n/a")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


__all__ = ["EVAL_SEED_BASE", "METRICS", "POLICY_LABELS", "evaluate", "evaluate_baselines", "evaluate_controller",
           "evaluate_optimizer", "format_table", "run_episode", "summarise"]
