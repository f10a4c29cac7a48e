"""How precisely must a swarm place its UAVs?  The causal controller with its moves perturbed.

Every slot, each UAV's planned move gets an independent Gaussian error of ``sigma`` metres per axis
(added to the velocity-mode action, so the env flies the perturbed move and pays it), the controller
re-plans from where the swarm actually is, and the secrecy rate per slot is averaged.  This is the
precision a policy's actions need: an error of ``sigma`` per slot is what an imprecise actor adds.

Run: ``python studies/precision.py [--uavs 8] [--episodes 2] [--sigmas 0 1e-4 3e-4 1e-3 3e-3 1e-2]``
(about 2 s per episode at K = 8).  Seeds ``--seed-base + i`` (default 12345, not evaluation seeds).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from swarm_env import FlatSwarmEnv, SwarmConfig
from swarm_env.controllers.causal import CausalController


def perturbed_secrecy(cfg: SwarmConfig, sigma: float, episodes: int, seed_base: int) -> float:
    """Mean secrecy rate per slot (bps/Hz) of the causal controller with ``sigma`` m of move error per axis."""
    env, controller = FlatSwarmEnv(cfg), CausalController(cfg, seed=0)
    scale = np.array([cfg.max_speed_horizontal, cfg.max_speed_horizontal, cfg.max_speed_vertical]) * cfg.slot_duration
    rng = np.random.default_rng(5)
    secrecy = []
    for i in range(episodes):
        env.reset(seed=seed_base + i)
        controller.reset()
        for _ in range(cfg.episode_length):
            positions, _, eve = env.joint_state()
            action = controller.act(positions, eve).astype(np.float64)
            action[:, :3] += rng.normal(0.0, sigma, (cfg.num_uavs, 3)) / scale
            _, _, _, _, info = env.step(action.reshape(-1).astype(np.float32))
            secrecy.append(info["secrecy_rate"])
    return float(np.mean(secrecy))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--uavs", type=int, default=8)
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument("--seed-base", type=int, default=12345)
    p.add_argument("--sigmas", type=float, nargs="+", default=[0.0, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2])
    args = p.parse_args()
    torch.set_num_threads(1)
    cfg = SwarmConfig(num_uavs=args.uavs)
    print("| move error per axis (mm) | secrecy rate (bps/Hz per slot) |\n|---|---|")
    for sigma in args.sigmas:
        print(f"| {sigma * 1e3:g} | {perturbed_secrecy(cfg, sigma, args.episodes, args.seed_base):.3f} |", flush=True)


if __name__ == "__main__":
    main()
