"""Time one learner update for GDMTD3 and TD3 at the paper's K=8 sizes.

obs_dim = 3K + 2 = 26, act_dim = 4K = 32, batch 128, T = 4, 2 CPU threads.
Also times Mish variants (forward+backward at 128x256), which motivated
agents.networks.mish. Usage::

    PYTHONPATH=. python benchmarks/profile_update.py [--updates 200]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
import torch.nn.functional as F

from agents import ReplayBuffer, make_gdmtd3, make_td3, mish


def random_buffer(obs_dim: int, act_dim: int, n: int, capacity: int, seed: int = 0) -> ReplayBuffer:
    """A replay buffer holding ``n`` random transitions (normal observations and rewards, uniform actions in
    [-1, 1], none terminal): what an update's cost is timed on."""
    buf = ReplayBuffer(obs_dim, act_dim, capacity, seed=seed)
    rng = np.random.default_rng(seed)
    buf.add(
        rng.standard_normal((n, obs_dim)),
        rng.uniform(-1, 1, (n, act_dim)),
        rng.standard_normal(n),
        rng.standard_normal((n, obs_dim)),
        np.zeros(n),
    )
    return buf


def time_fn(fn, n: int, warmup: int = 20, repeats: int = 5) -> float:  # type: ignore[no-untyped-def]
    """Seconds per call: best of ``repeats`` blocks of ``n // repeats`` calls
    (timeit's convention: the minimum is the least contended estimate on a shared box)."""
    for _ in range(warmup):
        fn()
    per = max(n // repeats, 1)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(per):
            fn()
        best = min(best, (time.perf_counter() - t0) / per)
    return best


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--updates", type=int, default=400)
    p.add_argument("--threads", type=int, default=2)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    obs_dim, act_dim, batch = 26, 32, 128

    x = (torch.randn(batch, 256) * 3).requires_grad_()
    g = torch.ones(batch, 256)
    for name, f in [("F.mish", F.mish), ("x*tanh(softplus(x))", mish)]:
        dt = time_fn(lambda: f(x).backward(g), 500)
        print(f"mish {name:22s} fwd+bwd 128x256: {dt * 1e6:7.1f} us")

    buf = random_buffer(obs_dim, act_dim, 5_000, 10_000)
    batches = [buf.sample(batch) for _ in range(64)]
    for name, agent in [
        ("GDMTD3 (T=4)", make_gdmtd3(obs_dim, act_dim, denoising_steps=4)),
        ("TD3", make_td3(obs_dim, act_dim)),
    ]:
        i = 0

        def step() -> None:
            nonlocal i
            agent.update(batches[i % len(batches)])
            i += 1

        # Blocks of 40 (even) so, with policy_delay=2, each mixes critic-only and critic+actor updates equally.
        dt = time_fn(step, args.updates, repeats=max(args.updates // 40, 1))
        obs1 = np.zeros(obs_dim, dtype=np.float32)
        dta = time_fn(lambda: agent.act(obs1, explore=True), 500)
        print(f"{name:14s} update: {dt * 1e3:6.2f} ms  ({1 / dt:7.1f} updates/s)   act(1 obs): {dta * 1e3:5.2f} ms")


if __name__ == "__main__":
    main()
