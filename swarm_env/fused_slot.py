"""Everything a slot produces after the move, as one loop compiled by numba (``SwarmConfig(pair_kernel="numba")`` in
the paper's world: far-field propagation, one eavesdropper, no position or phase errors, no difference rewards).

:func:`swarm_env.slot.slot_outcome` is the reference.  After its move it makes about 250 numpy calls on arrays of
K to K^2 numbers, each a microsecond or more of dispatch: at K = 8 and one env that dispatch, not arithmetic, is
most of the step.  This loop computes, per batch entry and in the reference's order of operations, the collision
count, the radiation integral and the array factor at the eavesdropper (:func:`swarm_env.pair_kernels.beam_terms`'s
arithmetic), the link figures of eqs. (3)-(13), the flight energy of eqs. (14)-(17), the penalties and the team
reward of eq. (20).  Where it adds otherwise than numpy (the pair sum, ``|AF|^2`` as ``Re^2 + Im^2``) the figures
agree to rounding (tests/test_pair_kernels.py: 1e-12).
"""

from __future__ import annotations

import functools

import numpy as np

from swarm_env.pair_kernels import _need, numba

if numba is not None:
    from swarm_env.move_kernels import _pairwise_sum
    from swarm_env.pair_kernels import _count_close, _quad_row, _steered_parts

    @numba.njit(cache=True)
    def _after_move(old, new, w, eve, out_of_area, speed_excess, bs, p):  # pragma: no cover - compiled
        # p: the config's constants (see _constants); every expression below mirrors its numpy counterpart's order
        dt, cp, threshold, tiny = p[0], p[1], p[2], p[3]
        c0, c1, mu1, mu2, k_o, alpha, p_max, noise = p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11]
        two_vi2, p_i, p_0, u_tip2, parasite_c, weight = p[12], p[13], p[14], p[15], p[16], p[17]
        pen_c, pen_o, pen_s, w_energy, e_scale, w_secrecy = p[18], p[19], p[20], p[21], p[22], p[23]
        b_count, k_count = w.shape
        metrics = np.empty((8, b_count))  # gain_bs, gain_eve, channel_bs, channel_eve, rate_bs, rate_eve, R_SE, P_U
        energy, collisions = np.empty((b_count, k_count)), np.empty((b_count, k_count))
        penalty, rewards = np.empty((b_count, k_count)), np.empty((b_count, k_count))
        team = np.empty(b_count)
        xs, ys, zs, cw, sw = (
            np.empty(k_count),
            np.empty(k_count),
            np.empty(k_count),
            np.empty(k_count),
            np.empty(k_count),
        )
        terms, args, close = np.empty(k_count), np.empty(k_count), np.empty(k_count)
        centre, to_bs, to_eve, point = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
        for b in range(b_count):
            for k in range(k_count):
                xs[k], ys[k], zs[k] = new[b, k, 0], new[b, k, 1], new[b, k, 2]
                collisions[b, k] = 0.0
            _count_close(xs, ys, zs, threshold, close, collisions[b])
            for d in range(3):  # physics.far_field_metrics
                centre[d] = new[b, 0, d]
                for k in range(1, k_count):
                    centre[d] += new[b, k, d]
                centre[d] = centre[d] / k_count
            for d in range(3):
                to_bs[d], to_eve[d] = bs[d] - centre[d], eve[b, d] - centre[d]
            n_bs = max(np.sqrt(to_bs[0] * to_bs[0] + to_bs[1] * to_bs[1] + to_bs[2] * to_bs[2]), tiny)
            n_eve = max(np.sqrt(to_eve[0] * to_eve[0] + to_eve[1] * to_eve[1] + to_eve[2] * to_eve[2]), tiny)
            for d in range(3):
                to_bs[d], to_eve[d] = to_bs[d] / n_bs, to_eve[d] / n_eve
            re, im = _steered_parts(xs, ys, zs, centre, w[b], to_bs, to_eve, cp, cw, sw)
            integral = 4.0 * np.pi * max(_quad_row(xs, ys, zs, cw, sw, cp, terms, args), 0.0)
            total_weight = _pairwise_sum(w[b], 0, k_count)
            scale = 4.0 * np.pi / integral if integral > tiny else 0.0  # physics.link_figures
            metrics[0, b], metrics[1, b] = scale * total_weight**2, scale * (re * re + im * im)
            for side in range(2):  # physics.channel_gain from the centre to the BS, then to the eavesdropper
                for d in range(3):
                    point[d] = bs[d] if side == 0 else eve[b, d]
                dx, dy, dz = centre[0] - point[0], centre[1] - point[1], centre[2] - point[2]
                dist = max(np.sqrt(dx * dx + dy * dy + dz * dz), tiny)
                sin_elev = min(max((centre[2] - point[2]) / dist, -1.0), 1.0)
                p_los = 1.0 / (1.0 + c0 * np.exp(-c1 * (np.arcsin(sin_elev) * (180.0 / np.pi) - c0)))
                excess = p_los * mu1 + (1.0 - p_los) * mu2
                metrics[2 + side, b] = 1.0 / (excess * (k_o * dist) ** alpha)
            power = p_max * total_weight
            for side in range(2):
                metrics[4 + side, b] = np.log2(1.0 + power * metrics[2 + side, b] * metrics[side, b] / noise)
            metrics[6, b], metrics[7, b] = max(metrics[4, b] - metrics[5, b], 0.0), power
            for k in range(k_count):  # physics._flight_power of the flown velocity, then the slot's rewards
                vx, vy = (new[b, k, 0] - old[b, k, 0]) / dt, (new[b, k, 1] - old[b, k, 1]) / dt
                vz = (new[b, k, 2] - old[b, k, 2]) / dt
                v2 = vx * vx + vy * vy
                x = v2 / two_vi2
                induced = p_i * np.sqrt(1.0 / (np.sqrt(1.0 + x * x) + x))
                profile = p_0 * (1.0 + 3.0 * v2 / u_tip2)
                energy[b, k] = dt * (((induced + profile) + parasite_c * v2**1.5) + weight * max(vz, 0.0))
            team[b] = 0.0
            for k in range(k_count):  # slot_outcome's penalty and rewards, then eq. (20) (slot.team_reward)
                penalty[b, k] = (pen_c * collisions[b, k] + pen_o * out_of_area[b, k]) + pen_s * speed_excess[b, k]
                rewards[b, k] = -w_energy * energy[b, k] / e_scale - penalty[b, k]
                team[b] = rewards[b, k] if k == 0 else team[b] + rewards[b, k]
            team[b] = w_secrecy * metrics[6, b] + team[b]
        return metrics, energy, collisions, penalty, rewards, team

    @numba.njit(cache=True)
    def _observations(pos, w, eve_xy, time, low, span, eve_scale, bs):  # pragma: no cover - compiled
        # SwarmSimulator.observations' 'paper' layout, entry by entry in its order of operations
        b_count, k_count, e_count = pos.shape[0], pos.shape[1], eve_xy.shape[1]
        width = 4 * k_count + 4 + 2 * e_count
        out = np.empty((b_count, k_count, width), dtype=np.float32)
        row = np.empty(width)
        for b in range(b_count):
            for k in range(k_count):
                for d in range(3):
                    row[d] = 2.0 * (pos[b, k, d] - low[d]) / span[d] - 1.0
                row[3] = w[b, k]
                at = 4
                for j in range(k_count):
                    if j != k:
                        for d in range(3):
                            row[at + d] = (pos[b, j, d] - pos[b, k, d]) / span[d]
                        at += 3
                for j in range(k_count):
                    if j != k:
                        row[at] = w[b, j]
                        at += 1
                for e in range(e_count):
                    for d in range(2):
                        row[at + d] = (eve_xy[b, e, d] - pos[b, k, d]) / eve_scale[d]
                    at += 2
                v0, v1, v2 = bs[0] - pos[b, k, 0], bs[1] - pos[b, k, 1], bs[2] - pos[b, k, 2]
                norm = max(np.sqrt(v0 * v0 + v1 * v1 + v2 * v2), 1e-12)
                row[at], row[at + 1], row[at + 2], row[at + 3] = v0 / norm, v1 / norm, v2 / norm, time[b]
                for i in range(width):
                    out[b, k, i] = min(max(row[i], -1.0), 1.0)
        return out


def applies(config, difference_rewards: bool, position_error, phase_error) -> bool:
    """Whether :func:`after_move` computes this slot: ``pair_kernel='numba'`` in the paper's world (its
    out-of-area penalty a count)."""
    return (
        config.pair_kernel == "numba"
        and config.out_of_area_shape == "count"
        and config.propagation == "far_field"
        and config.num_eavesdroppers == 1
        and not difference_rewards
        and position_error is None
        and phase_error is None
    )


@functools.lru_cache(maxsize=64)
def _constants(cfg) -> tuple[np.ndarray, np.ndarray]:
    """``(bs_position (3,) m, the config's numbers the loop reads)``, each computed as the numpy path computes it
    (once per config: it is frozen)."""
    from swarm_env.physics import _TINY
    from swarm_env.slot import COLLISION_SLACK_M

    values = np.array(
        [
            cfg.slot_duration,
            cfg.phase_constant,
            cfg.min_separation - COLLISION_SLACK_M,
            _TINY,
            cfg.los_c0,
            cfg.los_c1,
            cfg.excess_loss_los,
            cfg.excess_loss_nlos,
            cfg.free_space_factor,
            cfg.path_loss_exponent,
            cfg.max_transmit_power,
            cfg.noise_power,
            2.0 * cfg.rotor_induced_velocity**2,
            cfg.induced_power,
            cfg.profile_power,
            cfg.tip_speed**2,
            0.5 * cfg.fuselage_drag_ratio * cfg.air_density * cfg.rotor_solidity * cfg.rotor_disc_area,
            cfg.uav_weight,
            cfg.collision_penalty,
            cfg.out_of_area_penalty,
            cfg.speed_penalty,
            cfg.energy_weight,
            cfg.energy_scale,
            cfg.secrecy_weight,
        ]
    )
    return np.asarray(cfg.bs_position, dtype=np.float64), values


def _rows(x: np.ndarray, lead: tuple[int, ...], tail: tuple[int, ...]) -> np.ndarray:
    """``x`` as float64 ``(B, *tail)``.  The env's own arrays already are and pass untouched: for one env the
    dispatch of a broadcast and a copy was most of this wrapper's cost."""
    if not (isinstance(x, np.ndarray) and x.shape == lead + tail and x.dtype == np.float64):
        x = np.ascontiguousarray(np.broadcast_to(x, lead + tail), dtype=np.float64)
    return x.reshape((-1,) + tail)


def after_move(old, new, weights, eve_position, out_of_area, speed_excess, config):
    """``(metrics (8, ...), uav_energy, collisions, penalty, rewards (..., K), team_reward (...))`` of the UAVs
    flown from ``old`` to ``new (..., K, 3)`` m with ``weights (..., K)``, the eavesdropper at ``eve_position
    (..., 3)`` m and the move's ``out_of_area`` and ``speed_excess (..., K)``; ``metrics`` holds gain_bs, gain_eve,
    channel_bs, channel_eve, rate_bs, rate_eve, secrecy_rate and transmit_power (:class:`physics.SecrecyMetrics`)."""
    _need("swarm_env.fused_slot")
    lead, k = new.shape[:-2], new.shape[-2]
    metrics, energy, collisions, penalty, rewards, team = _after_move(
        _rows(old, lead, (k, 3)),
        _rows(new, lead, (k, 3)),
        _rows(weights, lead, (k,)),
        _rows(eve_position, lead, (3,)),
        _rows(out_of_area, lead, (k,)),
        _rows(speed_excess, lead, (k,)),
        *_constants(config),
    )
    per_uav = (x.reshape(lead + (k,)) for x in (energy, collisions, penalty, rewards))
    return (metrics.reshape((8,) + lead), *per_uav, team.reshape(lead))


def observations(positions, weights, eve_xy, time, low, span, eve_scale, bs) -> np.ndarray:
    """``(B, K, 4K + 4 + 2E)`` float32: :meth:`swarm_env.simulator.SwarmSimulator.observations` in the 'paper'
    layout (its docstring) from ``positions (B, K, 3)`` m, ``weights (B, K)``, ``eve_xy (B, E, 2)`` m and the
    elapsed fractions ``time (B,)``; ``low``, ``span`` and ``bs`` ``(3,)`` m, ``eve_scale (2,)`` m."""
    _need("swarm_env.fused_slot")
    return _observations(positions, weights, eve_xy, time, low, span, eve_scale, bs)


__all__ = ["after_move", "applies", "observations"]
