"""Steps per second of one env with random actions (K = 8 by default).

Run: ``python benchmarks/env_steps.py [--uavs 8] [--steps 5000]``.  Reports the
bare parallel env, the env with ``SharedRewardWrapper``, and ``FlatSwarmEnv``.
Actions are pre-sampled so the figure is the env's cost, not the sampler's.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from swarm_env import FlatSwarmEnv, SharedRewardWrapper, SwarmConfig, parallel_env


def steps_per_second(env, actions, flat: bool) -> float:
    env.reset(seed=0)
    start = time.perf_counter()
    for a in actions:
        if flat:
            _, _, _, trunc, _ = env.step(a.reshape(-1))
            if trunc:
                env.reset()
        else:
            env.step(dict(zip(env.possible_agents, a)))
            if not env.agents:
                env.reset()
    return len(actions) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--uavs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=5000)
    args = parser.parse_args()
    cfg = SwarmConfig(num_uavs=args.uavs)
    actions = np.random.default_rng(0).uniform(-1, 1, (args.steps, args.uavs, 4)).astype(np.float32)
    for name, env, flat in [
        ("parallel env", parallel_env(config=cfg), False),
        ("parallel env + SharedRewardWrapper", SharedRewardWrapper(parallel_env(config=cfg)), False),
        ("parallel env + difference rewards", SharedRewardWrapper(parallel_env(config=cfg), mode="difference"), False),
        ("FlatSwarmEnv", FlatSwarmEnv(cfg), True),
    ]:
        print(f"{name:<38} K={args.uavs}: {steps_per_second(env, actions, flat):8.0f} steps/s")


if __name__ == "__main__":
    main()
