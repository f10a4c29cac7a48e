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


if numba is not None:

    @numba.njit(cache=True)
    def _quad(pos, cw, sw, c):  # pragma: no cover - compiled
        b_count, k_count = cw.shape
        out = np.empty(b_count)
        for b in range(b_count):
            s = 0.0
            for k in range(k_count):
                s += cw[b, k] * cw[b, k] + sw[b, k] * sw[b, k]
            for k in range(k_count):
                xk, yk, zk = pos[b, k, 0], pos[b, k, 1], pos[b, k, 2]
                for m in range(k + 1, k_count):
                    dx, dy, dz = xk - pos[b, m, 0], yk - pos[b, m, 1], zk - pos[b, m, 2]
                    x = c * np.sqrt(dx * dx + dy * dy + dz * dz)
                    sinc = 1.0 if x == 0.0 else np.sin(x) / x
                    s += 2.0 * sinc * (cw[b, k] * cw[b, m] + sw[b, k] * sw[b, m])
            out[b] = s
        return out

    @numba.njit(cache=True)
    def _close(pos, threshold):  # pragma: no cover - compiled
        b_count, k_count = pos.shape[0], pos.shape[1]
        out = np.zeros((b_count, k_count))
        for b in range(b_count):
            for k in range(k_count):
                for m in range(k + 1, k_count):
                    dx, dy, dz = pos[b, k, 0] - pos[b, m, 0], pos[b, k, 1] - pos[b, m, 1], pos[b, k, 2] - pos[b, m, 2]
                    if np.sqrt(dx * dx + dy * dy + dz * dz) < threshold:
                        out[b, k] += 1.0
                        out[b, m] += 1.0
        return out


def _need() -> None:
    if numba is None:
        raise ImportError("swarm_env.pair_kernels needs numba: pip install 'swarmcb[fast]' (numba==0.68.1)")


def radiation_quad(positions: np.ndarray, cos_part: np.ndarray, sin_part: np.ndarray, phase_constant: float):
    """``(...)``: ``Re(a^H S a)`` of the module docstring; positions ``(..., K, 3)`` m, the parts ``(..., K)``."""
    _need()
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    lead, k = pos.shape[:-2], pos.shape[-2]
    cw = np.ascontiguousarray(np.broadcast_to(cos_part, lead + (k,)), dtype=np.float64).reshape(-1, k)
    sw = np.ascontiguousarray(np.broadcast_to(sin_part, lead + (k,)), dtype=np.float64).reshape(-1, k)
    return _quad(pos.reshape(-1, k, 3), cw, sw, float(phase_constant)).reshape(lead)


def close_neighbours(positions: np.ndarray, threshold: float) -> np.ndarray:
    """``(..., K)`` float64: the number of other UAVs closer than ``threshold`` m to each UAV."""
    _need()
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    lead, k = pos.shape[:-2], pos.shape[-2]
    return _close(pos.reshape(-1, k, 3), float(threshold)).reshape(lead + (k,))


__all__ = ["available", "close_neighbours", "radiation_quad"]
