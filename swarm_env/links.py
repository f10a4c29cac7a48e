"""The slot's link figures under every model the package has: the dispatch between the paper's far-field
physics (:mod:`swarm_env.physics`) and exact spherical propagation with position / phase errors
(:mod:`swarm_env.propagation`), and the combination of several eavesdroppers.

It sits above both (they do not know of each other's existence or of this module); pure, batched numpy like
them: ``positions (..., K, 3)`` m, ``weights (..., K)``, points ``(..., 3)`` m.
"""

from __future__ import annotations

import numpy as np

from swarm_env.config import SwarmConfig
from swarm_env.physics import (
    SecrecyMetrics,
    _as_points,
    _as_swarm,
    channel_gain,
    far_field_metrics,
    transmission_rate,
)
from swarm_env.propagation import link_metrics


def secrecy_metrics(
    positions: np.ndarray,
    weights: np.ndarray,
    eve_position: np.ndarray,
    config: SwarmConfig,
    distances: np.ndarray | None = None,
    position_error: np.ndarray | None = None,
    phase_error: np.ndarray | None = None,
) -> SecrecyMetrics:
    """Gains, rates and secrecy rate of one slot (eqs. (1)-(13)) under ``config.propagation``.

    As :func:`swarm_env.physics.secrecy_metrics`, plus ``config.propagation = 'spherical'`` (exact path
    lengths), ``position_error (..., K, 3)`` m (moves where each UAV radiates from; its sync still uses
    ``positions``) and ``phase_error (..., K)`` rad (added to each UAV's sync phase).
    """
    pos, w = _as_swarm(positions, weights)
    eve = _as_points("eve_position", eve_position)
    if position_error is not None:
        position_error = _as_points("position_error", position_error)
    if phase_error is not None:
        phase_error = np.asarray(phase_error, dtype=np.float64)
        if not np.all(np.isfinite(phase_error)):
            raise ValueError("phase_error contains NaN or inf")
    return checked_metrics(pos, w, eve, config, distances, position_error, phase_error)


def checked_metrics(
    pos: np.ndarray,
    w: np.ndarray,
    eve: np.ndarray,
    config: SwarmConfig,
    distances: np.ndarray | None = None,
    position_error: np.ndarray | None = None,
    phase_error: np.ndarray | None = None,
) -> SecrecyMetrics:
    """:func:`secrecy_metrics` on float64 inputs already checked: the far-field model where it applies,
    :func:`swarm_env.propagation.link_metrics` for spherical propagation or an error."""
    if config.propagation != "far_field" or position_error is not None or phase_error is not None:
        return link_metrics(pos, w, eve, config, position_error, phase_error)
    return far_field_metrics(pos, w, eve, config, distances)


def eavesdroppers_metrics(
    pos: np.ndarray,
    w: np.ndarray,
    eves: np.ndarray,
    config: SwarmConfig,
    position_error: np.ndarray | None = None,
    phase_error: np.ndarray | None = None,
) -> SecrecyMetrics:
    """The slot's figures against E eavesdroppers at ``eves (..., E, 3)`` m (checked float64 inputs; the
    swarm ``pos (..., K, 3)``, ``w (..., K)``).  ``config.eavesdropper_combining``: 'strongest' (each
    decodes alone; the secrecy rate is against the best of them, ``R_SE = [R_bs - max_e R_e]^+``, which
    equals ``min_e`` of the single-eavesdropper secrecy rates) or 'colluding' (they add their SNRs, as
    maximal-ratio combining of their signals would: ``R_eve = log2(1 + sum_e (2^{R_e} - 1))``)."""
    errors = {}
    if position_error is not None:
        errors["position_error"] = position_error[..., None, :, :]
    if phase_error is not None:
        errors["phase_error"] = phase_error[..., None, :]
    each = checked_metrics(pos[..., None, :, :], w[..., None, :], eves, config, None, **errors)
    if config.eavesdropper_combining == "colluding":
        rate_eve = np.log2(1.0 + np.sum(np.exp2(each.rate_eve) - 1.0, axis=-1))
    else:
        rate_eve = np.max(each.rate_eve, axis=-1)
    loudest = np.argmax(each.rate_eve, axis=-1)[..., None]
    rate_bs = each.rate_bs[..., 0]
    return SecrecyMetrics(
        gain_bs=each.gain_bs[..., 0],
        gain_eve=np.take_along_axis(each.gain_eve, loudest, -1)[..., 0],
        channel_bs=each.channel_bs[..., 0],
        channel_eve=np.take_along_axis(each.channel_eve, loudest, -1)[..., 0],
        rate_bs=rate_bs,
        rate_eve=rate_eve,
        secrecy_rate=np.maximum(rate_bs - rate_eve, 0.0),
        transmit_power=each.transmit_power[..., 0],
        rate_eve_each=each.rate_eve,
        gain_eve_each=each.gain_eve,
    )


def target_index(positions: np.ndarray, eve_positions: np.ndarray, config: SwarmConfig) -> int:
    """Of ``eve_positions (E, 3)`` m, the index of the eavesdropper with the largest channel gain from the
    centre of ``positions (K, 3)`` m."""
    eves = np.asarray(eve_positions, dtype=np.float64)
    centre = np.broadcast_to(np.mean(np.asarray(positions, dtype=np.float64), axis=0), eves.shape)
    return int(np.argmax(channel_gain(centre, eves, config)))


def phase_error_variance(config: SwarmConfig) -> float:
    """rad^2: the variance ``s^2`` of each UAV's phase error at the BS under ``config``'s imperfections: its sync
    error ``phase_error_std_rad`` plus its position error of ``position_error_std_m`` per axis seen along the
    BS direction, ``c_p e . u_B`` (far field)."""
    return (config.phase_constant * config.position_error_std_m) ** 2 + config.phase_error_std_rad**2


def expected_directivity(num_uavs: int, config: SwarmConfig) -> float:
    """The largest expected BS directivity ``K e^{-s^2} + 1 - e^{-s^2}`` of ``num_uavs`` UAVs under ``config``'s
    errors (equal weights, uncoupled radiated power; ``s^2``: :func:`phase_error_variance`); ``K`` without them."""
    coherent = float(np.exp(-phase_error_variance(config)))
    return num_uavs * coherent + (1.0 - coherent)


def expected_secrecy_rate_upper_bound(positions: np.ndarray, weights: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """``(...)`` bps/Hz: an upper bound on the expected secrecy rate of a slot flown at ``positions (..., K, 3)`` m
    with ``weights (..., K)`` under ``config``'s position and phase errors.

    ``E[R_SE] <= E[R_bs] <= log2(1 + P_U g_bs E[G_bs] / sigma^2)`` (a perfect null on every eavesdropper, then
    Jensen: ``log2(1 + x)`` is concave), and with independent Gaussian phase errors of variance ``s^2``
    (:func:`phase_error_variance`) the BS field's expected power is ``(sum I)^2 e^{-s^2} + sum I^2 (1 - e^{-s^2})``
    (tested against sampled errors), so the BS directivity is at most ``K e^{-s^2} + 1 - e^{-s^2}`` (equal
    weights; ``K`` without errors: :func:`swarm_env.physics.secrecy_rate_upper_bound`, which this equals at
    zero error).  As that bound, it takes the radiated power as uncoupled (the sinc couplings at ``D_min = 4
    lambda`` lift the BS gain by at most 0.1 % in every measurement); it is the far-field model's.
    """
    pos, w = _as_swarm(positions, weights)
    directivity = expected_directivity(pos.shape[-2], config)
    bs = np.asarray(config.bs_position, dtype=np.float64)
    power = config.max_transmit_power * np.sum(w, axis=-1)
    return transmission_rate(power, channel_gain(np.mean(pos, axis=-2), bs, config), directivity, config)


def secrecy_bound_in_area(config: SwarmConfig, points_per_axis: int = 9) -> float:
    """bps/Hz: :func:`expected_secrecy_rate_upper_bound` at the best place of the UAV area for any policy (every
    weight 1, the array centre on a ``points_per_axis``-point grid of the area, faces included, the best BS
    channel taken): what the physics allows a slot under ``config``'s imperfections, whatever the formation."""
    low, high = (np.asarray(b, dtype=np.float64) for b in config.uav_bounds)
    axes = [np.linspace(lo, hi, points_per_axis) for lo, hi in zip(low, high)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 1, 3)
    k = config.num_uavs
    return float(np.max(expected_secrecy_rate_upper_bound(centres + np.zeros((1, k, 3)), np.ones((1, k)), config)))


__all__ = [
    "checked_metrics",
    "eavesdroppers_metrics",
    "expected_directivity",
    "expected_secrecy_rate_upper_bound",
    "phase_error_variance",
    "secrecy_bound_in_area",
    "secrecy_metrics",
    "target_index",
]
