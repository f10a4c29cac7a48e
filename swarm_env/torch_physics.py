"""A differentiable torch twin of :mod:`swarm_env.physics` (secrecy rate and flight power).

Same equations, batched over leading dimensions, float64 by default, real
arithmetic (cos / sin instead of complex exponentials) so autograd is plain.
It is checked against the numpy physics (tests/test_optimizer.py), not the
other way round, and exists for the per-step optimiser: gradient ascent needs
d(secrecy rate)/d(positions, weights).
"""

from __future__ import annotations

import torch

from swarm_env.phase_snap import MIN_PHASE_GRADIENT
from swarm_env.slot import FINE_OFFSET_M

_TINY = 1e-12


def velocity_move(positions: torch.Tensor, actions: torch.Tensor, cfg) -> tuple[torch.Tensor, torch.Tensor]:
    """The velocity-mode move of :func:`swarm_env.slot.velocity_move`, differentiable:
    ``positions (..., K, 3)`` m, ``actions (..., K, 4)`` -> (new positions clipped to the area,
    ``(..., K)`` m by which the unclipped move left the area, the hinge the surrogates penalise)."""
    scale = torch.tensor(
        [cfg.max_speed_horizontal, cfg.max_speed_horizontal, cfg.max_speed_vertical], dtype=actions.dtype
    )
    velocity = actions[..., :3] * scale
    # sqrt(. + tiny): the norm's gradient is undefined at exactly zero velocity.
    horizontal = torch.sqrt((velocity[..., :2] ** 2).sum(-1, keepdim=True) + 1e-12)
    shrink = torch.clamp(cfg.max_speed_horizontal / horizontal, max=1.0)
    velocity = torch.cat([velocity[..., :2] * shrink, velocity[..., 2:]], dim=-1)
    desired = positions + velocity * cfg.slot_duration
    low, high = (torch.tensor(b, dtype=actions.dtype) for b in cfg.uav_bounds)
    new = torch.maximum(torch.minimum(desired, high), low)
    outside = (torch.relu(desired - high) + torch.relu(low - desired)).sum(-1)
    return new, outside


def formation_move(
    positions: torch.Tensor, actions: torch.Tensor, observed_eve: torch.Tensor, cfg, excursion: bool = False
) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """The formation-mode move of :func:`swarm_env.slot.formation_move`, differentiable (the coarse snap is a
    switch, not a gradient path): ``positions (..., K, 3)``
    m, ``actions (..., K, 11)``, ``observed_eve (..., 3)`` m -> new positions ``(..., K, 3)`` m (the rigid shift
    back inside the area and the speed limits as in numpy; a formation wider than the area is clipped).
    Away from the phase wrap (``|phi - psi - theta| < pi``) and the limits it is smooth in every channel.
    ``excursion=True`` also returns ``(..., K)`` m by which each commanded position lay outside the area (what
    the env flags as out-of-area, :func:`swarm_env.slot.formation_move`), the hinge a model penalises."""
    if cfg.propagation != "far_field":
        raise ValueError(
            "torch_physics.formation_move mirrors the far-field phase channel only, got "
            f"propagation={cfg.propagation!r}"
        )
    if cfg.formation_phases == "factored" or (cfg.formation_phases != "first" and cfg.num_eavesdroppers > 1):
        raise ValueError(
            "torch_physics.formation_move mirrors formation_phases='first' only, got "
            f"formation_phases={cfg.formation_phases!r} with {cfg.num_eavesdroppers} eavesdroppers"
        )
    dt = actions.dtype
    scale = torch.tensor([cfg.max_speed_horizontal, cfg.max_speed_horizontal, cfg.max_speed_vertical], dtype=dt)
    velocity = actions[..., :3].mean(dim=-2) * scale
    horizontal = torch.sqrt((velocity[..., :2] ** 2).sum(-1, keepdim=True) + 1e-12)
    velocity = torch.cat(
        [velocity[..., :2] * torch.clamp(cfg.max_speed_horizontal / horizontal, max=1.0), velocity[..., 2:]], dim=-1
    )
    now = positions.mean(dim=-2)
    centre = now + velocity * cfg.slot_duration
    low, high = (torch.tensor(b, dtype=dt) for b in cfg.uav_bounds)
    current = positions - now.unsqueeze(-2)
    if cfg.formation_offsets == "relative":
        offsets = current + actions[..., 3:6] * cfg.formation_offset_step + actions[..., 6:9] * FINE_OFFSET_M
    else:
        coarse = actions[..., 3:6] * (high - low)
        offsets = torch.where(
            torch.abs(coarse - current) < FINE_OFFSET_M, current + actions[..., 6:9] * FINE_OFFSET_M, coarse
        )
    offsets = offsets - offsets.mean(dim=-2, keepdim=True)
    bs = torch.tensor(cfg.bs_position, dtype=dt)
    g = _unit(observed_eve - centre) - _unit(bs - centre)
    g_norm = torch.sqrt((g * g).sum(-1) + 1e-24)
    cp = cfg.phase_constant
    psi = cp * torch.einsum("...kd,...d->...k", offsets, g)
    error = torch.pi * actions[..., 9] - psi
    theta = torch.atan2(torch.sin(error).sum(-1), torch.cos(error).sum(-1)).unsqueeze(-1)
    wrapped = torch.remainder(error - theta + torch.pi, 2.0 * torch.pi) - torch.pi
    shift = wrapped / (cp * torch.clamp(g_norm, min=MIN_PHASE_GRADIENT).unsqueeze(-1))
    shift = shift - shift.mean(dim=-1, keepdim=True)
    g_unit = g / torch.clamp(g_norm, min=1e-12).unsqueeze(-1)
    target = centre.unsqueeze(-2) + offsets + shift.unsqueeze(-1) * g_unit.unsqueeze(-2)
    outside = (torch.relu(low - target) + torch.relu(target - high)).sum(-1)
    lo, hi = target.amin(dim=-2, keepdim=True), target.amax(dim=-2, keepdim=True)
    target = target + torch.relu(low - lo) - torch.relu(hi - high)
    target = torch.maximum(torch.minimum(target, high), low)
    move = target - positions
    reach = cfg.max_speed_horizontal * cfg.slot_duration
    norm = torch.sqrt((move[..., :2] ** 2).sum(-1, keepdim=True) + 1e-24)
    vertical = cfg.max_speed_vertical * cfg.slot_duration
    move = torch.cat(
        [move[..., :2] * torch.clamp(reach / norm, max=1.0), torch.clamp(move[..., 2:], -vertical, vertical)], dim=-1
    )
    return (positions + move, outside) if excursion else positions + move


def _unit(v: torch.Tensor) -> torch.Tensor:
    return v / torch.clamp(torch.linalg.vector_norm(v, dim=-1, keepdim=True), min=_TINY)


def _channel_gain(tx: torch.Tensor, rx: torch.Tensor, cfg) -> torch.Tensor:
    dist = torch.clamp(torch.linalg.vector_norm(tx - rx, dim=-1), min=_TINY)
    sin_elev = torch.clamp((tx[..., 2] - rx[..., 2]) / dist, -1.0, 1.0)
    elevation_deg = torch.rad2deg(torch.asin(sin_elev))
    p_los = 1.0 / (1.0 + cfg.los_c0 * torch.exp(-cfg.los_c1 * (elevation_deg - cfg.los_c0)))
    excess = p_los * cfg.excess_loss_los + (1.0 - p_los) * cfg.excess_loss_nlos
    return 1.0 / (excess * (cfg.free_space_factor * dist) ** cfg.path_loss_exponent)


def rates(positions: torch.Tensor, weights: torch.Tensor, eve: torch.Tensor, cfg) -> tuple[torch.Tensor, torch.Tensor]:
    """``(R_bs, R_eve)`` bps/Hz, each ``(...)``; positions ``(..., K, 3)`` m, weights ``(..., K)``, eve ``(..., 3)`` m.

    Differentiable twin of ``swarm_env.physics.secrecy_metrics`` (rate_bs, rate_eve).
    """
    bs = torch.as_tensor(cfg.bs_position, dtype=positions.dtype, device=positions.device)
    centre = positions.mean(dim=-2)
    offsets = positions - centre.unsqueeze(-2)
    to_bs, to_eve = _unit(bs - centre), _unit(eve - centre)
    cp = cfg.phase_constant
    psi = -cp * torch.einsum("...kd,...d->...k", offsets, to_bs)
    diff = positions.unsqueeze(-2) - positions.unsqueeze(-3)
    # sqrt has an infinite derivative at 0 and sin(x) / x is 0 / 0 there: the diagonal (k = l) and two UAVs at one
    # point (a collision) both take the limit 1 without computing either.
    d2 = (diff * diff).sum(-1)
    eye = torch.eye(positions.shape[-2], dtype=torch.bool, device=positions.device)
    at_one_point = eye | (d2 == 0.0)
    x = cp * torch.sqrt(torch.where(at_one_point, torch.ones_like(d2), d2))
    kernel = torch.where(at_one_point, torch.ones_like(x), torch.sin(x) / x)
    a_cos, a_sin = weights * torch.cos(psi), weights * torch.sin(psi)
    integral = torch.einsum("...k,...kl,...l->...", a_cos, kernel, a_cos) + torch.einsum(
        "...k,...kl,...l->...", a_sin, kernel, a_sin
    )
    integral = torch.clamp(integral, min=_TINY)
    phase = cp * torch.einsum("...kd,...d->...k", offsets, to_eve - to_bs)
    af_eve2 = (weights * torch.cos(phase)).sum(-1) ** 2 + (weights * torch.sin(phase)).sum(-1) ** 2
    gain_bs = weights.sum(-1) ** 2 / integral  # 4 pi |AF|^2 / (4 pi * integral / 4 pi)
    gain_eve = af_eve2 / integral
    power = cfg.max_transmit_power * weights.sum(-1)
    snr = power / cfg.noise_power
    r_bs = torch.log2(1.0 + snr * _channel_gain(centre, bs, cfg) * gain_bs)
    r_eve = torch.log2(1.0 + snr * _channel_gain(centre, eve, cfg) * gain_eve)
    return r_bs, r_eve


def flight_power(velocities: torch.Tensor, cfg) -> torch.Tensor:
    """``(..., K)`` W, eqs. (14)-(16); twin of ``swarm_env.physics.flight_power``."""
    v2 = (velocities[..., :2] ** 2).sum(-1)
    x = v2 / (2.0 * cfg.rotor_induced_velocity**2)
    induced = cfg.induced_power * torch.sqrt(1.0 / (torch.sqrt(1.0 + x * x) + x))
    profile = cfg.profile_power * (1.0 + 3.0 * v2 / cfg.tip_speed**2)
    parasite = (
        0.5
        * cfg.fuselage_drag_ratio
        * cfg.air_density
        * cfg.rotor_solidity
        * cfg.rotor_disc_area
        * torch.clamp(v2, min=_TINY) ** 1.5
    )
    climb = cfg.uav_weight * torch.clamp(velocities[..., 2], min=0.0)
    return induced + profile + parasite + climb


__all__ = ["flight_power", "formation_move", "rates", "velocity_move"]
