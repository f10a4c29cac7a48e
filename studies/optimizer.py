"""The per-step optimiser against the analytic bound, with and without the oracle.

One seeded evaluation episode per K (the first of :data:`train.evaluate.EVAL_SEED_BASE`),
default optimiser arguments, one torch thread.  Prints per K: the mean secrecy rate per
slot, the mean analytic bound log2(1 + P_U g_bs K / sigma^2) at the positions flown, the
lowest per-slot ratio of the two, seconds per slot, and the secrecy rate when the
optimiser plans against the eavesdropper's position at decision time (no oracle).
Run: ``python studies/optimizer.py [K ...]`` (default K = 4 8 16; ~10-30 s per K).
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch

from swarm_env import FlatSwarmEnv, SwarmConfig
from swarm_env import physics as P
from swarm_env.controllers.optimizer import PerStepOptimizer
from train.evaluate import EVAL_SEED_BASE


def measure(num_uavs: int, oracle: bool = True) -> dict[str, float]:
    """Fly one evaluation episode with the optimiser; per-slot means and the seconds per slot."""
    cfg = SwarmConfig(num_uavs=num_uavs)
    env = FlatSwarmEnv(cfg)
    env.reset(seed=EVAL_SEED_BASE)
    optimizer = PerStepOptimizer(cfg)
    secrecy, bound, done, start = [], [], False, time.perf_counter()
    while not done:
        positions, _weights, eve_now = env.joint_state()
        action = optimizer.act(positions, env.next_eve_position() if oracle else eve_now)
        _, _, terminated, truncated, info = env.step(action.reshape(-1))
        done = terminated or truncated
        new, weights, _ = env.joint_state()
        secrecy.append(info["secrecy_rate"])
        bound.append(float(P.secrecy_rate_upper_bound(new, weights, cfg)))
    seconds = (time.perf_counter() - start) / len(secrecy)
    ratio = np.array(secrecy) / np.array(bound)
    return {
        "secrecy": float(np.mean(secrecy)),
        "bound": float(np.mean(bound)),
        "min_ratio": float(ratio.min()),
        "s_per_slot": seconds,
    }


def main(ks: list[int]) -> None:
    torch.set_num_threads(1)
    print("| K | secrecy (bps/Hz) | bound (bps/Hz) | lowest slot ratio | s per slot | secrecy without oracle |")
    print("|---|---|---|---|---|---|")
    for k in ks:
        with_oracle, without = measure(k), measure(k, oracle=False)
        print(
            f"| {k} | {with_oracle['secrecy']:.3f} | {with_oracle['bound']:.3f} | {with_oracle['min_ratio']:.4f} | "
            f"{with_oracle['s_per_slot']:.3f} | {without['secrecy']:.3f} |"
        )


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [4, 8, 16])
