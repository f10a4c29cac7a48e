"""Beyond the far-field array factor: exact spherical-wave propagation and imperfect swarms.

Pure, batched numpy like :mod:`swarm_env.physics` (``positions (..., K, 3)`` m, ``weights (..., K)``,
a receiver ``(..., 3)`` m), used by :func:`swarm_env.links.secrecy_metrics` whenever
``SwarmConfig.propagation = 'spherical'`` or a position or phase error is given.

The model.  UAV k believes it is at ``q_k`` (its nominal position: what it observes, what it flies, what
its synchronisation uses) and radiates from ``p_k = q_k + e_k`` (``e_k`` the position error).  Its
excitation is ``a_k = I_k exp(j psi_k)`` with the sync phase

- far field (eq. (2)): ``psi_k = -c_p (q_k - q_c) . u_B + eps_k``;
- spherical: ``psi_k = c_p (|q_k - w_B| - |q_c - w_B|) + eps_k`` (it compensates its own exact path to
  the BS),

``q_c`` the nominal array centre, ``u_B`` the unit direction from it to the BS, ``eps_k`` the phase
error.  The field at a receiver ``x`` (distance ``d_x = |q_c - x|`` from the centre, direction ``u_x``) is

- far field: ``F(x) = sum_k a_k exp(j c_p (p_k - q_c) . u_x)`` (eq. (1) with radiating offsets);
- spherical: ``F(x) = sum_k a_k (d_x / r_kx)^(alpha / 2) exp(-j c_p (r_kx - d_x))``, ``r_kx = |p_k - x|``
  (each contribution's own phase delay and path-loss amplitude relative to the centre's).

The gain is ``G(x) = 4 pi |F(x)|^2 / P_rad`` with ``P_rad = 4 pi sum_kl a_k conj(a_l) sinc(c_p |p_k - p_l|)``,
the total power the point sources radiate (exact at any distance), and the rates use the centre's channel
``g(q_c, x)`` as in eqs. (7)/(13).  As every distance grows, ``r_kx - d_x -> -(q_k - q_c) . u_x`` and
``d_x / r_kx -> 1``, so the spherical model tends to the far-field one (tested).
"""

from __future__ import annotations

import numpy as np

from swarm_env.config import SwarmConfig
from swarm_env.physics import (
    SecrecyMetrics,
    _norm,
    _radiation_integral_of_phases,
    link_figures,
    pairwise_distances,
    steering_phases,
    unit_vector,
)


def fraunhofer_distance(positions: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """``(...)`` m: ``2 D^2 / lambda`` with D the array's largest extent (its largest pairwise distance),
    beyond which the far-field array factor holds."""
    extent = pairwise_distances(positions).max(axis=(-1, -2))
    return 2.0 * extent**2 / config.wavelength


def sync_phases(positions: np.ndarray, config: SwarmConfig, phase_error: np.ndarray | None = None) -> np.ndarray:
    """psi_k ``(..., K)`` rad: each UAV's open-loop synchronisation towards the BS from its nominal
    ``positions`` (``config.propagation`` picks eq. (2) or the exact path length), plus ``phase_error``."""
    pos = np.asarray(positions, dtype=np.float64)
    bs = np.asarray(config.bs_position, dtype=np.float64)
    centre = pos.mean(axis=-2)
    if config.propagation == "spherical":
        psi = config.phase_constant * (_norm(pos - bs) - _norm(centre - bs)[..., None])
    else:
        psi = steering_phases(pos, bs - centre, config)
    return psi if phase_error is None else psi + phase_error


def received_field(
    centre: np.ndarray,
    radiating: np.ndarray,
    weights: np.ndarray,
    psi: np.ndarray,
    receiver: np.ndarray,
    config: SwarmConfig,
) -> np.ndarray:
    """F(x) ``(...)`` complex: the array's field at ``receiver (..., 3)`` m (see the module docstring), UAVs
    radiating from ``radiating (..., K, 3)`` m with sync phases ``psi (..., K)``; ``centre (..., 3)`` m is the
    nominal array centre (the phase and distance reference)."""
    centre = np.asarray(centre, dtype=np.float64)
    rx = np.asarray(receiver, dtype=np.float64)
    if config.propagation == "spherical":
        d_centre = _norm(centre - rx)[..., None]
        d_uav = _norm(radiating - rx[..., None, :])
        amplitude = (d_centre / d_uav) ** (0.5 * config.path_loss_exponent)
        phase = psi - config.phase_constant * (d_uav - d_centre)
        return np.sum(weights * amplitude * np.exp(1j * phase), axis=-1)
    direction = unit_vector(rx - centre)
    phase = psi + config.phase_constant * np.einsum("...kd,...d->...k", radiating - centre[..., None, :], direction)
    return np.sum(weights * np.exp(1j * phase), axis=-1)


def link_metrics(
    positions: np.ndarray,
    weights: np.ndarray,
    eve_position: np.ndarray,
    config: SwarmConfig,
    position_error: np.ndarray | None = None,
    phase_error: np.ndarray | None = None,
) -> SecrecyMetrics:
    """:class:`swarm_env.physics.SecrecyMetrics` under ``config.propagation`` with the UAVs at nominal
    ``positions (..., K, 3)`` m radiating from ``positions + position_error`` and sync phases off by
    ``phase_error (..., K)`` rad (either None: none).  Checked float64 inputs (called by
    :func:`swarm_env.links.secrecy_metrics`)."""
    nominal = np.asarray(positions, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    radiating = nominal if position_error is None else nominal + position_error
    bs = np.asarray(config.bs_position, dtype=np.float64)
    eve = np.asarray(eve_position, dtype=np.float64)
    centre = nominal.mean(axis=-2)
    psi = sync_phases(nominal, config, phase_error)
    integral = _radiation_integral_of_phases(psi, w, pairwise_distances(radiating), config)
    power_bs = np.abs(received_field(centre, radiating, w, psi, bs, config)) ** 2
    power_eve = np.abs(received_field(centre, radiating, w, psi, eve, config)) ** 2
    return link_figures(
        power_bs,
        power_eve,
        integral,
        centre,
        eve,
        np.sum(w, axis=-1),
        config,
        np.broadcast_shapes(nominal.shape[:-2], w.shape[:-1], eve.shape[:-1]),
    )


__all__ = ["fraunhofer_distance", "link_metrics", "received_field", "sync_phases"]
