"""End-fire null formations: compact lines whose array factor has a multiple zero at the eavesdropper.

Pure numpy, no state, no random numbers.  Geometry (see ``swarm_env.physics._array_factor``):
the env steers the beam at the BS from the array centre, so a UAV at offset ``d_k`` from the
centre contributes ``exp(j c_p d_k . (u - u_B))`` towards a unit direction ``u``.  Put every UAV
on a line through the centre along ``e = u_E`` (the direction of the eavesdropper, "end-fire"),
``d_k = (x_k - mean x) e``; then towards ``u`` the phase is ``x_k c_p (e . u - cos gamma)``,
``gamma`` the angle eavesdropper-array-BS, and towards the eavesdropper itself it is
``alpha x_k`` with ``alpha = c_p (1 - cos gamma)`` rad/m.

**Mixed-radix lines.**  Write K as a product of factors ``f_1 ... f_n`` (odd primes first, then
the 2s: ``K = 2^p`` gives n = p twos, ``K = 12`` gives (3, 2, 2)) and place the UAVs at
``x = sum_i l_i Delta_i``, ``l_i in {0, ..., f_i - 1}`` (for ``K = 2^p``: the 2^p subset sums of
the p spacings).  By pattern multiplication

    AF(alpha') = exp(j phi) prod_i sum_{l < f_i} exp(j alpha' l Delta_i),

and factor i vanishes at ``alpha' = alpha`` when ``f_i alpha Delta_i`` is a multiple of ``2 pi``
that is not a multiple of ``2 pi f_i`` (for ``f = 2``: ``Delta`` an odd multiple of
``pi / alpha``).  A design with q such "zeroing" factors has a q-fold zero in ``alpha'``.  The
eavesdropper sits where the end-fire phase ``e . u`` is stationary (``1 - e . u ~ delta^2 / 2``
for a move of ``delta`` rad as seen from the array), so its ~5 m move in a slot shifts
``alpha'`` only to second order and the q-fold zero keeps ``|AF| ~ prod_i eps_i`` tiny.

**Odd factors.**  An f-element uniform factor (spacing ``Delta``, ``f alpha Delta`` a multiple of
``2 pi`` but not of ``2 pi f``) has a simple zero.  For f = 5 and 7 a symmetric factor does
better: elements at ``0, +-a_1, ..., +-a_m`` (``m = (f - 1) / 2``) give the real factor
``1 + 2 sum_i cos(alpha' a_i)``, and ``m`` free ``a_i`` can zero it and its first ``m - 1``
derivatives in ``alpha'``: a zero of order m (2 for f = 5, 3 for f = 7, or 2 where the order-3
solve finds nothing), found by Newton's method from a grid of starts (:func:`symmetric_factor`).
So K = 5 gets a double zero, K = 7 a triple one, K = 3 and K = 6's factor 3 a simple one.

**Spacing.**  The spacings are super-increasing,
``Delta_1 >= D`` and ``Delta_{i+1} >= sum_{j <= i} (f_j - 1) Delta_j + D``, so the sorted
positions are at least ``D`` apart (``D`` = the minimum spacing, a bit over ``D_min``); each
zeroing spacing is the smallest admissible multiple of its unit ``2 pi / (f_i alpha)`` above that
floor, a non-zeroing ("compact") spacing is the floor itself.  Near the BS direction
(``gamma -> 0``) the unit ``lambda / (2 (1 - cos gamma))`` grows without bound and the full design
stops fitting: :func:`best_line` then makes factors compact from the start of the chain.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass

import numpy as np


def line_factors(num_uavs: int) -> tuple[int, ...]:
    """The radices of the mixed-radix line for K UAVs: K's odd prime factors (descending), then its 2s.

    ``line_factors(8) == (2, 2, 2)``, ``line_factors(12) == (3, 2, 2)``, ``line_factors(1) == ()``.
    """
    if isinstance(num_uavs, bool) or not isinstance(num_uavs, (int, np.integer)) or num_uavs < 1:
        raise ValueError(f"num_uavs must be an integer >= 1, got {num_uavs!r}")
    k, twos, odd = int(num_uavs), 0, []
    while k % 2 == 0:
        k //= 2
        twos += 1
    f = 3
    while f * f <= k:
        while k % f == 0:
            odd.append(f)
            k //= f
        f += 2
    if k > 1:
        odd.append(k)
    return tuple(sorted(odd, reverse=True)) + (2,) * twos


@dataclass(frozen=True)
class LineDesign:
    """One mixed-radix line.

    factors (n,): the radices f_i; elements: per factor its ``f_i`` element positions m (sorted, from 0;
    uniform factors ``l Delta_i``); orders (n,): the order of each factor's zero at ``alpha`` (0 for a
    compact factor); positions (K,) m: the sorted positions along the line, centred (mean 0);
    alpha rad/m: the phase rate towards the eavesdropper the zeros are placed at.
    """

    factors: tuple[int, ...]
    elements: tuple[np.ndarray, ...]
    orders: tuple[int, ...]
    positions: np.ndarray
    alpha: float

    @property
    def zeroing(self) -> np.ndarray:
        """(n,) bool: whether factor i vanishes at ``alpha``."""
        return np.array([o > 0 for o in self.orders], dtype=bool)

    @property
    def zeros(self) -> int:
        """The number of zeroing factors."""
        return int(np.sum(self.zeroing))

    @property
    def order(self) -> int:
        """The order of the array factor's zero at ``alpha`` (the sum of the factors' orders)."""
        return int(sum(self.orders))

    @property
    def spacings(self) -> np.ndarray:
        """(n,) m: each factor's least gap between consecutive elements."""
        return np.array([float(np.min(np.diff(y))) for y in self.elements])

    @property
    def length(self) -> float:
        """m, from the first UAV to the last."""
        return float(self.positions[-1] - self.positions[0]) if self.positions.size else 0.0


def _check_positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return value


def line_positions(elements) -> np.ndarray:
    """``(prod f_i,)`` m: the sorted, centred mixed-radix sums ``sum_i y_{i, l_i}`` of the factors'
    element positions ``elements`` (a sequence of 1-D arrays)."""
    x = np.zeros(1)
    for y in elements:
        x = (x[None, :] + np.asarray(y, dtype=np.float64)[:, None]).reshape(-1)
    x = np.sort(x)
    return x - x.mean()


_GAP_GRID = 1.01  # symmetric factors are solved for gaps on a geometric grid (cached) and used for any gap below


def symmetric_factor(f: int, gap: float) -> tuple[np.ndarray, int] | None:
    """``(theta (f,) rad, order)``: a symmetric f-element factor (f = 5 or 7) whose
    ``sum_l exp(j t theta_l)`` has a zero of the highest order found (``(f - 1) / 2``, else one less,
    at least 2) at ``t = 1``, consecutive elements at least ``gap`` rad apart, the shortest found; None
    if none.  Solutions are computed for the next grid value ``>= gap`` (ratio 1.01) and cached."""
    if f not in (5, 7):
        raise ValueError(f"symmetric factors are solved for f = 5 or 7, got {f!r}")
    gap = _check_positive("gap", gap)
    index = math.ceil(math.log(gap) / math.log(_GAP_GRID) - 1e-9)
    return _symmetric_factor_cached(f, index)


@functools.lru_cache(maxsize=4096)
def _symmetric_factor_cached(f: int, index: int):
    gap = _GAP_GRID**index
    m = (f - 1) // 2
    for order in range(m, 1, -1):
        a = _solve_symmetric(m, gap, order)
        if a is not None:
            theta = np.concatenate([-a[::-1], [0.0], a])
            return theta, order
    return None


def _solve_symmetric(m: int, gap: float, order: int, iterations: int = 60) -> np.ndarray | None:
    """``(m,)`` increasing ``a_i >= gap`` apart (and from 0) zeroing ``G(t) = 1 + 2 sum cos(t a_i)`` and its
    first ``order - 1`` derivatives at t = 1 (``G^(r) = 2 sum a_i^r cos(a_i + r pi / 2)``), the
    shortest of the Newton (pseudo-inverse) solutions from a grid of starts; None if none converged."""
    n, reach = {2: (16, 2.0 * np.pi), 3: (12, 4.0 * np.pi)}.get(m, (5, 2.0 * np.pi))
    grid = np.meshgrid(*[np.linspace(0.0, reach, n, endpoint=False)] * m, indexing="ij")
    a = np.cumsum(gap + np.stack([g.reshape(-1) for g in grid], axis=-1), axis=-1)  # (S, m)
    r = np.arange(order)

    def residual(a):
        scale = a[:, -1:, None]  # rows scaled by a_m^r for conditioning
        phase = a[:, :, None] + r * (np.pi / 2.0)
        power = (a[:, :, None] / scale) ** r
        e = (r == 0) * 1.0 + 2.0 * np.sum(power * np.cos(phase), axis=1)
        dpower = r * (a[:, :, None] / scale) ** np.maximum(r - 1, 0) / scale
        jac = np.transpose(2.0 * (dpower * np.cos(phase) - power * np.sin(phase)), (0, 2, 1))
        return e, jac

    for _ in range(iterations):
        e, jac = residual(a)
        a = a - np.clip((np.linalg.pinv(jac) @ e[..., None])[..., 0], -0.5, 0.5)
    e, _ = residual(a)
    gaps = np.diff(np.concatenate([np.zeros((len(a), 1)), a], axis=1), axis=1)
    ok = (np.abs(e).max(axis=1) < 1e-10) & (gaps.min(axis=1) >= gap * (1.0 - 1e-9))
    if not ok.any():
        return None
    a = a[ok]
    return a[np.argmin(a[:, -1])]


def line_design(
    num_uavs: int, alpha: float, spacing: float, zeros: int | None = None, extra: tuple[int, ...] | None = None
) -> LineDesign:
    """The mixed-radix line for K UAVs with ``zeros`` zeroing factors (default: all of them).

    alpha rad/m: ``c_p (1 - cos gamma)``; spacing m: the minimum distance D between neighbours;
    zeros: the last ``zeros`` factors of :func:`line_factors` are zeroing, the others compact;
    extra: per zeroing factor (in chain order), how many admissible multiples above the smallest
    to skip (0 = the shortest line; other values trade length for the BS directivity; ignored for
    the symmetric factors of 5 and 7).
    """
    factors = line_factors(num_uavs)
    alpha = _check_positive("alpha", alpha)
    spacing = _check_positive("spacing", spacing)
    n = len(factors)
    zeros = n if zeros is None else int(zeros)
    if not 0 <= zeros <= n:
        raise ValueError(f"zeros must lie in [0, {n}] for K = {num_uavs}, got {zeros!r}")
    extra = (0,) * zeros if extra is None else tuple(int(e) for e in extra)
    if len(extra) != zeros or any(e < 0 for e in extra):
        raise ValueError(f"extra must hold {zeros} non-negative integers, got {extra!r}")
    elements, orders = [], []
    span = 0.0  # the extent of the factors before this one
    for i, f in enumerate(factors):
        floor = span + spacing  # every gap of this factor's elements, so the line's sorted gaps are >= spacing
        y, order = np.arange(f) * floor, 0
        if i >= n - zeros:
            solved = symmetric_factor(f, alpha * floor) if f in (5, 7) else None
            if solved is not None:
                theta, order = solved
                y = (theta - theta[0]) / alpha
            else:
                unit = 2.0 * math.pi / (f * alpha)
                m = max(1, math.ceil(floor / unit - 1e-12))
                skip = extra[i - (n - zeros)]
                while m % f == 0 or skip > 0:  # admissible multiples are those not divisible by f
                    if m % f != 0:
                        skip -= 1
                    m += 1
                y, order = np.arange(f) * (m * unit), 1
        elements.append(y)
        orders.append(order)
        span += float(y[-1])
    return LineDesign(factors, tuple(elements), tuple(orders), line_positions(elements), alpha)


def line_array_factor(design: LineDesign, alpha_prime) -> np.ndarray:
    """``(...)`` complex: the closed form ``prod_i sum_l exp(j alpha' y_il)`` times the centring phase
    ``exp(-j alpha' sum_i mean_l y_il)``, i.e. ``sum_k exp(j alpha' x_k)`` of the design's positions,
    at ``alpha' (...)`` rad/m."""
    a = np.asarray(alpha_prime, dtype=np.float64)
    shift = sum(float(np.mean(y)) for y in design.elements)
    out = np.exp(-1j * a * shift)
    for y in design.elements:
        out = out * np.sum(np.exp(1j * a[..., None] * y), axis=-1)
    return out


def endfire_offsets(design: LineDesign, direction: np.ndarray) -> np.ndarray:
    """``(K, 3)`` m: the design's positions laid along the unit ``direction (3,)`` (the array centre at 0)."""
    e = np.asarray(direction, dtype=np.float64)
    return design.positions[:, None] * (e / np.linalg.norm(e))[None, :]


def fits(offsets: np.ndarray, low: np.ndarray, high: np.ndarray, margin: float) -> bool:
    """Whether some centre puts every ``offsets (K, 3)`` m inside ``[low + margin, high - margin]``."""
    extent = offsets.max(axis=0) - offsets.min(axis=0)
    return bool(np.all(extent <= (np.asarray(high) - np.asarray(low)) - 2.0 * margin))


def best_line(
    num_uavs: int,
    alpha: float,
    spacing: float,
    direction: np.ndarray,
    low,
    high,
    margin: float,
    max_length: float,
    choices: int = 1,
    score=None,
    slack: float = 0.5,
) -> LineDesign:
    """The design with the most zeroing factors whose line is at most ``max_length`` m long and fits the box.

    With ``choices > 1`` every combination of the first ``choices`` admissible multiples of the
    zeroing spacings is tried and ``score(design) -> float`` (higher is better) picks among those
    that fit and are at most ``slack`` m longer than the shortest; by default the shortest line.  Falls back to the all-compact line (no zeroing factor) when
    nothing else fits; that one must fit (``ValueError`` otherwise).
    """
    n = len(line_factors(num_uavs))
    for zeros in range(n, -1, -1):
        found = []
        for extra in itertools.product(range(max(1, choices)), repeat=zeros):
            design = line_design(num_uavs, alpha, spacing, zeros, extra)
            if design.length <= max_length + 1e-12 and fits(endfire_offsets(design, direction), low, high, margin):
                found.append(design)
        if found:
            shortest = min(found, key=lambda d: d.length)
            if score is None or len(found) == 1:
                return shortest
            return max((d for d in found if d.length <= shortest.length + slack), key=score)
    raise ValueError(f"even the compact line of {num_uavs} UAVs at spacing={spacing} m does not fit the area")


__all__ = [
    "LineDesign",
    "best_line",
    "endfire_offsets",
    "fits",
    "line_array_factor",
    "line_design",
    "line_factors",
    "line_positions",
    "symmetric_factor",
]
