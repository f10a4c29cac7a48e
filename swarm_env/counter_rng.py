"""Counter-based random numbers: a pure function of (key, counter), vectorised over envs.

Each episode of each env has a 64-bit key; the noise of slot n is a hash of
(key, n, index).  One batched call therefore draws the noise of B envs, and a
vectorised env produces exactly the numbers of B separate envs with the same
seeds, without a Python loop over per-env generators.  The hash is SplitMix64
(Steele, Lea & Flood, 2014), the normals come from Box-Muller.
"""

from __future__ import annotations

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


def splitmix64(x: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser of ``x`` (uint64, any shape); wraps modulo 2^64."""
    z = np.asarray(x, dtype=np.uint64) + _GOLDEN
    with np.errstate(over="ignore"):
        z = (z ^ (z >> np.uint64(30))) * _M1
        z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


def episode_key(seed: int) -> np.uint64:
    """The 64-bit key of an episode started with ``reset(seed=seed)``."""
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    return splitmix64(np.uint64(seed % 2**64))[()]


def next_key(key: np.uint64) -> np.uint64:
    """Key of the following episode when ``reset()`` is called without a seed."""
    return splitmix64(np.uint64(key) ^ np.uint64(0x5851F42D4C957F2D))[()]


def counter_normal(keys: np.ndarray, counters: np.ndarray, n: int, stream: int = 0) -> np.ndarray:
    """``(B, n)`` standard normals for envs with ``keys (B,)`` at ``counters (B,)``.  ``stream > 0`` gives
    independent numbers from the same keys (the imperfections' noise), stream 0 the eavesdroppers'."""
    keys = np.asarray(keys, dtype=np.uint64)[:, None]
    if stream:
        with np.errstate(over="ignore"):
            keys = splitmix64(keys ^ (np.uint64(stream) * np.uint64(0xA0761D6478BD642F)))
    counters = np.asarray(counters, dtype=np.uint64)[:, None]
    pairs = (n + 1) // 2
    idx = np.arange(2 * pairs, dtype=np.uint64)[None, :]
    with np.errstate(over="ignore"):
        bits = splitmix64(splitmix64(keys ^ (counters * np.uint64(0xD1B54A32D192ED03))) + idx)
    u = (bits >> np.uint64(11)).astype(np.float64) * (1.0 / 2**53)  # [0, 1)
    u1, u2 = 1.0 - u[:, :pairs], u[:, pairs:]  # u1 in (0, 1]: log is finite
    radius = np.sqrt(-2.0 * np.log(u1))
    normals = np.concatenate([radius * np.cos(2 * np.pi * u2), radius * np.sin(2 * np.pi * u2)], axis=1)
    return normals[:, :n]


__all__ = ["counter_normal", "episode_key", "next_key", "splitmix64"]
