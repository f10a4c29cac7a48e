"""The formation mode's phase snaps, pure and batched: how the env moves each UAV so that its phase at each
eavesdropper is the one its phase channel asks for (the far-field gradient ``u_E - u_B`` and the exact phases of
:func:`relative_phases`), per UAV (``formation_phases='first'`` and ``'every'``) or per factor of a product array
(``'factored'``, :func:`factored_offsets`).  Used by :func:`swarm_env.slot.formation_targets`."""

from __future__ import annotations

import numpy as np

from swarm_env import physics
from swarm_env.config import SwarmConfig

#: ``|u_E - u_B|`` below this (the eavesdropper within ~3 degrees of the BS direction) caps the phase channel's
#: along-gradient displacement at pi / (c_p * 0.05) = 1.25 m: no null is worth flying further for there.
MIN_PHASE_GRADIENT = 0.05
#: Iterated-Tikhonov steps of the every-eavesdropper phase snap (``formation_phases='every'``).
PHASE_SOLVE_STEPS = 3
#: Fixed-point steps of the phase snap under ``propagation='spherical'``: each step moves along the far-field
#: gradient by the exact phase's remaining error, which shrinks by about the array's extent over her distance
#: (1-10 %) per step.
SPHERICAL_SNAP_STEPS = 4


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles to [-pi, pi)."""
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def phase_gradient(centre: np.ndarray, eve_position: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """``g = u_E - u_B (..., 3)``: the unit direction from ``centre (..., 3)`` m to the eavesdropper minus the
    one to the BS; a UAV's phase at the eavesdropper relative to the BS-steered beam is ``c_p d . g`` rad,
    ``d`` its offset from the centre (the terms of :func:`swarm_env.physics.array_factor`)."""
    bs = np.asarray(config.bs_position, dtype=np.float64)
    return physics.unit_vector(eve_position - centre) - physics.unit_vector(bs - centre)


def relative_phases(
    offsets: np.ndarray, centre: np.ndarray, observed_eves: np.ndarray, config: SwarmConfig
) -> np.ndarray:
    """``(..., K, E)`` rad, unwrapped: each UAV's phase at each eavesdropper relative to the BS-synchronised beam,
    the quantity the formation mode's phase channel sets.  ``offsets (..., K, 3)`` m from ``centre (..., 3)`` m,
    ``observed_eves (..., E, 3)`` m.  In the far field ``c_p d . (u_E - u_B)`` (:func:`phase_gradient`, the terms
    of eq. (1)); under ``propagation='spherical'`` the exact path lengths of :mod:`swarm_env.propagation`,
    ``c_p ((|q - w_B| - |c - w_B|) - (|q - x_E| - |c - x_E|))`` with ``q = c + d``, whose far-field limit that is."""
    cfg = config
    eves = np.asarray(observed_eves, dtype=np.float64)
    centre = np.asarray(centre, dtype=np.float64)
    if cfg.propagation != "spherical":
        g = phase_gradient(centre[..., None, :], eves, cfg)
        return cfg.phase_constant * np.einsum("...kd,...ed->...ke", offsets, g)
    bs = np.asarray(cfg.bs_position, dtype=np.float64)
    q = centre[..., None, :] + offsets
    to_bs = physics._norm(q - bs) - physics._norm(centre - bs)[..., None]
    to_eve = (
        physics._norm(q[..., :, None, :] - eves[..., None, :, :])
        - physics._norm(centre[..., None, :] - eves)[..., None, :]
    )
    return cfg.phase_constant * (to_bs[..., None] - to_eve)


def _phase_step(error: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """``(..., K)`` m: the along-gradient moves that remove the phase errors ``error (..., K)`` rad relative to
    their circular mean (a common phase is free), at ``slope (..., 1)`` rad per m, their mean removed."""
    theta = np.arctan2(np.sin(error).sum(-1), np.cos(error).sum(-1))[..., None]
    shift = _wrap(error - theta) / slope
    return shift - shift.mean(axis=-1, keepdims=True)


def _every_phase_shift(
    offsets: np.ndarray, actions: np.ndarray, centre: np.ndarray, observed_eves: np.ndarray, config: SwarmConfig
) -> np.ndarray:
    """``(..., K, 3)`` m: with ``formation_phases='every'``, each UAV's least move that gives it the phases
    ``pi a[9 + e]`` at every eavesdropper e (``observed_eves (..., E, 3)`` m), each relative to the others (a
    common phase per eavesdropper is free): the wrapped errors ``r_ke`` against the gradients ``g_e = u_Ee -
    u_B`` (the columns of G), ``delta_k = G c_k`` with ``(G^T G + mu I) c_k = r_k / c_p`` solved by
    :data:`PHASE_SOLVE_STEPS` steps of iterated Tikhonov, ``mu = MIN_PHASE_GRADIENT^2`` (the one-channel rule's
    floor on ``|g|``: near-parallel gradients never fling a UAV, and where an eigenvalue of ``G^T G`` is mu the
    phase error left is 1/8 of the wrapped one), the mean move removed."""
    cfg = config
    eves = np.asarray(observed_eves, dtype=np.float64)
    e = cfg.num_eavesdroppers
    copies = eavesdropper_copies(eves)
    g = _channel_gradients(centre, eves, copies, cfg)
    cp = cfg.phase_constant
    target = np.pi * actions[..., 9 : 9 + e]
    spherical = cfg.propagation == "spherical"
    shift = np.zeros_like(offsets)
    for _ in range(1 + (SPHERICAL_SNAP_STEPS if spherical else 0)):  # far field: linear, one solve is exact
        if spherical:
            psi = relative_phases(offsets + shift, centre, eves, cfg)
        else:
            psi = cp * np.einsum("...kd,...ed->...ke", offsets, g)
        error = target - psi
        theta = np.arctan2(np.sin(error).sum(-2), np.cos(error).sum(-2))[..., None, :]
        residual = np.where(copies[..., None, :], 0.0, _wrap(error - theta) / cp)  # (..., K, E)
        step = _least_moves(residual, g)
        shift = shift + step - step.mean(axis=-2, keepdims=True)
    return shift


def _channel_gradients(centre: np.ndarray, eves: np.ndarray, copies: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """``(..., E, 3)``: :func:`phase_gradient` at each eavesdropper of ``eves (..., E, 3)`` m, zero for a copy
    (``copies (..., E)``, :func:`eavesdropper_copies`: one point has one phase, so its channel is ignored)."""
    return np.where(copies[..., None], 0.0, phase_gradient(centre[..., None, :], eves, config))


def _least_moves(residual: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``(..., N, 3)`` m: for each of N vectors, the least move whose dot products with the gradients ``g (..., E,
    3)`` (the columns of G) are ``residual (..., N, E)`` m: ``delta = G c`` with ``(G^T G + mu I) c = r`` solved
    by :data:`PHASE_SOLVE_STEPS` steps of iterated Tikhonov, ``mu = MIN_PHASE_GRADIENT^2`` (the one-channel
    rule's floor on ``|g|``: near-parallel gradients never fling a UAV, and where an eigenvalue of ``G^T G`` is
    mu the error left is 1/8 of the asked one)."""
    gram = np.einsum("...ed,...fd->...ef", g, g)[..., None, :, :]
    damped = gram + MIN_PHASE_GRADIENT**2 * np.eye(g.shape[-2])
    coeffs = np.zeros_like(residual)
    for _ in range(PHASE_SOLVE_STEPS):  # iterated Tikhonov: the damping's residual shrinks geometrically
        coeffs = coeffs + np.linalg.solve(damped, (residual - (gram @ coeffs[..., None])[..., 0])[..., None])[..., 0]
    return np.einsum("...ne,...ed->...nd", coeffs, g)


def factor_signs(num_uavs: int) -> np.ndarray:
    """``(K, n)``, K = 2^n: ``+-1/2``, bit i of UAV k's index less one half: the columns of a product array
    ``d_k = sum_i s_ki v_i``, whose array factor is ``prod_i 2 cos(c_p v_i . g / 2)`` (up to a phase) with equal
    weights, so each factor ``v_i`` zeros every direction where its phase ``c_p v_i . g`` is an odd multiple of pi."""
    n = num_uavs.bit_length() - 1
    return ((np.arange(num_uavs)[:, None] >> np.arange(n)) & 1) - 0.5


def factored_offsets(
    offsets: np.ndarray, actions: np.ndarray, centre: np.ndarray, observed_eves: np.ndarray, config: SwarmConfig
) -> np.ndarray:
    """``(..., K, 3)`` m: with ``formation_phases='factored'``, offsets ``(..., K, 3)`` m (centred) made the
    nearest product array, each of whose factors zeros exactly the eavesdroppers the phase channels give it.

    The least-squares factors ``v_i = (4 / K) sum_k s_ki d_k`` (:func:`factor_signs`, orthogonal columns) drop
    what is not a product array.  The phase channels ``pi a[9 + e]`` give factor i a phase step at
    eavesdropper e, the circular mean of the steps between the K/2 pairs of UAVs that differ in bit i only; a
    step nearer pi than 0 means "factor i zeros her", and the factor moves by the least distance that makes its
    phase ``c_p v_i . g_e`` an odd multiple of pi at each such eavesdropper (wrapped errors, Tikhonov as
    the per-UAV snap's), its phase elsewhere left free.  Each zero is then a zero of the array's
    product structure, as the E-null controller designs it, where the per-UAV snap of ``'every'`` sets the
    phases at the point seen but breaks the product (each UAV takes its own nearest turn) and must also pin
    every factor's phase at the eavesdroppers it does not zero."""
    cfg = config
    signs = factor_signs(cfg.num_uavs)
    factors = (4.0 / cfg.num_uavs) * np.einsum("ki,...kd->...id", signs, offsets)  # (..., n, 3)
    g = _channel_gradients(centre, observed_eves, eavesdropper_copies(observed_eves), cfg)  # (..., E, 3)
    labels = np.pi * actions[..., 9 : 9 + g.shape[-2]]  # (..., K, E)
    steps = []
    for i in range(signs.shape[1]):
        low = np.flatnonzero(signs[:, i] < 0)
        steps.append(np.exp(1j * (labels[..., low + (1 << i), :] - labels[..., low, :])).sum(axis=-2).real)
    zeroing = (np.stack(steps, axis=-2) < 0.0) & np.any(g != 0.0, axis=-1)[..., None, :]  # (..., n, E)
    psi = cfg.phase_constant * np.einsum("...id,...ed->...ie", factors, g)
    residual = np.where(zeroing, _wrap(np.pi - psi) / cfg.phase_constant, 0.0)
    own = np.where(zeroing[..., None], g[..., None, :, :], 0.0)  # (..., n, E, 3): each factor's own constraints
    factors = factors + _least_moves(residual[..., None, :], own)[..., 0, :]
    return np.einsum("ki,...id->...kd", signs, factors)


def eavesdropper_copies(eves: np.ndarray) -> np.ndarray:
    """``(..., E)`` bool: eavesdropper e of ``eves (..., E, 3)`` m stands exactly where an earlier one does (a copy
    of an absent slot, ``SwarmConfig.eavesdropper_counts``); the phase snap ignores a copy's channel."""
    eves = np.asarray(eves)
    same = np.all(eves[..., :, None, :] == eves[..., None, :, :], axis=-1)
    earlier = np.tril(np.ones((eves.shape[-2],) * 2, dtype=bool), -1)
    return np.any(same & earlier, axis=-1)
