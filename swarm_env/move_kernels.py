"""The moves of one slot as loops compiled by numba (``SwarmConfig(pair_kernel="numba")``): the formation mode's
(one phase channel) and the velocity mode's.  :func:`swarm_env.slot.formation_move` and
:func:`swarm_env.slot.velocity_move` are the references and what every other config flies: these loops do the
same arithmetic per batch entry, in the same order, without the ~40 ``(B, K, 3)`` numpy temporaries that made the
formation move 40 % of the vector env's step at K = 64 (cProfile, B = 256; docs/performance.md, "Scaling with the
swarm").

The sums over the K UAVs are added as numpy adds them: in order along the UAV axis of a ``(..., K, 3)`` array
(``mean(axis=-2)``) and pairwise, numpy's 8-way blocked summation, along a last axis of K (``sum(-1)``), and the
three terms of a dot product as numpy's einsum adds them on an AVX2 machine (x + z, then y), so the moves are numpy's
bit for bit there (measured; numpy's sin, cos and arctan2 are libm's).  Elsewhere they may differ by rounding; a
secrecy rate near a null magnifies a 1e-14 m difference to 1e-11 (tests/test_pair_kernels.py asks for 1e-12).
"""

from __future__ import annotations

import functools

import numpy as np

from swarm_env.pair_kernels import _need, numba

if numba is not None:

    @numba.njit(cache=True)
    def _block_sum(x, start, n):  # pragma: no cover - compiled
        """numpy's ``pairwise_sum`` for float64 on ``x[start : start + n]``, n <= 128: in order below 8, else 8
        running sums combined as a tree, then the rest in order."""
        if n < 8:
            total = 0.0
            for i in range(start, start + n):
                total += x[i]
            return total
        r = x[start : start + 8].copy()
        i = 8
        while i < n - (n % 8):
            for j in range(8):
                r[j] += x[start + i + j]
            i += 8
        total = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
        while i < n:
            total += x[start + i]
            i += 1
        return total

    @numba.njit(cache=True)
    def _pairwise_sum(x, start, n):  # pragma: no cover - compiled
        """numpy's pairwise summation of ``x[start : start + n]``: above 128 terms the two halves (the first a
        multiple of 8) summed alike and added.  Its recursion runs on explicit stacks (numba's cache cannot hold
        a recursive function)."""
        if n <= 128:
            return _block_sum(x, start, n)
        starts, sizes, visited = np.empty(64, np.int64), np.empty(64, np.int64), np.zeros(64, np.bool_)
        values = np.empty(64)
        top, count = 0, 0
        starts[0], sizes[0] = start, n
        while top >= 0:
            s, m, seen = starts[top], sizes[top], visited[top]
            top -= 1
            if m <= 128:
                values[count] = _block_sum(x, s, m)
                count += 1
            elif seen:
                values[count - 2] = values[count - 2] + values[count - 1]
                count -= 1
            else:
                half = m // 2
                half -= half % 8
                for frame_start, frame_size, frame_seen in (
                    (s, m, True),
                    (s + half, m - half, False),
                    (s, half, False),
                ):
                    top += 1
                    starts[top], sizes[top], visited[top] = frame_start, frame_size, frame_seen
        return values[0]

    @numba.njit(cache=True)
    def _formation_move(old, a, eve, scale, dt, span, cp, bs, low, high, fine_m, min_gradient):  # pragma: no cover
        b_count, k_count = old.shape[0], old.shape[1]
        new = np.empty_like(old)
        outside = np.zeros((b_count, k_count), dtype=np.bool_)
        offsets = np.empty((k_count, 3))
        target = np.empty((k_count, 3))
        error, sines, cosines, shift = np.empty(k_count), np.empty(k_count), np.empty(k_count), np.empty(k_count)
        vote, now, centre, mean = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
        lo, hi, g, to_eve, to_bs = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
        reach, vertical = scale[0] * dt, scale[2] * dt
        for b in range(b_count):
            for d in range(3):  # sums along the UAV axis of a (..., K, 3) array: in order, as numpy adds them
                vote[d], now[d] = a[b, 0, d], old[b, 0, d]
                for k in range(1, k_count):
                    vote[d] += a[b, k, d]
                    now[d] += old[b, k, d]
                vote[d] = vote[d] / k_count * scale[d]
                now[d] = now[d] / k_count
            horizontal = np.sqrt(vote[0] * vote[0] + vote[1] * vote[1])
            factor = min(1.0, scale[0] / max(horizontal, 1e-12))
            vote[0] *= factor
            vote[1] *= factor
            for d in range(3):
                centre[d] = now[d] + vote[d] * dt
            for k in range(k_count):
                for d in range(3):
                    current = old[b, k, d] - now[d]
                    coarse = a[b, k, 3 + d] * span[d]
                    offsets[k, d] = current + a[b, k, 6 + d] * fine_m if abs(coarse - current) < fine_m else coarse
            for d in range(3):
                mean[d] = offsets[0, d]
                for k in range(1, k_count):
                    mean[d] += offsets[k, d]
                mean[d] = mean[d] / k_count
            for k in range(k_count):
                for d in range(3):
                    offsets[k, d] -= mean[d]
            for d in range(3):
                to_eve[d], to_bs[d] = eve[b, d] - centre[d], bs[d] - centre[d]
            n_eve = max(np.sqrt(to_eve[0] * to_eve[0] + to_eve[1] * to_eve[1] + to_eve[2] * to_eve[2]), 1e-12)
            n_bs = max(np.sqrt(to_bs[0] * to_bs[0] + to_bs[1] * to_bs[1] + to_bs[2] * to_bs[2]), 1e-12)
            for d in range(3):
                g[d] = to_eve[d] / n_eve - to_bs[d] / n_bs
            g_norm = np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
            for k in range(k_count):
                # the dot product as numpy's einsum adds its three terms (two SIMD lanes: x + z, then y)
                psi = cp * ((offsets[k, 0] * g[0] + offsets[k, 2] * g[2]) + offsets[k, 1] * g[1])
                error[k] = np.pi * a[b, k, 9] - psi
                sines[k], cosines[k] = np.sin(error[k]), np.cos(error[k])
            theta = np.arctan2(_pairwise_sum(sines, 0, k_count), _pairwise_sum(cosines, 0, k_count))
            per_metre = cp * max(g_norm, min_gradient)
            for k in range(k_count):
                shift[k] = ((error[k] - theta + np.pi) % (2.0 * np.pi) - np.pi) / per_metre
            shift_mean = _pairwise_sum(shift, 0, k_count) / k_count
            unit = max(g_norm, 1e-12)
            for k in range(k_count):
                s = shift[k] - shift_mean
                for d in range(3):
                    target[k, d] = (centre[d] + offsets[k, d]) + s * (g[d] / unit)
            for d in range(3):  # the formation shifted back inside the area as a whole, then the speed limits
                lo[d], hi[d] = target[0, d], target[0, d]
                for k in range(1, k_count):
                    lo[d], hi[d] = min(lo[d], target[k, d]), max(hi[d], target[k, d])
                lo[d], hi[d] = max(low[d] - lo[d], 0.0), min(high[d] - hi[d], 0.0)
            for k in range(k_count):
                for d in range(3):
                    t = target[k, d]
                    outside[b, k] |= (t < low[d] - 1e-9) or (t > high[d] + 1e-9)
                    offsets[k, d] = min(max((t + lo[d]) + hi[d], low[d]), high[d]) - old[b, k, d]  # the move
                horizontal = np.sqrt(offsets[k, 0] * offsets[k, 0] + offsets[k, 1] * offsets[k, 1])
                factor = min(1.0, reach / max(horizontal, 1e-12))
                new[b, k, 0] = old[b, k, 0] + offsets[k, 0] * factor
                new[b, k, 1] = old[b, k, 1] + offsets[k, 1] * factor
                new[b, k, 2] = old[b, k, 2] + min(max(offsets[k, 2], -vertical), vertical)
        return new, outside

    @numba.njit(cache=True)
    def _velocity_move(old, a, scale, dt, low, high):  # pragma: no cover - compiled
        b_count, k_count = old.shape[0], old.shape[1]
        new = np.empty_like(old)
        off = np.zeros((b_count, k_count), dtype=np.bool_)
        for b in range(b_count):
            for k in range(k_count):
                v0, v1, v2 = a[b, k, 0] * scale[0], a[b, k, 1] * scale[1], a[b, k, 2] * scale[2]
                factor = min(1.0, scale[0] / max(np.sqrt(v0 * v0 + v1 * v1), 1e-12))
                v0 *= factor
                v1 *= factor
                for d, v in ((0, v0), (1, v1), (2, v2)):
                    desired = old[b, k, d] + v * dt
                    new[b, k, d] = min(max(desired, low[d]), high[d])
                    off[b, k] |= abs(desired - new[b, k, d]) > 1e-9
        return new, off


def velocity_move(positions: np.ndarray, actions: np.ndarray, config):
    """:func:`swarm_env.slot.velocity_move` compiled: ``positions (..., K, 3)`` m, ``actions (..., K, 4)`` in
    [-1, 1] -> (new positions ``(..., K, 3)`` m, ``(..., K)`` bool)."""
    _need("swarm_env.move_kernels")
    old, a, lead, k = _swarm_rows(positions, actions)
    new, off = _velocity_move(old, a, *_bounds(config))
    return new.reshape(lead + (k, 3)), off.reshape(lead + (k,))


def _swarm_rows(positions: np.ndarray, actions: np.ndarray) -> tuple:
    """``(positions (B, K, 3), actions (B, K, A), lead, K)``: float64, C-ordered, the leading dimensions flattened."""
    old = np.ascontiguousarray(positions, dtype=np.float64)
    lead, k = old.shape[:-2], old.shape[-2]
    a = np.ascontiguousarray(np.broadcast_to(actions, lead + np.shape(actions)[-2:]), dtype=np.float64)
    return old.reshape(-1, k, 3), a.reshape((-1,) + a.shape[-2:]), lead, k


@functools.lru_cache(maxsize=64)
def _bounds(cfg) -> tuple:
    """``(scale (3,) m/s, delta_t s, low (3,) m, high (3,) m)`` of a (frozen) config."""
    low, high = (np.asarray(bound, dtype=np.float64) for bound in cfg.uav_bounds)
    scale = np.array([cfg.max_speed_horizontal, cfg.max_speed_horizontal, cfg.max_speed_vertical])
    return scale, float(cfg.slot_duration), low, high


def formation_move(positions: np.ndarray, actions: np.ndarray, observed_eve: np.ndarray, config):
    """:func:`swarm_env.slot.formation_move` with one phase channel, fused: ``positions (..., K, 3)`` m, ``actions
    (..., K, A)`` in [-1, 1], ``observed_eve (..., 3)`` m -> (new positions ``(..., K, 3)`` m, ``(..., K)`` bool)."""
    _need("swarm_env.move_kernels")
    from swarm_env.phase_snap import MIN_PHASE_GRADIENT
    from swarm_env.slot import FINE_OFFSET_M, offset_range

    cfg = config
    old, a, lead, k = _swarm_rows(positions, actions)
    eve = np.ascontiguousarray(np.broadcast_to(observed_eve, lead + (3,)), dtype=np.float64).reshape(-1, 3)
    scale, dt, low, high = _bounds(cfg)
    span, cp, bs = offset_range(cfg), float(cfg.phase_constant), np.asarray(cfg.bs_position, dtype=np.float64)
    new, outside = _formation_move(old, a, eve, scale, dt, span, cp, bs, low, high, FINE_OFFSET_M, MIN_PHASE_GRADIENT)
    return new.reshape(lead + (k, 3)), outside.reshape(lead + (k,))


__all__ = ["formation_move", "velocity_move"]
