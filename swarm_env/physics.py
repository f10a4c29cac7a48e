"""Pure, batched physics of the UAV virtual antenna array (paper Section III).

Every function takes arrays and a :class:`SwarmConfig` and returns arrays; it
holds no state and draws no random numbers.  Leading batch dimensions
broadcast, so one call can evaluate many swarms: ``positions (..., K, 3)``,
``weights (..., K)``, points ``(..., 3)``.  Computation is float64 because the
array phases are sensitive at the centimetre scale (lambda = 12.5 cm at 2.4 GHz).

Conventions: ``theta`` is the polar angle from +z, ``phi`` the azimuth from +x,
so the unit direction is ``(sin t cos p, sin t sin p, cos t)`` as in eq. (1).
Directions are handled as unit vectors, which avoids the singularities of the
angles (an eavesdropper exactly below the array centre is just ``(0, 0, -1)``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm_env.config import SwarmConfig

_TINY = 1e-12


# ----------------------------------------------------------------------------- inputs
def _as_points(name: str, value: np.ndarray, last: int = 3) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim < 1 or arr.shape[-1] != last:
        raise ValueError(f"{name} must have shape (..., {last}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def _as_swarm(positions: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pos = _as_points("positions", positions)
    if pos.ndim < 2:
        raise ValueError(f"positions must have shape (..., K, 3), got {pos.shape}")
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim < 1 or w.shape[-1] != pos.shape[-2]:
        raise ValueError(f"weights must have shape (..., K) with K={pos.shape[-2]} matching positions, got {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError("weights contain NaN or inf")
    if np.any(w < 0.0) or np.any(w > 1.0):
        raise ValueError(f"weights must lie in [0, 1], got min {w.min()} max {w.max()}")
    return pos, w


def _squared_norm(v: np.ndarray) -> np.ndarray:
    """``sum_i v_i^2`` over a short last axis (2 or 3), added in order: the same numbers as
    ``np.add.reduce``, which is five times slower along so short an axis for a large batch."""
    total = v[..., 0] * v[..., 0]
    for i in range(1, v.shape[-1]):
        total = total + v[..., i] * v[..., i]
    return total


def _norm(v: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis: ``np.linalg.norm(v, axis=-1)``'s arithmetic without its overhead."""
    return np.sqrt(_squared_norm(v))


def unit_vector(v: np.ndarray) -> np.ndarray:
    """``v / ||v||`` over the last axis; a zero vector stays zero (no NaN)."""
    v = np.asarray(v, dtype=np.float64)
    norm = np.sqrt(_squared_norm(v))[..., None]
    return v / np.maximum(norm, _TINY)


def spherical_direction(theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Unit vector ``(..., 3)`` for polar angle ``theta`` and azimuth ``phi`` (rad)."""
    theta, phi = np.broadcast_arrays(np.asarray(theta, float), np.asarray(phi, float))
    st = np.sin(theta)
    return np.stack([st * np.cos(phi), st * np.sin(phi), np.cos(theta)], axis=-1)


def array_centre(positions: np.ndarray) -> np.ndarray:
    """q_c ``(..., 3)`` m: geometric centre of the UAV virtual antenna array."""
    return np.mean(np.asarray(positions, dtype=np.float64), axis=-2)


def pairwise_distances(positions: np.ndarray) -> np.ndarray:
    """d_kl ``(..., K, K)`` m between every pair of UAVs."""
    pos = np.asarray(positions, dtype=np.float64)
    # Per axis on (..., K, K) planes: the same sums as over a (..., K, K, 3) difference, 5x faster.
    squared = 0.0
    for axis in range(pos.shape[-1]):
        c = pos[..., axis]
        diff = c[..., :, None] - c[..., None, :]
        squared = squared + diff * diff
    return np.sqrt(squared)


# ----------------------------------------------------------------- array factor, gain
def steering_phases(positions: np.ndarray, steer_direction: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """Psi_k ``(..., K)`` rad, eq. (2): open-loop phase sync towards ``steer_direction``.

    The offset of each UAV from the array centre is compensated so that all
    contributions add in phase in the steering direction.
    """
    offsets = _offsets(np.asarray(positions, dtype=np.float64))
    return -config.phase_constant * np.einsum("...kd,...d->...k", offsets, unit_vector(steer_direction))


def array_factor(
    positions: np.ndarray,
    weights: np.ndarray,
    steer_direction: np.ndarray,
    direction: np.ndarray,
    config: SwarmConfig,
) -> np.ndarray:
    """AF ``(...)`` complex, eq. (1): field of the array towards unit ``direction``.

    ``AF(u) = sum_k I_k exp(j (Psi_k + c_p d_k . u))`` with ``d_k`` the offset
    of UAV k from the centre and Psi_k the steering phase towards ``steer_direction``.
    """
    pos, w = _as_swarm(positions, weights)
    return _array_factor(_offsets(pos), w, unit_vector(steer_direction), unit_vector(direction), config)


def _offsets(pos: np.ndarray) -> np.ndarray:
    return pos - np.mean(pos, axis=-2, keepdims=True)


def _array_factor(offsets, w, steer, direction, config: SwarmConfig) -> np.ndarray:
    phase = config.phase_constant * np.einsum("...kd,...d->...k", offsets, direction - steer)
    return np.sum(w * np.exp(1j * phase), axis=-1)


def _sin_over_x(x: np.ndarray) -> np.ndarray:
    """sin(x)/x with the limit 1 at 0 (np.sinc's pi scaling and checks cost twice as much)."""
    return np.divide(np.sin(x), x, out=np.ones_like(x), where=x != 0.0)


def _sinc_kernel(x: np.ndarray) -> np.ndarray:
    """:func:`_sin_over_x` of a symmetric ``(..., K, K)`` matrix with a zero diagonal: for a large
    batch only the upper triangle is evaluated (sin dominates the step) and mirrored; same numbers."""
    k = x.shape[-1]
    if x.size < 4096 or k < 2:
        return _sin_over_x(x)
    upper, lower = np.triu_indices(k, 1)
    values = _sin_over_x(x[..., upper, lower])
    out = np.ones_like(x)
    out[..., upper, lower] = values
    out[..., lower, upper] = values
    return out


def _radiation_integral(pos, offsets, w, steer, config: SwarmConfig, distances=None) -> np.ndarray:
    psi = -config.phase_constant * np.einsum("...kd,...d->...k", offsets, steer)
    if distances is None and config.pair_kernel == "numba":
        from swarm_env import pair_kernels

        quad = pair_kernels.radiation_quad(pos, w * np.cos(psi), w * np.sin(psi), config.phase_constant)
        return 4.0 * np.pi * np.maximum(quad, 0.0)
    distances = pairwise_distances(pos) if distances is None else distances
    return _radiation_integral_of_phases(psi, w, distances, config)


def _radiation_integral_of_phases(psi, w, distances, config: SwarmConfig) -> np.ndarray:
    """``4 pi Re(a^H S a)``, ``a_k = I_k exp(j psi_k)`` with any sync phases ``psi (..., K)`` rad and
    ``S_kl = sinc(c_p d_kl)`` from the radiating positions' distances ``(..., K, K)`` m: the total power
    point sources radiate, exact at any distance (not a far-field quantity)."""
    kernel = _sinc_kernel(config.phase_constant * distances)
    # Re(a^H S a) with S real symmetric splits into the cos and sin parts of a: one (K, 2) matmul.
    parts = np.stack([w * np.cos(psi), w * np.sin(psi)], axis=-1)
    quad = np.sum(parts * np.matmul(kernel, parts), axis=(-1, -2))
    return 4.0 * np.pi * np.maximum(quad, 0.0)


def radiation_integral(
    positions: np.ndarray, weights: np.ndarray, steer_direction: np.ndarray, config: SwarmConfig
) -> np.ndarray:
    """``(...)``: the closed form of ``int_0^2pi int_0^pi |AF|^2 sin(theta) dtheta dphi``.

    For isotropic elements the integral of ``exp(j c_p (d_k - d_l) . u)`` over
    the sphere is ``4 pi sin(c_p d_kl) / (c_p d_kl)``, so the normaliser of
    eqs. (10)-(11) is ``4 pi sum_kl a_k conj(a_l) sinc(c_p d_kl)`` with
    ``a_k = I_k exp(j Psi_k)``: exact and O(K^2), unlike a grid.
    """
    pos, w = _as_swarm(positions, weights)
    return _radiation_integral(pos, _offsets(pos), w, unit_vector(steer_direction), config)


def radiation_integral_quadrature(
    positions: np.ndarray,
    weights: np.ndarray,
    steer_direction: np.ndarray,
    config: SwarmConfig,
    n_theta: int = 180,
    n_phi: int = 360,
) -> np.ndarray:
    """Reference quadrature of the same integral on an ``n_theta x n_phi`` grid.

    Gauss-Legendre nodes in cos(theta) (which absorbs the sin(theta) Jacobian)
    and a uniform periodic grid in phi.  Only for checking
    :func:`radiation_integral`; it costs O(K n_theta n_phi).
    """
    pos, w = _as_swarm(positions, weights)
    mu, mu_w = np.polynomial.legendre.leggauss(n_theta)
    phi = (np.arange(n_phi) + 0.5) * (2.0 * np.pi / n_phi)
    theta = np.arccos(mu)
    dirs = spherical_direction(theta[:, None], phi[None, :]).reshape(-1, 3)  # (M, 3)
    offsets = pos - array_centre(pos)[..., None, :]
    psi = steering_phases(pos, steer_direction, config)
    phase = config.phase_constant * np.einsum("...kd,md->...mk", offsets, dirs) + psi[..., None, :]
    af = np.sum(w[..., None, :] * np.exp(1j * phase), axis=-1)  # (..., M)
    power = (np.abs(af) ** 2).reshape(af.shape[:-1] + (n_theta, n_phi))
    return np.einsum("...tp,t->...", power, mu_w) * (2.0 * np.pi / n_phi)


def antenna_gain(
    positions: np.ndarray,
    weights: np.ndarray,
    steer_direction: np.ndarray,
    direction: np.ndarray,
    config: SwarmConfig,
) -> np.ndarray:
    """G ``(...)`` linear, eqs. (10)-(11): directivity towards ``direction``.

    ``G = 4 pi |AF(direction)|^2 / int |AF|^2 dOmega``.  With all weights zero
    the array does not radiate and the gain is 0 (not 0/0).
    """
    af = array_factor(positions, weights, steer_direction, direction, config)
    integral = radiation_integral(positions, weights, steer_direction, config)
    power = np.abs(af) ** 2
    radiates = integral > _TINY * np.maximum(power, 1.0)
    return np.where(radiates, 4.0 * np.pi * power / np.where(radiates, integral, 1.0), 0.0)


# ------------------------------------------------------------------------- channel
def los_probability(transmitter: np.ndarray, receiver: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """P^LoS ``(...)``, eq. (3): Al-Hourani model with the elevation xi in degrees."""
    tx, rx = np.asarray(transmitter, float), np.asarray(receiver, float)
    dist = np.maximum(_norm(tx - rx), _TINY)
    sin_elev = np.minimum(np.maximum((tx[..., 2] - rx[..., 2]) / dist, -1.0), 1.0)
    elevation_deg = np.degrees(np.arcsin(sin_elev))
    return 1.0 / (1.0 + config.los_c0 * np.exp(-config.los_c1 * (elevation_deg - config.los_c0)))


def channel_gain(transmitter: np.ndarray, receiver: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """g ``(...)`` linear, eqs. (4)-(6): inverse of the LoS/NLoS-averaged path loss.

    ``1 / ([P_LoS mu_1 + (1 - P_LoS) mu_2] (K_o d)^alpha)`` with mu in linear units.
    """
    tx, rx = np.asarray(transmitter, float), np.asarray(receiver, float)
    dist = np.maximum(_norm(tx - rx), _TINY)
    p_los = los_probability(tx, rx, config)
    excess = p_los * config.excess_loss_los + (1.0 - p_los) * config.excess_loss_nlos
    return 1.0 / (excess * (config.free_space_factor * dist) ** config.path_loss_exponent)


def transmission_rate(
    transmit_power: np.ndarray, channel: np.ndarray, gain: np.ndarray, config: SwarmConfig
) -> np.ndarray:
    """R ``(...)`` bps/Hz, eqs. (7)/(13): ``log2(1 + P_U g G / sigma^2)``."""
    return np.log2(1.0 + np.asarray(transmit_power) * channel * gain / config.noise_power)


@dataclass(frozen=True)
class SecrecyMetrics:
    """Per-slot link figures, each an array shaped like the batch ``(...)``.

    gain_bs, gain_eve: antenna gain G (linear) towards the BS / eavesdropper.
    channel_bs, channel_eve: channel gain g (linear).
    rate_bs, rate_eve: R bps/Hz.  secrecy_rate: R_SE = max(R_bs - R_eve, 0) bps/Hz.
    transmit_power: P_U W.
    With E > 1 eavesdroppers (:func:`swarm_env.links.eavesdroppers_metrics`) rate_eve is the combined leak, gain_eve and
    channel_eve those of the eavesdropper that hears most; rate_eve_each / gain_eve_each ``(..., E)`` are
    each eavesdropper's own figures (``(..., 1)`` for one).
    """

    gain_bs: np.ndarray
    gain_eve: np.ndarray
    channel_bs: np.ndarray
    channel_eve: np.ndarray
    rate_bs: np.ndarray
    rate_eve: np.ndarray
    secrecy_rate: np.ndarray
    transmit_power: np.ndarray
    rate_eve_each: np.ndarray | None = None
    gain_eve_each: np.ndarray | None = None

    def __post_init__(self) -> None:
        # One eavesdropper: her own figures are the figures, with the axis E of length 1.
        if self.rate_eve_each is None:
            object.__setattr__(self, "rate_eve_each", np.asarray(self.rate_eve)[..., None])
        if self.gain_eve_each is None:
            object.__setattr__(self, "gain_eve_each", np.asarray(self.gain_eve)[..., None])


def secrecy_metrics(
    positions: np.ndarray,
    weights: np.ndarray,
    eve_position: np.ndarray,
    config: SwarmConfig,
    distances: np.ndarray | None = None,
) -> SecrecyMetrics:
    """Gains, rates and secrecy rate of the array for one slot under the paper's far-field model (eqs. (1)-(13)).

    positions ``(..., K, 3)`` m, weights ``(..., K)`` in [0, 1] (the excitation
    current weights I_k), eve_position ``(..., 3)`` m.  The beam is steered at
    the base station from the array centre; the eavesdropper sees the same
    beam from its own direction.  ``distances`` optionally passes
    :func:`pairwise_distances` of ``positions`` when the caller has them already.
    ``config.propagation = 'spherical'`` and position / phase errors are :mod:`swarm_env.propagation`'s;
    :func:`swarm_env.links.secrecy_metrics` takes every model (this module does not know the others exist).
    """
    if config.propagation != "far_field":
        raise ValueError(
            f"physics.secrecy_metrics is the far-field model; config.propagation="
            f"{config.propagation!r} needs swarm_env.links.secrecy_metrics"
        )
    pos, w = _as_swarm(positions, weights)
    return far_field_metrics(pos, w, _as_points("eve_position", eve_position), config, distances)


def far_field_metrics(
    pos: np.ndarray, w: np.ndarray, eve: np.ndarray, config: SwarmConfig, distances: np.ndarray | None = None
) -> SecrecyMetrics:
    """:func:`secrecy_metrics` on float64 inputs already checked (the env's step validates its
    actions once; checking every slot's own state again costs a third of a small step)."""
    bs = np.asarray(config.bs_position, dtype=np.float64)
    centre = np.mean(pos, axis=-2)
    to_bs = unit_vector(bs - centre)
    to_eve = unit_vector(eve - centre)
    if distances is None and config.pair_kernel == "numba" and to_eve.shape == centre.shape:
        # the integral and |AF|^2 at Eve in one compiled pass (an array seen by several eavesdroppers at once,
        # to_eve (..., E, 3), takes the path below: its pair terms once, not E times)
        from swarm_env import pair_kernels

        quad, power_eve = pair_kernels.beam_terms(pos, w, to_bs, to_eve, config.phase_constant)
        integral = 4.0 * np.pi * np.maximum(quad, 0.0)
    else:
        offsets = pos - centre[..., None, :]
        integral = _radiation_integral(pos, offsets, w, to_bs, config, distances)
        power_eve = np.abs(_array_factor(offsets, w, to_bs, to_eve, config)) ** 2
    # Towards the steering direction every phase cancels: AF = sum_k I_k exactly.
    total_weight = np.add.reduce(w, axis=-1)
    return link_figures(
        total_weight**2,
        power_eve,
        integral,
        centre,
        eve,
        total_weight,
        config,
        np.broadcast_shapes(pos.shape[:-2], w.shape[:-1], eve.shape[:-1]),
    )


def link_figures(
    power_bs: np.ndarray,
    power_eve: np.ndarray,
    integral: np.ndarray,
    centre: np.ndarray,
    eve: np.ndarray,
    total_weight: np.ndarray,
    config: SwarmConfig,
    shape: tuple[int, ...],
) -> SecrecyMetrics:
    """The slot's :class:`SecrecyMetrics` from the array's ``|F|^2`` at the BS and at the eavesdropper and the
    radiation integral (the gains ``G = 4 pi |F|^2 / integral``, eqs. (10)-(11); 0 when nothing radiates),
    the array centre ``(..., 3)`` m (the channels are the centre's, eqs. (3)-(6)), the eavesdropper ``(..., 3)``
    m and ``sum_k I_k`` (the transmit power P_U = P_max sum_k I_k): eqs. (7), (13) and R_SE, every field
    broadcast to ``shape``."""
    radiates = integral > _TINY
    scale = np.where(radiates, 4.0 * np.pi / np.where(radiates, integral, 1.0), 0.0)
    gain_bs = scale * power_bs
    gain_eve = scale * power_eve
    bs = np.asarray(config.bs_position, dtype=np.float64)
    channel_bs = channel_gain(centre, bs, config)
    channel_eve = channel_gain(centre, eve, config)
    power = config.max_transmit_power * total_weight
    rate_bs = transmission_rate(power, channel_bs, gain_bs, config)
    rate_eve = transmission_rate(power, channel_eve, gain_eve, config)
    fields = dict(
        gain_bs=gain_bs,
        gain_eve=gain_eve,
        channel_bs=channel_bs,
        channel_eve=channel_eve,
        rate_bs=rate_bs,
        rate_eve=rate_eve,
        secrecy_rate=np.maximum(rate_bs - rate_eve, 0.0),
        transmit_power=power,
    )
    return SecrecyMetrics(**{k: v if np.shape(v) == shape else np.broadcast_to(v, shape) for k, v in fields.items()})


def secrecy_rate_upper_bound(positions: np.ndarray, weights: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """``(...)`` bps/Hz: log2(1 + P_U g_bs K / sigma^2), a perfect null at the
    eavesdropper and full directivity K at the BS.  Directivity K is the maximum for spacings
    >> lambda; at D_min = 4 lambda the sinc couplings of the radiation integral can lift the BS
    gain a little above K (the per-step optimiser measured up to 0.1 % above this bound), and
    by at most a factor 1 / (1 - (K - 1) / (c_p D_min)) (Gershgorin, ``|sin x / x| <= 1 / x``)."""
    pos, w = _as_swarm(positions, weights)
    bs = np.asarray(config.bs_position, dtype=np.float64)
    power = config.max_transmit_power * np.sum(w, axis=-1)
    g = channel_gain(array_centre(pos), bs, config)
    return transmission_rate(power, g, float(pos.shape[-2]), config)


# -------------------------------------------------------------------------- energy
def flight_power(velocities: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """P ``(..., K)`` W, eqs. (14)-(16): level-flight plus climb power per UAV.

    velocities ``(..., K, 3)`` m/s.  Descent is unpowered (eq. (16)).
    """
    return _flight_power(_as_points("velocities", velocities), config)


def _flight_power(vel: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """:func:`flight_power` of float64 velocities already checked."""
    v2 = _squared_norm(vel[..., :2])
    x = v2 / (2.0 * config.rotor_induced_velocity**2)
    # sqrt(1 + x^2) - x written as 1 / (sqrt(1 + x^2) + x): no cancellation at high speed.
    induced = config.induced_power * np.sqrt(1.0 / (np.sqrt(1.0 + x * x) + x))
    profile = config.profile_power * (1.0 + 3.0 * v2 / config.tip_speed**2)
    parasite = (
        0.5 * config.fuselage_drag_ratio * config.air_density * config.rotor_solidity * config.rotor_disc_area * v2**1.5
    )
    climb = config.uav_weight * np.maximum(vel[..., 2], 0.0)
    return induced + profile + parasite + climb


def flight_energy(velocities: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """E ``(...)`` J for one slot, eq. (17): sum over UAVs of delta_t * power."""
    return config.slot_duration * np.sum(flight_power(velocities, config), axis=-1)


__all__ = [
    "SecrecyMetrics",
    "antenna_gain",
    "array_centre",
    "array_factor",
    "channel_gain",
    "far_field_metrics",
    "flight_energy",
    "flight_power",
    "link_figures",
    "los_probability",
    "pairwise_distances",
    "radiation_integral",
    "radiation_integral_quadrature",
    "secrecy_metrics",
    "secrecy_rate_upper_bound",
    "spherical_direction",
    "steering_phases",
    "transmission_rate",
    "unit_vector",
]
