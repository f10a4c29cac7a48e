"""Table II's constants written out as numbers and the paper's equations worked term by term: the independent
truths the tests compare the package with (never its own derived properties or functions)."""

from __future__ import annotations

import math

import numpy as np

F_C, C_LIGHT = 2.4e9, 299_792_458.0
LAMBDA = C_LIGHT / F_C  # 0.1249 m
C_P = 2.0 * math.pi / LAMBDA
SIGMA2 = 10.0 ** ((-97.0 - 30.0) / 10.0)  # W
P_MAX = 0.1  # W per UAV
BS = np.array([250.0, 250.0, 10.0])
W_N, RHO, DISC, SOLIDITY = 19.6, 1.225, 0.503, 0.05
V0, U_TIP, D0 = 4.03, 120.0, 0.6
P_I = (1.0 + 0.1) * W_N**1.5 / math.sqrt(2.0 * RHO * DISC)  # eq. (15): 85.98 W
P_0 = 0.012 / 8.0 * RHO * SOLIDITY * DISC * 300.0**3 * 0.4**3  # eq. (15): 79.86 W


def level_power_by_hand(v: float) -> float:
    """Eq. (14), term by term, for horizontal speed ``v`` m/s."""
    induced = P_I * math.sqrt(math.sqrt(1.0 + v**4 / (4.0 * V0**4)) - v**2 / (2.0 * V0**2))
    profile = P_0 * (1.0 + 3.0 * v**2 / U_TIP**2)
    parasite = 0.5 * D0 * RHO * SOLIDITY * DISC * v**3
    return induced + profile + parasite


def channel_by_hand(centre: np.ndarray, receiver: np.ndarray) -> float:
    """Eqs. (3)-(6): Al-Hourani LoS probability at the elevation in degrees, mu_1 = 1 dB, mu_2 = 20 dB, alpha = 2."""
    d = float(np.linalg.norm(centre - receiver))
    elevation = math.degrees(math.asin((centre[2] - receiver[2]) / d))
    p_los = 1.0 / (1.0 + 9.61 * math.exp(-0.16 * (elevation - 9.61)))
    excess = p_los * 10.0**0.1 + (1.0 - p_los) * 10.0**2.0
    return 1.0 / (excess * (4.0 * math.pi * F_C * d / C_LIGHT) ** 2)


def rate_by_hand(power: float, channel: float, gain: float) -> float:
    """Eqs. (7)/(13)."""
    return math.log2(1.0 + power * channel * gain / SIGMA2)
