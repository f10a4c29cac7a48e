"""Flight geometry the reference controllers share: the speed of least level-flight power, the closest
approach of straight flights within a slot, and the projections the causal controller's gathering uses.
Pure numpy on ``positions (K, 3)`` m."""

from __future__ import annotations

import math

import numpy as np

from swarm_env import physics
from swarm_env.config import SwarmConfig


def min_power_speed(config: SwarmConfig) -> float:
    """m/s: the horizontal speed of least level-flight power (golden-section search on
    :func:`swarm_env.physics.flight_power`, within ``[0, max_speed_horizontal]``)."""
    lo, hi = 0.0, float(config.max_speed_horizontal)
    r = (math.sqrt(5.0) - 1.0) / 2.0

    def power(v: float) -> float:
        return float(physics.flight_power(np.array([[v, 0.0, 0.0]]), config)[0])

    a, b = hi - r * (hi - lo), lo + r * (hi - lo)
    for _ in range(80):
        if power(a) < power(b):
            hi, b = b, a
            a = hi - r * (hi - lo)
        else:
            lo, a = a, b
            b = lo + r * (hi - lo)
    return 0.5 * (lo + hi)


def path_min_distances(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """``(K, K)`` m: the closest approach of every pair of UAVs flying straight from ``start (K, 3)``
    to ``end (K, 3)`` at constant velocity within one slot (``inf`` on the diagonal)."""
    a = start[:, None, :] - start[None, :, :]
    b = (end[:, None, :] - end[None, :, :]) - a
    bb = np.sum(b * b, axis=-1)
    t = np.clip(-np.sum(a * b, axis=-1) / np.where(bb > 0.0, bb, 1.0), 0.0, 1.0)
    d = np.linalg.norm(a + t[..., None] * b, axis=-1)
    np.fill_diagonal(d, np.inf)
    return d


def reachable_centre(
    nominal: np.ndarray, q: np.ndarray, reach_h: float, reach_v: float, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray | None:
    """``(3,)`` m: the formation centre nearest ``nominal (3,)`` m from which every UAV reaches its place in one slot,
    ``q (K, 3)`` m being the centres from which each UAV's place is where it stands (its position less its offset):
    within ``reach_h`` m of every row of ``q`` horizontally (Dykstra's projection) and
    ``reach_v`` m vertically (clipped), inside the box ``[lo, hi] (3,)`` m; None where no centre is."""
    z_lo, z_hi = max(lo[2], float(np.max(q[:, 2])) - reach_v), min(hi[2], float(np.min(q[:, 2])) + reach_v)
    if z_lo > z_hi:
        return None
    xy, ok = _project_discs_box(nominal[:2], q[:, :2], reach_h, lo[:2], hi[:2])
    if not ok:
        return None
    return np.array([xy[0], xy[1], float(np.clip(nominal[2], z_lo, z_hi))])


def _project_discs_box(point, centres, radius, lo, hi, iterations: int = 300):
    """Dykstra's projection of ``point (2,)`` onto the intersection of the discs ``centres (K, 2)``
    of ``radius`` and the box ``[lo, hi] (2,)``; returns (point, whether it lies in every set)."""
    sets = len(centres) + 1
    x = np.asarray(point, dtype=np.float64).copy()
    corrections = np.zeros((sets, 2))
    for _ in range(iterations):
        before = x.copy()
        for i in range(sets):
            y = x + corrections[i]
            if i == len(centres):
                proj = np.clip(y, lo, hi)
            else:
                v = y - centres[i]
                n = np.linalg.norm(v)
                proj = y if n <= radius else centres[i] + v * (radius / n)
            corrections[i] = y - proj
            x = proj
        if np.max(np.abs(x - before)) < 1e-10:
            break
    ok = bool(
        np.all(x >= lo - 1e-9)
        and np.all(x <= hi + 1e-9)
        and np.all(np.linalg.norm(centres - x, axis=-1) <= radius * (1.0 + 1e-9) + 1e-9)
    )
    return x, ok


def _minimax_centre(points: np.ndarray, iterations: int = 400) -> np.ndarray:
    """``(2,)``: an approximate centre of the smallest disc holding ``points (K, 2)`` (Badoiu-Clarkson)."""
    c = points.mean(axis=0)
    for i in range(1, iterations + 1):
        far = points[np.argmax(np.sum((points - c) ** 2, axis=-1))]
        c = c + (far - c) / (i + 1.0)
    return c


__all__ = ["min_power_speed", "path_min_distances", "reachable_centre"]
