"""Evaluation episodes, on the env's side: the same seeded episodes for every policy, and their summary.

Pure orchestration of the public env API (reset, step, infos, ``joint_state``), so the controllers in
:mod:`swarm_env.controllers` evaluate themselves without the training layer; :mod:`train.evaluate` builds
the deployments' and learners' evaluations on it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Callable

import numpy as np

from swarm_env import physics
from swarm_env.config import SwarmConfig
from swarm_env.controllers.causal import CausalController
from swarm_env.flat import FlatSwarmEnv

#: Evaluation episodes use their own seeds, disjoint from any training episode's
#: (see train.loop.episode_seed), and the same ones for every policy compared.
EVAL_SEED_BASE = 3_000_000_000
#: Validation episodes: neither training nor evaluation seeds, for choosing settings and levers in the studies
#: (so no choice is ever tuned on the evaluation episodes).
VALIDATION_SEED_BASE = 2_500_000_000

#: The per-episode figures every evaluation reports (:func:`run_episode`).
METRICS = ("secrecy_rate", "energy_j", "reward", "collisions", "out_of_area", "penalty")
#: Slots counted as the formation forming (:func:`run_episode`'s ``forming_collisions``): a swarm reset at random
#: stands in its formation within 2-3 slots at the speed bounds (20 m/s over a 40 m area).
FORMING_SLOTS = 5


def run_episode(env, policy: Callable[[Any], np.ndarray], seed: int) -> dict[str, float]:
    """One episode on a :class:`FlatSwarmEnv` or a :class:`SwarmArrayEnv` (its team reward);
    returns per-step means of secrecy rate (bps/Hz) and energy (J), and per-episode
    sums of reward, collisions, out-of-area events and penalty, and ``forming_collisions``: the collisions of the
    first :data:`FORMING_SLOTS` slots."""
    obs, _ = env.reset(seed=seed)
    secrecy, energy, reward, collisions, out_of_area, penalty, steps = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0
    forming = 0.0
    done = False
    while not done:
        obs, r, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
        secrecy += info["secrecy_rate"]
        energy += info["energy_j"]
        reward += info.get("team_reward", r)
        collisions += info["collisions"]
        forming += info["collisions"] if steps < FORMING_SLOTS else 0.0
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
        "forming_collisions": forming,
    }


def evaluate(
    env, policy: Callable[[Any], np.ndarray], episodes: int, seed_base: int = EVAL_SEED_BASE
) -> list[dict[str, float]]:
    """``episodes`` evaluation episodes with seeds ``seed_base + i``."""
    return [run_episode(env, policy, seed_base + i) for i in range(episodes)]


def evaluate_batched(
    env, policy: Callable[[Any], np.ndarray], seed_base: int = EVAL_SEED_BASE
) -> list[dict[str, float]]:
    """``env.num_envs`` evaluation episodes at once, seeds ``seed_base + i``, on a
    :class:`swarm_env.vector.SwarmVectorEnv` or :class:`swarm_env.vector.SwarmArrayVectorEnv`: the per-episode
    dicts of :func:`run_episode`.  ``policy`` maps the batch of observations to the batch of actions; one whose
    rows depend on their own observation alone gets :func:`evaluate`'s figures (the vector envs equal that many
    single envs step for step).  For a policy whose cost is per call rather than per row (decision-time
    planning on the reward model), B episodes cost about what one does."""
    b = env.num_envs
    obs, _ = env.reset(seed=[seed_base + i for i in range(b)])
    sums = {k: np.zeros(b) for k in (*METRICS, "forming_collisions")}
    steps = 0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        for key in ("secrecy_rate", "energy_j", "collisions", "out_of_area", "penalty"):
            sums[key] += info[key]
        sums["reward"] += info.get("team_reward", reward)
        if steps < FORMING_SLOTS:
            sums["forming_collisions"] += info["collisions"]
        steps += 1
        ended = np.logical_or(terminated, truncated)
        if ended.all():
            break
        if ended.any():
            raise ValueError(
                f"evaluate_batched: envs {np.flatnonzero(ended).tolist()} ended at slot {steps}, the "
                "others did not; batched episodes must all last config.episode_length slots"
            )
    sums["secrecy_rate"] /= steps
    sums["energy_j"] /= steps
    return [{k: float(v[i]) for k, v in sums.items()} for i in range(b)]


def summarise(results: list[dict[str, float]]) -> dict[str, dict[str, float]]:
    """Mean and std over episodes of every metric."""
    return {
        m: {"mean": float(np.mean([r[m] for r in results])), "std": float(np.std([r[m] for r in results]))}
        for m in METRICS
    }


def evaluate_controller(
    swarm: SwarmConfig,
    controller: Any,
    episodes: int,
    seed_base: int = EVAL_SEED_BASE,
    action_mode: str = "velocity",
    oracle: bool = False,
) -> list[dict[str, float]]:
    """A controller ``act(positions (K, 3), eve_position (3,)) -> (K, A)`` (its actions in ``action_mode``;
    its ``reset()``, where it has one, before each episode) on the evaluation episodes.  It reads the env's
    joint state: the UAV positions and the eavesdropper's current position (what a policy observes) or, with
    ``oracle=True``, where she will be when the slot is paid (``next_eve_position()``, the oracle ceiling's)."""
    env = FlatSwarmEnv(swarm.replace(action_mode=action_mode))

    def policy(_obs: np.ndarray) -> np.ndarray:
        positions, _weights, eve_now = env.joint_state()
        return controller.act(positions, env.next_eve_position() if oracle else eve_now).reshape(-1)

    results = []
    for i in range(episodes):
        if hasattr(controller, "reset"):
            controller.reset()
        results.append(run_episode(env, policy, seed_base + i))
    return results


class _ResettingEnv:
    """A :class:`FlatSwarmEnv` whose ``reset`` also resets the controller, and which records the analytic
    bound at the positions flown every slot (for :func:`evaluate_causal`)."""

    def __init__(self, env, controller: CausalController) -> None:
        self.env, self.controller = env, controller
        self.bounds: list[float] = []

    def reset(self, **kwargs):
        self.controller.reset()
        self.bounds = []
        return self.env.reset(**kwargs)

    def step(self, action):
        out = self.env.step(action)
        positions, weights, _ = self.env.joint_state()
        self.bounds.append(float(physics.secrecy_rate_upper_bound(positions, weights, self.env.config)))
        return out


def evaluate_causal(
    swarm: SwarmConfig, episodes: int, seed_base: int | None = None, **controller_args: Any
) -> list[dict[str, float]]:
    """The causal controller on ``episodes`` seeded episodes (seeds ``seed_base + i``, default
    :data:`EVAL_SEED_BASE`), velocity mode, mirroring
    :func:`train.evaluate.evaluate_optimizer`: per episode the dict of :func:`run_episode`
    plus ``bound`` (the mean analytic bound at the positions flown, bps/Hz), ``fallback_share`` and
    ``gather_share`` (fractions of slots) and ``path_conflicts`` (slots).  The policy reads the env's
    joint state (UAV positions and the eavesdropper's current position), never ``next_eve_position()``;
    ``controller_args`` go to :class:`CausalController`."""
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 0:
        raise ValueError(f"episodes must be an integer >= 0, got {episodes!r}")
    seed_base = EVAL_SEED_BASE if seed_base is None else seed_base
    swarm = swarm.replace(action_mode="velocity")
    env = FlatSwarmEnv(swarm)
    controller = CausalController(swarm, **controller_args)
    wrapped = _ResettingEnv(env, controller)

    def policy(_obs: np.ndarray) -> np.ndarray:
        positions, _weights, eve_now = env.joint_state()
        return controller.act(positions, eve_now).reshape(-1)

    results = []
    for i in range(episodes):
        row = run_episode(wrapped, policy, seed_base + i)
        slots = max(controller.stats["slots"], 1)
        row.update(
            bound=float(np.mean(wrapped.bounds)),
            fallback_share=controller.stats["fallback"] / slots,
            gather_share=controller.stats["gather"] / slots,
            path_conflicts=float(controller.stats["path_conflicts"]),
        )
        results.append(row)
    return results


def baseline_secrecy(config: SwarmConfig, seeds: Sequence[int], seed: int = 0) -> dict[str, float]:
    """bps/Hz: the mean per-slot secrecy rate of the two policies every learned figure should be read against,
    on the episodes ``seeds`` of ``config`` (every env is a view of one core, so these are the same episodes in
    the flat, parallel, AEC and vector envs): ``"zero"``, all-zero actions (velocity mode: the swarm hovers
    where it starts, every weight 0.5), and ``"random"``, uniformly random actions (seeded by ``seed``)."""
    env = FlatSwarmEnv(config)
    rng = np.random.default_rng(seed)
    shape = env.action_space.shape
    zero = [run_episode(env, lambda _o: np.zeros(shape, np.float32), s)["secrecy_rate"] for s in seeds]
    rand = [run_episode(env, lambda _o: rng.uniform(-1, 1, shape).astype(np.float32), s)["secrecy_rate"] for s in seeds]
    return {"zero": float(np.mean(zero)), "random": float(np.mean(rand))}


__all__ = [
    "EVAL_SEED_BASE",
    "FORMING_SLOTS",
    "METRICS",
    "baseline_secrecy",
    "evaluate",
    "evaluate_batched",
    "evaluate_causal",
    "evaluate_controller",
    "run_episode",
    "summarise",
]
