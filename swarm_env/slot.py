"""One slot of the swarm, pure and batched: the move, the link figures, energy, penalties and rewards.

:func:`slot_outcome` is the transition every env (through :class:`swarm_env.simulator.SwarmSimulator`)
and every reference controller's candidate scoring uses, so they pay the same reward; it holds no state
and draws no noise (the caller passes the eavesdroppers' positions and the slot's imperfections).
Shapes: leading batch dimensions ``(...)``, K UAVs: positions ``(..., K, 3)`` m, actions ``(..., K, 4)``
in [-1, 1].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm_env import physics
from swarm_env.config import SwarmConfig

COLLISION_SLACK_M = 1e-4


def slot_metrics(positions: np.ndarray, weights: np.ndarray, eve_position: np.ndarray, config: SwarmConfig,
                 distances: np.ndarray | None = None, position_error: np.ndarray | None = None,
                 phase_error: np.ndarray | None = None) -> physics.SecrecyMetrics:
    """The slot's link figures (checked float64 inputs): ``eve_position (..., 3)`` m for one eavesdropper,
    ``(..., E, 3)`` with ``config.num_eavesdroppers = E > 1`` (:func:`swarm_env.physics.eavesdroppers_metrics`)."""
    if config.num_eavesdroppers > 1:
        return physics.eavesdroppers_metrics(positions, weights, eve_position, config, position_error, phase_error)
    return physics._secrecy_metrics(positions, weights, eve_position, config, distances, position_error, phase_error)


def velocity_move(positions: np.ndarray, actions: np.ndarray, config: SwarmConfig) -> tuple[np.ndarray, np.ndarray]:
    """The velocity-mode move of one slot, pure and batched: ``positions (..., K, 3)`` m and
    ``actions (..., K, 4)`` in [-1, 1] -> (new positions clipped to the area ``(..., K, 3)`` m,
    ``(..., K)`` bool: the unclipped move would have left the area)."""
    scale = np.array([config.max_speed_horizontal, config.max_speed_horizontal, config.max_speed_vertical])
    velocity = np.asarray(actions, dtype=np.float64)[..., :3] * scale
    horizontal = np.sqrt(physics._squared_norm(velocity[..., :2]))[..., None]
    # Per-axis scaling admits sqrt(2) V_max on a diagonal: clip the horizontal norm.
    velocity[..., :2] *= np.minimum(1.0, config.max_speed_horizontal / np.maximum(horizontal, 1e-12))
    desired = positions + velocity * config.slot_duration
    low, high = config.uav_bounds
    new = np.minimum(np.maximum(desired, low), high)
    moved_off = np.abs(desired - new) > 1e-9
    return new, moved_off[..., 0] | moved_off[..., 1] | moved_off[..., 2]


def team_reward(secrecy_rate, uav_rewards, config: SwarmConfig):
    """The paper's team reward, eq. (20): ``r = w1 R_SE + sum_k r_k`` with each UAV's own
    terms ``r_k = -w2 E_k / E_scale - r_P,k`` (:meth:`SwarmSimulator.step`).

    secrecy_rate ``(...)`` bps/Hz, uav_rewards ``(..., K)`` -> ``(...)``.  The only place
    eq. (20) is written; numpy arrays or torch tensors.  The UAV terms are added one
    after another (not pairwise) so the figure does not depend on how a batch is laid out.
    """
    return config.secrecy_weight * secrecy_rate + sum_over_uavs(uav_rewards)


def sum_over_uavs(values):
    """``(..., K) -> (...)``, the UAVs added one after another (not numpy's pairwise order), so
    a swarm total is the same number whatever the batch layout; numpy or torch."""
    total = values[..., 0]
    for k in range(1, values.shape[-1]):
        total = total + values[..., k]
    return total


@dataclass
class StepOutcome:
    """Everything one slot produced, batch-first, computed once by :meth:`SwarmSimulator.step`.

    rewards (B, K): each UAV's own reward terms ``-w2 E_k / E_scale - r_P,k``.
    team_reward (B,): eq. (20) (:func:`team_reward`).
    difference_rewards (B, K) or None: team reward minus the team reward of the swarm
        without UAV k (see :class:`swarm_env.wrappers.SharedRewardWrapper`); only
        computed when the simulator was built with ``difference_rewards=True``.
    metrics: physics.SecrecyMetrics with fields shaped (B,).
    uav_energy (B, K) J; collisions (B, K) neighbours closer than D_min;
    out_of_area (B, K) 0/1; speed_excess (B, K) relative excess speed;
    penalty (B, K) r_P per UAV.
    """

    rewards: np.ndarray
    team_reward: np.ndarray
    difference_rewards: np.ndarray | None
    metrics: physics.SecrecyMetrics
    uav_energy: np.ndarray
    collisions: np.ndarray
    out_of_area: np.ndarray
    speed_excess: np.ndarray
    penalty: np.ndarray


def slot_outcome(positions: np.ndarray, actions: np.ndarray, eve_position: np.ndarray, config: SwarmConfig,
                 difference_rewards: bool = False, position_error: np.ndarray | None = None,
                 phase_error: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, StepOutcome]:
    """One slot, pure and batched: the move, the link figures, energy, penalties and rewards.

    positions ``(..., K, 3)`` m before the slot, actions ``(..., K, 4)`` in [-1, 1] (validated),
    eve_position ``(..., 3)`` m where the slot's reward sees the eavesdropper (``(..., E, 3)`` with E > 1
    eavesdroppers), ``position_error (..., K, 3)`` m / ``phase_error (..., K)`` rad the slot's
    imperfections (:func:`swarm_env.physics.secrecy_metrics`; None: none).  Returns
    ``(new positions (..., K, 3) m, weights (..., K), StepOutcome)``.  The env's step and the
    reference controllers' candidate scoring both call this, so they pay the same reward.
    """
    cfg = config
    actions = np.asarray(actions, dtype=np.float64)
    old = np.asarray(positions, dtype=np.float64)
    if cfg.action_mode == "velocity":
        new, clipped = velocity_move(old, actions, cfg)
        out_of_area = clipped.astype(np.float64)
        speed_excess = np.zeros(new.shape[:-1])  # enforced by construction
    else:
        low, high = (np.asarray(b, dtype=np.float64) for b in cfg.uav_bounds)
        new = low + (actions[..., :3] + 1.0) * 0.5 * (high - low)
        out_of_area = np.zeros(old.shape[:-1])
        flown_xy_z = (new - old) / cfg.slot_duration
        speed_excess = (
            np.maximum(np.linalg.norm(flown_xy_z[..., :2], axis=-1) / cfg.max_speed_horizontal - 1.0, 0.0)
            + np.maximum(np.abs(flown_xy_z[..., 2]) / cfg.max_speed_vertical - 1.0, 0.0)
        )
    flown = (new - old) / cfg.slot_duration
    weights = (actions[..., 3] + 1.0) * 0.5

    dist = physics.pairwise_distances(new)
    # The actions were validated by the env; its state needs no second check.
    eve_position = np.asarray(eve_position, dtype=np.float64)
    metrics = slot_metrics(new, weights, eve_position, cfg, dist, position_error, phase_error)
    uav_energy = cfg.slot_duration * physics._flight_power(flown, cfg)
    # 0.1 mm slack: float32 actions put a formation at exactly D_min a few um short of it.
    close = (dist < cfg.min_separation - COLLISION_SLACK_M) & ~np.eye(cfg.num_uavs, dtype=bool)
    collisions = close.sum(axis=-1).astype(np.float64)
    penalty = (
        cfg.collision_penalty * collisions
        + cfg.out_of_area_penalty * out_of_area
        + cfg.speed_penalty * speed_excess
    )
    rewards = -cfg.energy_weight * uav_energy / cfg.energy_scale - penalty
    team = team_reward(metrics.secrecy_rate, rewards, cfg)
    difference = (_difference_rewards(new, weights, eve_position, metrics.secrecy_rate, rewards, cfg,
                                      position_error, phase_error)
                  if difference_rewards else None)
    outcome = StepOutcome(rewards, team, difference, metrics, uav_energy, collisions, out_of_area, speed_excess,
                          penalty)
    return new, weights, outcome


def _difference_rewards(positions, weights, eve_position, secrecy, rewards, cfg: SwarmConfig,
                        position_error=None, phase_error=None) -> np.ndarray:
    """``(..., K)``: ``w1 (R_SE - R_SE^{-k}) + r_k``, R_SE^{-k} the secrecy rate with UAV k silenced
    (weight 0), all K counterfactual arrays of every batch entry in one physics call."""
    k = positions.shape[-2]
    silenced = np.repeat(weights[..., None, :], k, axis=-2)  # (..., K removed, K)
    silenced[..., np.arange(k), np.arange(k)] = 0.0
    batch = positions.shape[:-2]
    eve = np.asarray(eve_position, dtype=np.float64)
    eve = eve[..., None, :, :] if cfg.num_eavesdroppers > 1 else eve[..., None, :]
    position_error = None if position_error is None else position_error[..., None, :, :]
    phase_error = None if phase_error is None else phase_error[..., None, :]
    without = slot_metrics(np.broadcast_to(positions[..., None, :, :], batch + (k, k, 3)), silenced, eve, cfg,
                           None, position_error, phase_error).secrecy_rate
    return cfg.secrecy_weight * (secrecy[..., None] - without) + rewards


__all__ = ["COLLISION_SLACK_M", "StepOutcome", "slot_metrics", "slot_outcome", "sum_over_uavs", "team_reward",
           "velocity_move"]
