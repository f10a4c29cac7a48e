"""One slot of the swarm, pure and batched: the move, the link figures, energy, penalties and rewards.

:func:`slot_outcome` is the transition every env (through :class:`swarm_env.simulator.SwarmSimulator`)
and every reference controller's candidate scoring uses, so they pay the same reward; it holds no state
and draws no noise (the caller passes the eavesdroppers' positions and the slot's imperfections).
Shapes: leading batch dimensions ``(...)``, K UAVs: positions ``(..., K, 3)`` m, actions ``(..., K, A)``
in [-1, 1] with ``A = action_dim(config)`` (4 in the paper's velocity and position modes, 11 in the formation
mode).  Each action mode is decoded here and only here (mirrored by :mod:`swarm_env.torch_physics`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm_env import fused_slot, links, physics
from swarm_env.config import SwarmConfig
from swarm_env.phase_snap import (
    MIN_PHASE_GRADIENT,
    SPHERICAL_SNAP_STEPS,
    _every_phase_shift,
    _phase_step,
    _wrap,
    eavesdropper_copies,
    factored_offsets,
    phase_gradient,
    relative_phases,
)

#: m: slack under D_min before two UAVs count as colliding (float32 actions put a formation at D_min a few um short of it).
COLLISION_SLACK_M = 1e-4
#: Channels of one UAV's formation-mode action: swarm translation (3), coarse offset (3), fine offset (3), phase at the eavesdropper, weight.
FORMATION_ACTION_DIM = 11
#: m: the fine offset channel's half-range, and the coarse channel's snap window per axis (a coarse offset within
#: it of the UAV's current offset keeps the current one exactly, so the coarse channel's noise never moves a
#: formation that holds; the fine channel then corrects it by at most this much per slot, to ~1 mm at 0.1 % of its range).
FINE_OFFSET_M = 0.5


def action_dim(config: SwarmConfig) -> int:
    """Length of one UAV's action in ``config.action_mode``: 4 (velocity, position) or
    :data:`FORMATION_ACTION_DIM` (formation; ``E - 1`` more with ``formation_phases='every'``: a phase channel
    per eavesdropper, before the weight)."""
    if config.action_mode != "formation":
        return 4
    return FORMATION_ACTION_DIM + (phase_channels(config) - 1)


def phase_channels(config: SwarmConfig) -> int:
    """How many phase channels one UAV's formation-mode action has: E with ``formation_phases='every'`` or
    ``'factored'``, else 1."""
    return config.num_eavesdroppers if config.formation_phases in ("every", "factored") else 1


def offset_range(config: SwarmConfig) -> np.ndarray:
    """``(3,)`` m: the formation mode's offset channel scale, the area's span per axis (an offset from the
    swarm's centre never exceeds it)."""
    low, high = (np.asarray(b, dtype=np.float64) for b in config.uav_bounds)
    return high - low


def commanded_velocity(channels: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """``(..., 3)`` m/s from velocity channels ``(..., 3)`` in [-1, 1]: scaled by ``(V_max, V_max, V_z)``, the
    horizontal norm clipped to V_max (per-axis scaling admits sqrt(2) V_max on a diagonal)."""
    scale = np.array([config.max_speed_horizontal, config.max_speed_horizontal, config.max_speed_vertical])
    velocity = channels * scale
    horizontal = np.sqrt(physics._squared_norm(velocity[..., :2]))[..., None]
    velocity[..., :2] *= np.minimum(1.0, config.max_speed_horizontal / np.maximum(horizontal, 1e-12))
    return velocity


def limit_speed(old: np.ndarray, target: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """``(..., K, 3)`` m: ``target`` moved back towards ``old`` until each UAV's move of one slot keeps the
    horizontal speed within V_max and the vertical within its bound (the box is convex: inside stays inside)."""
    move = target - old
    reach = config.max_speed_horizontal * config.slot_duration
    horizontal = np.sqrt(physics._squared_norm(move[..., :2]))[..., None]
    move[..., :2] *= np.minimum(1.0, reach / np.maximum(horizontal, 1e-12))
    vertical = config.max_speed_vertical * config.slot_duration
    move[..., 2] = np.clip(move[..., 2], -vertical, vertical)
    return old + move


def formation_targets(
    positions: np.ndarray, actions: np.ndarray, observed_eve: np.ndarray, config: SwarmConfig
) -> np.ndarray:
    """The formation mode's commanded positions ``(..., K, 3)`` m, before the area and the speed limits.

    ``positions (..., K, 3)`` m now, ``actions (..., K, 11)`` in [-1, 1], ``observed_eve (..., 3)`` m the
    eavesdropper where the policy saw her (the start of the slot).  Per UAV k the channels are

    - ``a[0:3]``: its vote for the swarm's velocity; the swarm's centre moves by the mean of the K votes
      times ``(V_max, V_max, V_z) * delta_t`` (horizontal norm clipped to V_max).  The mean makes the
      translation one rigid move of the whole array, equally every agent's in the multi-agent views;
    - ``a[3:6]``: its coarse offset from the centre, times the area's span (:func:`offset_range`); on each axis
      where it lies within :data:`FINE_OFFSET_M` of the UAV's current offset it snaps to the current one;
    - ``a[6:9]``: on each snapped axis, its fine correction of the current offset, times :data:`FINE_OFFSET_M`
      (zero holds the formation; ignored on an axis where the coarse offset did not snap, so the position is
      continuous where the snap switches: the correction saturates at the window's edge);  the K offsets are
      then re-centred (their mean subtracted), so the centre does not creep.  With
      ``formation_offsets='relative'`` the two are changes of the current offset instead, ``a[3:6]`` times
      ``formation_offset_step`` plus ``a[6:9]`` times :data:`FINE_OFFSET_M` (no snap; zero holds the formation);
    - ``a[9]``: its phase at the eavesdropper, ``pi a[9]`` rad relative to the others (a common phase is free):
      the UAV is then moved along ``g = u_E - u_B`` (:func:`phase_gradient`) by the least distance that gives
      it that phase, ``wrap(phi_k - psi_k - theta) / (c_p |g|)``, ``psi_k = c_p d_k . g`` its phase at its
      offset and ``theta`` the circular mean of ``phi - psi`` (then the mean shift is removed).  One turn is
      ``lambda / |g|``, 6-12 cm, so the null is set to a fraction of a millimetre.  Under
      ``propagation='spherical'`` the phase is the exact one (:func:`relative_phases`), reached by
      :data:`SPHERICAL_SNAP_STEPS` more steps along ``g``, so the channel means the same in that world;
    - ``a[10]``: its excitation weight (handled by :func:`slot_outcome`).

    With ``formation_phases='every'`` and E > 1 eavesdroppers (``observed_eve (..., E, 3)``), ``a[9 : 9 + E]`` are
    its phases at each of them and ``a[9 + E]`` its weight: each UAV moves by the least distance that gives it
    every one (``_every_phase_shift``), so the policy sets a zero on each eavesdropper the same way; the channel
    of an eavesdropper that stands exactly where an earlier one does (:func:`eavesdropper_copies`) is ignored.
    """
    cfg = config
    a = np.asarray(actions, dtype=np.float64)
    old = np.asarray(positions, dtype=np.float64)
    velocity = commanded_velocity(a[..., :3].mean(axis=-2), cfg)
    now = old.mean(axis=-2)
    centre = now + velocity * cfg.slot_duration
    current = old - now[..., None, :]
    if cfg.formation_offsets == "relative":
        offsets = current + a[..., 3:6] * cfg.formation_offset_step + a[..., 6:9] * FINE_OFFSET_M
    else:
        coarse = a[..., 3:6] * offset_range(cfg)
        offsets = np.where(np.abs(coarse - current) < FINE_OFFSET_M, current + a[..., 6:9] * FINE_OFFSET_M, coarse)
    offsets = offsets - offsets.mean(axis=-2, keepdims=True)
    if cfg.formation_phases == "factored":
        eves = np.asarray(observed_eve, dtype=np.float64)
        eves = eves if cfg.num_eavesdroppers > 1 else eves[..., None, :]  # (..., E, 3)
        return centre[..., None, :] + factored_offsets(offsets, a, centre, eves, cfg)
    if phase_channels(cfg) > 1:
        return centre[..., None, :] + offsets + _every_phase_shift(offsets, a, centre, observed_eve, cfg)
    eve = np.asarray(observed_eve, dtype=np.float64)
    g = phase_gradient(centre, eve, cfg)
    g_norm = np.sqrt(physics._squared_norm(g))
    g_unit = g / np.maximum(g_norm, 1e-12)[..., None]
    cp = cfg.phase_constant
    slope = cp * np.maximum(g_norm, MIN_PHASE_GRADIENT)[..., None]
    spherical = cfg.propagation == "spherical"
    if spherical:
        psi = relative_phases(offsets, centre, eve[..., None, :], cfg)[..., 0]
    else:
        psi = cp * np.einsum("...kd,...d->...k", offsets, g)
    shift = _phase_step(np.pi * a[..., 9] - psi, slope)
    # The far-field phase is linear along g, so one step is exact there; the spherical one needs a few.
    for _ in range(SPHERICAL_SNAP_STEPS if spherical else 0):
        moved = offsets + shift[..., None] * g_unit[..., None, :]
        shift = shift + _phase_step(
            np.pi * a[..., 9] - relative_phases(moved, centre, eve[..., None, :], cfg)[..., 0], slope
        )
    return centre[..., None, :] + offsets + shift[..., None] * g_unit[..., None, :]


def formation_move(
    positions: np.ndarray, actions: np.ndarray, observed_eve: np.ndarray, config: SwarmConfig
) -> tuple[np.ndarray, np.ndarray]:
    """The formation mode's move of one slot, pure and batched: (new positions ``(..., K, 3)`` m, ``(..., K)``
    bool: the UAV's commanded position lay outside the area).

    The commanded formation (:func:`formation_targets`) is shifted back inside the area as a whole (rigid:
    the edge never bends it; only a formation wider than the area on some axis is clipped there), then each
    UAV's move is limited to the speed bounds (:func:`limit_speed`).  With ``config.pair_kernel='numba'`` and one
    phase channel the same arithmetic runs as one compiled loop (:mod:`swarm_env.move_kernels`)."""
    if (
        config.pair_kernel == "numba"
        and phase_channels(config) == 1
        and config.formation_phases != "factored"
        and config.formation_offsets == "absolute"
        and config.propagation == "far_field"
    ):
        from swarm_env import move_kernels

        return move_kernels.formation_move(positions, actions, observed_eve, config)
    target = formation_targets(positions, actions, observed_eve, config)
    low, high = (np.asarray(b, dtype=np.float64) for b in config.uav_bounds)
    lo, hi = target.min(axis=-2, keepdims=True), target.max(axis=-2, keepdims=True)
    shifted = target + np.maximum(low - lo, 0.0) + np.minimum(high - hi, 0.0)
    inside = np.minimum(np.maximum(shifted, low), high)
    outside = ((target < low - 1e-9) | (target > high + 1e-9)).any(axis=-1)
    return limit_speed(np.asarray(positions, dtype=np.float64), inside, config), outside


def fine_offsets(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """``(..., K, 3)`` in [-1, 1]: the fine channel that moves offsets ``current`` to ``target`` (m, from the
    centre) where the coarse channel snaps: the change over :data:`FINE_OFFSET_M`, saturated, and a hair inside
    the window so float rounding never un-snaps it (a continuous label for imitation learners)."""
    return np.clip((target - current) / FINE_OFFSET_M, -0.999, 0.999)


def offset_channels(target: np.ndarray, current: np.ndarray, config: SwarmConfig) -> tuple[np.ndarray, np.ndarray]:
    """The formation mode's coarse and fine offset channels ``(..., K, 3)`` each that move offsets ``current`` to
    ``target (..., K, 3)`` m (both from the centre): with ``formation_offsets='absolute'`` the target over the
    area's span and :func:`fine_offsets`; with 'relative' the change, up to ``formation_offset_step`` in the coarse
    channel and the rest, saturated, in the fine one (exact while each axis's change is within the two reaches)."""
    if config.formation_offsets == "relative":
        step = config.formation_offset_step
        coarse = np.clip((target - current) / step, -1.0, 1.0)
        return coarse, np.clip((target - current - coarse * step) / FINE_OFFSET_M, -1.0, 1.0)
    return target / offset_range(config), fine_offsets(target, current)


def formation_actions(
    positions: np.ndarray, new_positions: np.ndarray, weights: np.ndarray, observed_eve: np.ndarray, config: SwarmConfig
) -> np.ndarray:
    """``(..., K, 11)``: the formation-mode action that flies ``positions`` to ``new_positions (..., K, 3)`` m
    (both inside the area, the move within the speed bounds) with ``weights (..., K)`` in [0, 1]; the exact
    inverse of :func:`formation_move` up to float64 rounding.  It expresses any controller's move in this
    mode: the coarse channel carries the target offset (on each axis within :data:`FINE_OFFSET_M` of the current
    offset it snaps) and the fine channel the change, saturated (:func:`fine_offsets`); with
    ``formation_offsets='relative'`` the coarse channel carries the change up to its reach and the fine one the rest
    (exact while each axis's change is within ``formation_offset_step`` + :data:`FINE_OFFSET_M`)."""
    cfg = config
    old = np.asarray(positions, dtype=np.float64)
    new = np.asarray(new_positions, dtype=np.float64)
    scale = np.array([cfg.max_speed_horizontal, cfg.max_speed_horizontal, cfg.max_speed_vertical])
    centre = new.mean(axis=-2)
    translation = (centre - old.mean(axis=-2)) / cfg.slot_duration / scale
    offsets = new - centre[..., None, :]
    coarse, fine = offset_channels(offsets, old - old.mean(axis=-2)[..., None, :], cfg)
    eve = np.asarray(observed_eve, dtype=np.float64)
    if cfg.propagation == "spherical":
        eves = eve if phase_channels(cfg) > 1 else eve[..., None, :]
        phases = _wrap(relative_phases(offsets, centre, eves, cfg)) / np.pi
    elif phase_channels(cfg) > 1:  # one phase per eavesdropper (..., K, E)
        g = phase_gradient(centre[..., None, :], eve, cfg)
        phases = _wrap(cfg.phase_constant * np.einsum("...kd,...ed->...ke", offsets, g)) / np.pi
    else:
        g = phase_gradient(centre, eve, cfg)
        phases = (_wrap(cfg.phase_constant * np.einsum("...kd,...d->...k", offsets, g)) / np.pi)[..., None]
    weights = np.broadcast_to(np.asarray(weights, dtype=np.float64), old.shape[:-1])
    return np.concatenate(
        [
            np.broadcast_to(translation[..., None, :], old.shape),
            coarse,
            fine,
            phases,
            (2.0 * weights - 1.0)[..., None],
        ],
        axis=-1,
    )


def move_actions(
    positions: np.ndarray, new_positions: np.ndarray, weights: np.ndarray, observed_eve: np.ndarray, config: SwarmConfig
) -> np.ndarray:
    """``(..., K, A)`` in [-1, 1]: the action in ``config.action_mode`` that flies ``positions (..., K, 3)`` m to
    ``new_positions (..., K, 3)`` m (inside the area, the move within the speed bounds) with ``weights (..., K)``
    in [0, 1]; ``observed_eve (..., 3)`` m is where the policy sees the eavesdropper (the formation mode's phase
    channel refers to it; ``(..., E, 3)``, all of them, with ``formation_phases='every'``).  The inverse of each mode's move (:func:`velocity_move`, :func:`formation_move`, the
    position mode's target) up to float64 rounding, so any controller's move can be replayed in any mode."""
    cfg = config
    if cfg.action_mode == "formation":
        return formation_actions(positions, new_positions, weights, observed_eve, cfg)
    old = np.asarray(positions, dtype=np.float64)
    new = np.asarray(new_positions, dtype=np.float64)
    if cfg.action_mode == "velocity":
        scale = np.array([cfg.max_speed_horizontal, cfg.max_speed_horizontal, cfg.max_speed_vertical])
        channels = (new - old) / cfg.slot_duration / scale
    else:  # position: the target itself, scaled to the area
        low, high = (np.asarray(b, dtype=np.float64) for b in cfg.uav_bounds)
        channels = 2.0 * (new - low) / (high - low) - 1.0
    weights = np.broadcast_to(np.asarray(weights, dtype=np.float64), old.shape[:-1])
    return np.concatenate([np.clip(channels, -1.0, 1.0), (2.0 * weights - 1.0)[..., None]], axis=-1)


def slot_metrics(
    positions: np.ndarray,
    weights: np.ndarray,
    eve_position: np.ndarray,
    config: SwarmConfig,
    distances: np.ndarray | None = None,
    position_error: np.ndarray | None = None,
    phase_error: np.ndarray | None = None,
) -> physics.SecrecyMetrics:
    """The slot's link figures (checked float64 inputs): ``eve_position (..., 3)`` m for one eavesdropper,
    ``(..., E, 3)`` with ``config.num_eavesdroppers = E > 1`` (:func:`swarm_env.links.eavesdroppers_metrics`)."""
    if config.num_eavesdroppers > 1:
        return links.eavesdroppers_metrics(positions, weights, eve_position, config, position_error, phase_error)
    return links.checked_metrics(positions, weights, eve_position, config, distances, position_error, phase_error)


def velocity_move(positions: np.ndarray, actions: np.ndarray, config: SwarmConfig) -> tuple[np.ndarray, np.ndarray]:
    """The velocity-mode move of one slot, pure and batched: ``positions (..., K, 3)`` m and
    ``actions (..., K, 4)`` in [-1, 1] -> (new positions clipped to the area ``(..., K, 3)`` m,
    ``(..., K)`` bool: the unclipped move would have left the area).  With ``config.pair_kernel='numba'`` the
    same arithmetic runs compiled (:mod:`swarm_env.move_kernels`)."""
    if config.pair_kernel == "numba":
        from swarm_env import move_kernels

        return move_kernels.velocity_move(positions, actions, config)
    velocity = commanded_velocity(np.asarray(actions, dtype=np.float64)[..., :3], config)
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

    - rewards (B, K): each UAV's own reward terms ``-w2 E_k / E_scale - r_P,k``;
    - team_reward (B,): eq. (20) (:func:`team_reward`);
    - difference_rewards (B, K) or None: team reward minus the team reward of the swarm
      without UAV k (see :class:`swarm_env.wrappers.SharedRewardWrapper`); only
      computed when the simulator was built with ``difference_rewards=True``;
    - metrics: physics.SecrecyMetrics with fields shaped (B,);
    - uav_energy (B, K) J; collisions (B, K) neighbours closer than D_min;
      out_of_area (B, K) 0/1; speed_excess (B, K) relative excess speed;
      penalty (B, K) r_P per UAV;
    - secrecy_gain (B, K) or None: R_SE - R_SE^{-k}, bps/Hz, the secrecy rate UAV k adds (computed with the
      difference rewards; :func:`swarm_env.objectives.difference_objectives`).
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
    secrecy_gain: np.ndarray | None = None


def phase_reference(observed_eve: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """m: the eavesdropper position(s) the formation mode's phase channel refers to, from where the policy saw
    them (``(..., 3)``, or ``(..., E, 3)`` with E > 1): the first one's with one phase channel, all of them with
    ``formation_phases='every'``."""
    seen = np.asarray(observed_eve, dtype=np.float64)
    return seen[..., 0, :] if config.num_eavesdroppers > 1 and phase_channels(config) == 1 else seen


def slot_move(
    old: np.ndarray, actions: np.ndarray, observed_eve: np.ndarray | None, config: SwarmConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The move of one slot in ``config.action_mode``, pure and batched: ``(new positions (..., K, 3) m,
    out_of_area (..., K), speed_excess (..., K))`` from ``old (..., K, 3)`` m and validated ``actions (..., K, A)``
    (float64); ``observed_eve`` as in :func:`slot_outcome`."""
    cfg = config
    if cfg.action_mode == "velocity":
        new, clipped = velocity_move(old, actions, cfg)
        out_of_area = clipped.astype(np.float64)
        speed_excess = np.zeros(new.shape[:-1])  # enforced by construction
    elif cfg.action_mode == "formation":
        if observed_eve is None:
            raise ValueError("slot_outcome: action_mode='formation' needs observed_eve (where the policy saw her)")
        new, outside = formation_move(old, actions, phase_reference(observed_eve, cfg), cfg)
        out_of_area = outside.astype(np.float64)
        speed_excess = np.zeros(new.shape[:-1])  # enforced by construction
    else:
        low, high = (np.asarray(b, dtype=np.float64) for b in cfg.uav_bounds)
        new = low + (actions[..., :3] + 1.0) * 0.5 * (high - low)
        out_of_area = np.zeros(old.shape[:-1])
        flown_xy_z = (new - old) / cfg.slot_duration
        speed_excess = np.maximum(
            np.linalg.norm(flown_xy_z[..., :2], axis=-1) / cfg.max_speed_horizontal - 1.0, 0.0
        ) + np.maximum(np.abs(flown_xy_z[..., 2]) / cfg.max_speed_vertical - 1.0, 0.0)
    return new, out_of_area, speed_excess


def commanded_excursion(
    old: np.ndarray, actions: np.ndarray, observed_eve: np.ndarray | None, config: SwarmConfig
) -> np.ndarray:
    """``(..., K)`` m: how far each UAV's commanded position of this slot lay outside the area, summed over the
    axes (0 inside; the position mode commands inside by construction), from ``old (..., K, 3)`` m and
    validated ``actions``; what ``out_of_area_shape='excursion'`` penalises."""
    cfg = config
    if cfg.action_mode == "velocity":
        target = old + commanded_velocity(actions[..., :3], cfg) * cfg.slot_duration
    elif cfg.action_mode == "formation":
        target = formation_targets(old, actions, phase_reference(observed_eve, cfg), cfg)
    else:
        return np.zeros(old.shape[:-1])
    low, high = (np.asarray(b, dtype=np.float64) for b in cfg.uav_bounds)
    return (np.maximum(low - target, 0.0) + np.maximum(target - high, 0.0)).sum(axis=-1)


def slot_outcome(
    positions: np.ndarray,
    actions: np.ndarray,
    eve_position: np.ndarray,
    config: SwarmConfig,
    difference_rewards: bool = False,
    position_error: np.ndarray | None = None,
    phase_error: np.ndarray | None = None,
    observed_eve: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, StepOutcome]:
    """One slot, pure and batched: the move, the link figures, energy, penalties and rewards.

    positions ``(..., K, 3)`` m before the slot, actions ``(..., K, A)`` in [-1, 1] (validated,
    ``A = action_dim(config)``), eve_position ``(..., 3)`` m where the slot's reward sees the eavesdropper
    (``(..., E, 3)`` with E > 1 eavesdroppers), ``position_error (..., K, 3)`` m / ``phase_error (..., K)`` rad
    the slot's imperfections (:func:`swarm_env.links.secrecy_metrics`; None: none).  ``observed_eve
    (..., 3)`` m (``(..., E, 3)``): where the policy saw the eavesdropper(s) at the start of the slot, which the
    formation mode's phase channel refers to (the first eavesdropper's); required in that mode only.  Returns
    ``(new positions (..., K, 3) m, weights (..., K), StepOutcome)``.  The env's step and the
    reference controllers' candidate scoring both call this, so they pay the same reward.
    """
    cfg = config
    actions = np.asarray(actions, dtype=np.float64)
    old = np.asarray(positions, dtype=np.float64)
    new, out_of_area, speed_excess = slot_move(old, actions, observed_eve, cfg)
    weights = (actions[..., -1] + 1.0) * 0.5

    # The actions were validated by the env; its state needs no second check.
    eve_position = np.asarray(eve_position, dtype=np.float64)
    if fused_slot.applies(cfg, difference_rewards, position_error, phase_error):  # the rest in one compiled loop
        fields, uav_energy, collisions, penalty, rewards, team = fused_slot.after_move(
            old, new, weights, eve_position, out_of_area, speed_excess, cfg
        )
        metrics = physics.SecrecyMetrics(*fields)
        outcome = StepOutcome(
            rewards, team, None, metrics, uav_energy, collisions, out_of_area, speed_excess, penalty, None
        )
        return new, weights, outcome
    # 0.1 mm slack: float32 actions put a formation at exactly D_min a few um short of it.
    threshold = cfg.min_separation - COLLISION_SLACK_M
    if cfg.pair_kernel == "numba":  # the pair terms in fused loops, no (..., K, K) distance matrix
        from swarm_env import pair_kernels

        metrics = slot_metrics(new, weights, eve_position, cfg, None, position_error, phase_error)
        collisions = pair_kernels.close_neighbours(new, threshold)
    else:
        dist = physics.pairwise_distances(new)
        metrics = slot_metrics(new, weights, eve_position, cfg, dist, position_error, phase_error)
        close = (dist < threshold) & ~np.eye(cfg.num_uavs, dtype=bool)
        collisions = close.sum(axis=-1).astype(np.float64)
    uav_energy = cfg.slot_duration * physics._flight_power((new - old) / cfg.slot_duration, cfg)
    if cfg.out_of_area_shape == "excursion":
        reach = cfg.max_speed_horizontal * cfg.slot_duration
        outside = out_of_area + commanded_excursion(old, actions, observed_eve, cfg) / reach
    else:
        outside = out_of_area
    penalty = cfg.collision_penalty * collisions + cfg.out_of_area_penalty * outside + cfg.speed_penalty * speed_excess
    rewards = -cfg.energy_weight * uav_energy / cfg.energy_scale - penalty
    team = team_reward(metrics.secrecy_rate, rewards, cfg)
    gain = (
        _secrecy_gains(new, weights, eve_position, metrics.secrecy_rate, cfg, position_error, phase_error)
        if difference_rewards
        else None
    )
    difference = None if gain is None else cfg.secrecy_weight * gain + rewards
    outcome = StepOutcome(
        rewards, team, difference, metrics, uav_energy, collisions, out_of_area, speed_excess, penalty, gain
    )
    return new, weights, outcome


def _secrecy_gains(
    positions, weights, eve_position, secrecy, cfg: SwarmConfig, position_error=None, phase_error=None
) -> np.ndarray:
    """``(..., K)`` bps/Hz: ``R_SE - R_SE^{-k}``, R_SE^{-k} the secrecy rate with UAV k silenced (weight 0), all K
    counterfactual arrays of every batch entry in one physics call.  The difference reward is
    ``w1 * gain + r_k``."""
    k = positions.shape[-2]
    silenced = np.repeat(weights[..., None, :], k, axis=-2)  # (..., K removed, K)
    silenced[..., np.arange(k), np.arange(k)] = 0.0
    batch = positions.shape[:-2]
    eve = np.asarray(eve_position, dtype=np.float64)
    eve = eve[..., None, :, :] if cfg.num_eavesdroppers > 1 else eve[..., None, :]
    position_error = None if position_error is None else position_error[..., None, :, :]
    phase_error = None if phase_error is None else phase_error[..., None, :]
    without = slot_metrics(
        np.broadcast_to(positions[..., None, :, :], batch + (k, k, 3)),
        silenced,
        eve,
        cfg,
        None,
        position_error,
        phase_error,
    ).secrecy_rate
    return secrecy[..., None] - without


__all__ = [
    "COLLISION_SLACK_M",
    "FINE_OFFSET_M",
    "FORMATION_ACTION_DIM",
    "phase_channels",
    "MIN_PHASE_GRADIENT",
    "StepOutcome",
    "action_dim",
    "commanded_velocity",
    "fine_offsets",
    "formation_actions",
    "phase_reference",
    "relative_phases",
    "eavesdropper_copies",
    "slot_move",
    "formation_move",
    "formation_targets",
    "commanded_excursion",
    "offset_channels",
    "limit_speed",
    "move_actions",
    "offset_range",
    "phase_gradient",
    "slot_metrics",
    "slot_outcome",
    "sum_over_uavs",
    "team_reward",
    "velocity_move",
]
