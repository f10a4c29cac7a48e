"""Multi-objective learners from MORL-Baselines on ``SwarmCB-MO-Flat-v0`` (the ``mo`` extra), for the Pareto sweep.

:func:`train_capql` trains MORL-Baselines' CAPQL (SAC conditioned on the weight vector; Lu et al. 2023),
unmodified, and :func:`evaluate_capql` flies its deterministic policy at given weight vectors on seeded episodes,
one summary (:func:`swarm_env.evaluation.summarise`) per weight.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from swarm_env import SwarmConfig
from swarm_env.evaluation import EVAL_SEED_BASE, evaluate, summarise
from swarm_env.mo import MOFlatSwarmEnv

#: CAPQL samples batches of 128 from its first update: its warm-up must hold at least that many slots.
CAPQL_BATCH = 128


def capql_available() -> bool:
    """Whether MORL-Baselines is installed (``pip install 'swarmcb[mo]'``)."""
    import importlib.util

    return importlib.util.find_spec("morl_baselines") is not None


def train_capql(swarm: SwarmConfig, steps: int, seed: int = 0, learning_starts: int = 1000) -> Any:
    """CAPQL trained for ``steps`` slots on the vector-reward env of ``swarm``; returns the agent."""
    import torch
    from morl_baselines.common.evaluation import seed_everything
    from morl_baselines.multi_policy.capql.capql import CAPQL

    if learning_starts < CAPQL_BATCH:
        raise ValueError(
            f"train_capql: learning_starts must be >= {CAPQL_BATCH} (CAPQL's batch), got {learning_starts}"
        )
    if steps < 1:
        raise ValueError(f"train_capql: steps must be >= 1, got {steps}")
    torch.set_num_threads(1)
    # CAPQL's seed reaches only its numpy generator: its networks (torch), its replay sampling (random) and the
    # warm-up's action_space.sample() draw from the process's generators, and its resets carry no seed.
    # MORL-Baselines' own seed_everything, the action space's seed and one seeded reset (the env's later unseeded
    # resets follow from it) make a run repeat.
    seed_everything(seed)
    env = MOFlatSwarmEnv(swarm)
    env.action_space.seed(seed)
    env.reset(seed=seed)
    agent = CAPQL(env, learning_starts=learning_starts, log=False, seed=seed, device="cpu")
    agent.train(total_timesteps=steps, eval_env=MOFlatSwarmEnv(swarm), ref_point=np.zeros(3))
    return agent


def capql_weights(n: int) -> list[np.ndarray]:
    """``n >= 3`` equally spaced weight vectors over the three objectives (MORL-Baselines' own; with n < 3 its
    pymoo 0.6.2 call fails)."""
    from morl_baselines.common.weights import equally_spaced_weights

    if n < 3:
        raise ValueError(f"capql_weights: n must be >= 3 (one per objective), got {n}")
    return list(equally_spaced_weights(3, n=n))


def evaluate_capql(
    agent: Any, swarm: SwarmConfig, weights: Sequence[np.ndarray], episodes: int, seed_base: int = EVAL_SEED_BASE
) -> list[dict[str, dict[str, float]]]:
    """The deterministic policy at each weight vector on ``episodes`` episodes seeded ``seed_base + i``."""
    env = MOFlatSwarmEnv(swarm)
    return [summarise(evaluate(env, lambda o, w=w: agent.eval(o, w), episodes, seed_base)) for w in weights]


__all__ = ["capql_available", "capql_weights", "evaluate_capql", "train_capql"]
