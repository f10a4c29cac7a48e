"""The O(K^2) pair terms as fused loops compiled by numba (``SwarmConfig(pair_kernel="numba")``; ``pip install
'swarmcb[fast]'``).  numpy (:func:`swarm_env.physics.pairwise_distances` and the radiation integral's matrix
product) stays the reference and the default; these loops compute the same figures without the ``(B, K, K)``
temporaries: one distance and one sine per pair of UAVs.

- :func:`radiation_quad` ``(..., K, 3)`` m, ``(..., K)`` x2 -> ``(...)``: ``sum_kl a_k conj(a_l) sinc(c_p d_kl)``
  with ``a_k = I_k e^{j psi_k}`` given as its cosine and sine parts (the closed form of the radiation integral
  without its ``4 pi``); the pairs are added in another order than numpy's matrix product, so the figures agree
  to rounding (tested to 1e-12 relative);
- :func:`close_neighbours` ``(..., K, 3)`` m -> ``(..., K)``: how many other UAVs are closer than a distance,
  each distance computed with numpy's own operations in numpy's order (the counts are identical).
"""

from __future__ import annotations

import numpy as np

try:
    import numba
except ImportError:  # numpy is the reference; the config refuses pair_kernel="numba" without numba
    numba = None


def available() -> bool:
    """Whether numba is installed."""
    return numba is not None


# fdlibm's medium-argument sine: x = n pi/2 + r with pi/2 in two parts (the first 33 bits, exact times any n below
# 2^20), then its minimax polynomials for sin and cos on |r| <= pi/4.  Within 1 ulp of libm's sin up to
# |x| = 1e5 rad (tested against numpy; a UAV pair's c_p d_kl is below 3,000 rad in the default area) and about 12x
# faster than the libm call, which dominated the pair loop; larger arguments take the libm call.
_PIO2_1, _PIO2_1T, _INVPIO2 = 1.57079632673412561417e00, 6.07710050650619224932e-11, 6.36619772367581382433e-01
_S = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04)
_S += (2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_C = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05)
_C += (-2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)
FAST_SIN_LIMIT = 1e5
"""rad: below it :func:`sine` uses the reduction and polynomials, above it libm's sin."""

if numba is not None:
    S1, S2, S3, S4, S5, S6 = _S
    C1, C2, C3, C4, C5, C6 = _C

    @numba.njit(inline="always", cache=True)
    def reduced_sine(x):  # pragma: no cover - compiled
        """sin(x) for ``abs(x) <= FAST_SIN_LIMIT`` (the comment above), branch-free (the quadrant's cosine or sine and its
        sign chosen arithmetically) so that a loop calling it vectorises."""
        n = np.floor(x * _INVPIO2 + 0.5)
        r = (x - n * _PIO2_1) - n * _PIO2_1T
        z = r * r
        s = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))))
        c = 1.0 - 0.5 * z + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))))
        quarter = n - 4.0 * np.floor(n * 0.25)
        odd = quarter - 2.0 * np.floor(quarter * 0.5)
        return (1.0 - 2.0 * np.floor(quarter * 0.5)) * (odd * c + (1.0 - odd) * s)

    @numba.njit(inline="always", cache=True)
    def sine(x):  # pragma: no cover - compiled
        """sin(x) at any x: :func:`reduced_sine` up to FAST_SIN_LIMIT, libm's beyond."""
        return np.sin(x) if abs(x) > FAST_SIN_LIMIT else reduced_sine(x)

    @numba.njit(cache=True)
    def _sines(x, out):  # pragma: no cover - compiled
        for i in range(x.size):
            out[i] = sine(x[i])

    @numba.njit(inline="always", cache=True)
    def _quad_row(xs, ys, zs, cw, sw, c, terms, args):  # pragma: no cover - compiled
        # The inner loop over the pairs (k, m > k) is branch-free (reduced_sine) and writes its terms to a buffer, so
        # the compiler vectorises it; the terms are then added in order, and an argument past FAST_SIN_LIMIT is
        # recomputed there with libm's sine.
        k_count = cw.size
        total = 0.0
        for k in range(k_count):
            total += cw[k] * cw[k] + sw[k] * sw[k]
        for k in range(k_count - 1):
            xk, yk, zk, ck, sk = xs[k], ys[k], zs[k], cw[k], sw[k]
            count = k_count - k - 1
            for j in range(count):
                m = k + 1 + j
                dx, dy, dz = xk - xs[m], yk - ys[m], zk - zs[m]
                x = c * np.sqrt(dx * dx + dy * dy + dz * dz)
                sinc = reduced_sine(x) / max(x, 1e-300) if x > 0.0 else 1.0
                args[j] = x
                terms[j] = 2.0 * sinc * (ck * cw[m] + sk * sw[m])
            for j in range(count):
                if args[j] > FAST_SIN_LIMIT:
                    m = k + 1 + j
                    terms[j] = 2.0 * (np.sin(args[j]) / args[j]) * (ck * cw[m] + sk * sw[m])
                total += terms[j]
        return total

    @numba.njit(cache=True)
    def _quad(pos, cw, sw, c):  # pragma: no cover - compiled
        b_count, k_count = cw.shape
        out = np.empty(b_count)
        terms, args = np.empty(k_count), np.empty(k_count)
        xs, ys, zs = np.empty(k_count), np.empty(k_count), np.empty(k_count)
        for b in range(b_count):
            for k in range(k_count):
                xs[k], ys[k], zs[k] = pos[b, k, 0], pos[b, k, 1], pos[b, k, 2]
            out[b] = _quad_row(xs, ys, zs, cw[b], sw[b], c, terms, args)
        return out

    @numba.njit(inline="always", cache=True)
    def _steered_parts(xs, ys, zs, centre, w, steer, look, c, cw, sw):  # pragma: no cover - compiled
        """Into ``cw``, ``sw``: the cosine and sine parts of ``a_k = I_k e^{-j c_p d_k . steer}``; returns the array
        factor towards unit ``look`` as ``(Re, Im)``.  The dot products are the physics' einsums, their three terms
        added as numpy adds them on an AVX2 machine (x + z, then y)."""
        s0, s1, s2 = steer[0], steer[1], steer[2]
        u0, u1, u2 = look[0] - s0, look[1] - s1, look[2] - s2
        re, im = 0.0, 0.0
        for k in range(w.size):
            o0, o1, o2 = xs[k] - centre[0], ys[k] - centre[1], zs[k] - centre[2]
            psi = -c * ((o0 * s0 + o2 * s2) + o1 * s1)
            cw[k], sw[k] = w[k] * np.cos(psi), w[k] * np.sin(psi)
            phase = c * ((o0 * u0 + o2 * u2) + o1 * u1)
            re += w[k] * np.cos(phase)
            im += w[k] * np.sin(phase)
        return re, im

    @numba.njit(inline="always", cache=True)
    def _count_close(xs, ys, zs, threshold, close, counts):  # pragma: no cover - compiled
        """Adds to ``counts (K,)`` how many other UAVs lie closer than ``threshold`` m.  As in _quad_row, the distances
        of a row of pairs go to a buffer in a loop the compiler vectorises; the counting pass after it is
        branch-free."""
        k_count = xs.size
        for k in range(k_count - 1):
            xk, yk, zk = xs[k], ys[k], zs[k]
            count = k_count - k - 1
            for j in range(count):
                m = k + 1 + j
                dx, dy, dz = xk - xs[m], yk - ys[m], zk - zs[m]
                close[j] = 1.0 if np.sqrt(dx * dx + dy * dy + dz * dz) < threshold else 0.0
            total = 0.0
            for j in range(count):
                total += close[j]
                counts[k + 1 + j] += close[j]
            counts[k] += total

    @numba.njit(cache=True)
    def _beam(pos, w, steer, look, c):  # pragma: no cover - compiled
        b_count, k_count = w.shape
        quad, power = np.empty(b_count), np.empty(b_count)
        terms, args, cw, sw = np.empty(k_count), np.empty(k_count), np.empty(k_count), np.empty(k_count)
        xs, ys, zs, centre = np.empty(k_count), np.empty(k_count), np.empty(k_count), np.zeros(3)
        for b in range(b_count):
            centre[:] = 0.0
            for k in range(k_count):  # the mean along the UAV axis, added in order as numpy's
                xs[k], ys[k], zs[k] = pos[b, k, 0], pos[b, k, 1], pos[b, k, 2]
                centre[0] += xs[k]
                centre[1] += ys[k]
                centre[2] += zs[k]
            centre /= k_count
            re, im = _steered_parts(xs, ys, zs, centre, w[b], steer[b], look[b], c, cw, sw)
            power[b] = re * re + im * im
            quad[b] = _quad_row(xs, ys, zs, cw, sw, c, terms, args)
        return quad, power

    @numba.njit(cache=True)
    def _close(pos, threshold):  # pragma: no cover - compiled
        b_count, k_count = pos.shape[0], pos.shape[1]
        out = np.zeros((b_count, k_count))
        xs, ys, zs, close = np.empty(k_count), np.empty(k_count), np.empty(k_count), np.empty(k_count)
        for b in range(b_count):
            for k in range(k_count):
                xs[k], ys[k], zs[k] = pos[b, k, 0], pos[b, k, 1], pos[b, k, 2]
            _count_close(xs, ys, zs, threshold, close, out[b])
        return out


def _need(module: str = "swarm_env.pair_kernels") -> None:
    """ImportError naming ``module`` and the install line where numba is missing (every compiled module's check)."""
    if numba is None:
        raise ImportError(f"{module} needs numba: pip install 'swarmcb[fast]' (numba==0.68.1)")


def radiation_quad(positions: np.ndarray, cos_part: np.ndarray, sin_part: np.ndarray, phase_constant: float):
    """``(...)``: ``Re(a^H S a)`` of the module docstring; positions ``(..., K, 3)`` m, the parts ``(..., K)``."""
    _need()
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    lead, k = pos.shape[:-2], pos.shape[-2]
    cw = np.ascontiguousarray(np.broadcast_to(cos_part, lead + (k,)), dtype=np.float64).reshape(-1, k)
    sw = np.ascontiguousarray(np.broadcast_to(sin_part, lead + (k,)), dtype=np.float64).reshape(-1, k)
    return _quad(pos.reshape(-1, k, 3), cw, sw, float(phase_constant)).reshape(lead)


def beam_terms(positions: np.ndarray, weights: np.ndarray, steer: np.ndarray, look: np.ndarray, phase_constant: float):
    """``(quad (...), power (...))`` of an array steered along unit ``steer (..., 3)``: :func:`radiation_quad` with
    the steering phases ``a_k = I_k e^{-j c_p d_k . steer}`` (``d_k`` the offset from the array centre) and
    ``|AF(look)|^2`` towards unit ``look (..., 3)`` (:func:`swarm_env.physics.array_factor`), in one pass;
    positions ``(..., K, 3)`` m, weights ``(..., K)``."""
    _need()
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    lead, k = pos.shape[:-2], pos.shape[-2]
    w = np.ascontiguousarray(np.broadcast_to(weights, lead + (k,)), dtype=np.float64).reshape(-1, k)
    steer, look = (np.ascontiguousarray(np.broadcast_to(v, lead + (3,)), dtype=np.float64) for v in (steer, look))
    quad, power = _beam(pos.reshape(-1, k, 3), w, steer.reshape(-1, 3), look.reshape(-1, 3), float(phase_constant))
    return quad.reshape(lead), power.reshape(lead)


def sines(x: np.ndarray) -> np.ndarray:
    """``sin(x)`` elementwise with the kernels' own sine (for testing it against numpy's)."""
    _need()
    flat = np.ascontiguousarray(x, dtype=np.float64).reshape(-1)
    out = np.empty_like(flat)
    _sines(flat, out)
    return out.reshape(np.shape(x))


def close_neighbours(positions: np.ndarray, threshold: float) -> np.ndarray:
    """``(..., K)`` float64: the number of other UAVs closer than ``threshold`` m to each UAV."""
    _need()
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    lead, k = pos.shape[:-2], pos.shape[-2]
    return _close(pos.reshape(-1, k, 3), float(threshold)).reshape(lead + (k,))


__all__ = ["FAST_SIN_LIMIT", "available", "beam_terms", "close_neighbours", "radiation_quad", "sines"]
