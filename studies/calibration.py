"""Calibration of the default scenario: random swarm, 0.5 m linear arrays, and the upper bound.

Averages the secrecy rate over eavesdropper positions uniform in its region.
Run: ``python studies/calibration.py`` (prints a table; takes a few seconds).
"""

from __future__ import annotations

import numpy as np

from swarm_env import SwarmConfig
from swarm_env import physics as P


def main(samples: int = 20_000, seed: int = 0) -> None:
    cfg = SwarmConfig()
    k = cfg.num_uavs
    rng = np.random.default_rng(seed)
    eve = np.concatenate(
        [
            rng.uniform([cfg.eve_area_x[0], cfg.eve_area_y[0]], [cfg.eve_area_x[1], cfg.eve_area_y[1]], (samples, 2)),
            np.zeros((samples, 1)),
        ],
        axis=-1,
    )
    low, high = (np.array(b) for b in cfg.uav_bounds)
    pos = rng.uniform(low, high, (samples, k, 3))
    weights = rng.uniform(0.0, 1.0, (samples, k))
    print(f"random positions and weights: {P.secrecy_metrics(pos, weights, eve, cfg).secrecy_rate.mean():.3f} bps/Hz")
    centre = (low + high) / 2
    for axis, name in enumerate("xyz"):
        line = np.tile(centre, (k, 1))
        line[:, axis] += (np.arange(k) - (k - 1) / 2) * 0.5
        rate = P.secrecy_metrics(line[None], np.ones((1, k)), eve, cfg).secrecy_rate.mean()
        print(f"0.5 m linear array along {name}, weights 1: {rate:.3f} bps/Hz")
    bound = P.secrecy_rate_upper_bound(line, np.ones(k), cfg)
    print(f"upper bound log2(1 + P_U g_bs K / sigma^2): {float(bound):.3f} bps/Hz")


if __name__ == "__main__":
    main()
