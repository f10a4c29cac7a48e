"""The paper's two objectives (and the penalty) as a vector reward, for the multi-objective standards
(MO-Gymnasium's ``reward_space``, MOMAland's ``reward_spaces``).

The vector, in :data:`OBJECTIVES` order, per slot:

0. ``secrecy_rate``: R_SE, bps/Hz (maximised);
1. ``neg_energy``: ``-sum_k E_k / E_scale``, the swarm's flight energy in units of the whole swarm hovering
   for one slot (``SwarmConfig.energy_scale``; -1 when every UAV hovers), negated so that every objective is
   maximised;
2. ``neg_penalty``: ``-sum_k r_P,k``, the collision, out-of-area and speed penalties (their own weights from
   :class:`SwarmConfig` already inside).

No weight of eq. (20) is inside the vector: the weights ``(secrecy_weight, energy_weight, 1)``
(:func:`linear_weights`) turn it back into the team reward, ``w . objectives = r`` of eq. (20)
(:func:`swarm_env.slot.team_reward`).  The difference reward carries over per objective: UAV k's vector is
``(R_SE - R_SE^{-k}, -E_k / E_scale, -r_P,k)`` (its counterfactual secrecy gain and its own terms), whose
scalarisation by the same weights is the scalar difference reward.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from swarm_env.config import SwarmConfig
from swarm_env.slot import StepOutcome, sum_over_uavs
from swarm_env.wrappers import REWARD_MODES

OBJECTIVES = ("secrecy_rate", "neg_energy", "neg_penalty")
"""The vector reward's entries, in order (module docstring)."""
REWARD_DIM = len(OBJECTIVES)


def linear_weights(config: SwarmConfig) -> np.ndarray:
    """``(3,)`` the weights that scalarise the vector into eq. (20): ``(secrecy_weight, energy_weight, 1)``."""
    return np.array([config.secrecy_weight, config.energy_weight, 1.0])


def team_objectives(outcome: StepOutcome, config: SwarmConfig) -> np.ndarray:
    """``(B, 3)`` float64: the swarm's vector reward of one slot for each of the B envs of ``outcome``."""
    energy = sum_over_uavs(outcome.uav_energy / config.energy_scale)
    penalty = sum_over_uavs(outcome.penalty)
    return np.stack([outcome.metrics.secrecy_rate, -energy, -penalty], axis=-1)


def difference_objectives(outcome: StepOutcome, config: SwarmConfig) -> np.ndarray:
    """``(B, K, 3)`` float64: each UAV's difference vector (module docstring).  ``outcome`` must come from a
    simulator built with ``difference_rewards=True`` (it carries the counterfactual secrecy gains)."""
    if outcome.secrecy_gain is None:
        raise ValueError(
            "difference_objectives: the outcome has no counterfactual secrecy gains; build the simulator with "
            "difference_rewards=True (UavSwarmParallelEnv.enable_difference_rewards())"
        )
    return np.stack([outcome.secrecy_gain, -outcome.uav_energy / config.energy_scale, -outcome.penalty], axis=-1)


def reward_bounds(mode: str = "shared") -> tuple[np.ndarray, np.ndarray]:
    """``(low (3,), high (3,))`` of one slot's vector: the swarm's (``mode="shared"``: secrecy >= 0, energy and
    penalty <= 0, none bounded in magnitude: the penalty grows with the excess speed) or a UAV's difference
    vector (``"difference"``: its secrecy gain may be negative)."""
    if mode not in REWARD_MODES:
        raise ValueError(f"reward_bounds: mode must be 'shared' or 'difference', got {mode!r}")
    low_secrecy = 0.0 if mode == "shared" else -np.inf
    return np.array([low_secrecy, -np.inf, -np.inf]), np.array([np.inf, 0.0, 0.0])


def reward_space(mode: str = "shared") -> spaces.Box:
    """``Box((3,), float32)`` of :func:`reward_bounds`: the ``reward_space`` every MO env declares."""
    low, high = reward_bounds(mode)
    return spaces.Box(low.astype(np.float32), high.astype(np.float32), (REWARD_DIM,), np.float32)


__all__ = [
    "OBJECTIVES",
    "REWARD_DIM",
    "difference_objectives",
    "linear_weights",
    "reward_bounds",
    "reward_space",
    "team_objectives",
]
