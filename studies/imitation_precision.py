"""How precisely can a network imitate the causal controller?  Held-out error of behaviour cloning, in metres.

Fits an MLP actor (the TD3 actor, :class:`agents.networks.MLPActor`) by mean squared error to the causal
controller's demonstrations (:func:`train.demonstrations.causal_demonstrations`, the env's velocity-mode
actions) on ``--train-episodes`` episodes, then reports on ``--test-episodes`` held-out episodes the RMS
error of the UAV moves it would fly (action error times the speed limit times the slot), per axis, over
the slots after the first three (the gathering).  Compare it with ``studies/precision.py``: the move
error a swarm can afford.

Run: ``python studies/imitation_precision.py [--observation paper|phase] [--train-episodes 100]
[--steps 20000]`` (a few minutes on one core).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from agents.networks import MLPActor
from swarm_env import SwarmConfig
from train.demonstrations import causal_demonstrations


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--observation", default="phase", choices=("paper", "phase"))
    p.add_argument("--train-episodes", type=int, default=100)
    p.add_argument("--test-episodes", type=int, default=5)
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--hidden", type=int, default=256)
    args = p.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = SwarmConfig(observation=args.observation)
    t0 = time.perf_counter()
    train = causal_demonstrations(cfg, args.train_episodes, seed=1)
    test = causal_demonstrations(cfg, args.test_episodes, seed=2)  # other seeds: held-out episodes
    x, y = torch.as_tensor(train["obs"]), torch.as_tensor(train["action"])
    xt, yt = torch.as_tensor(test["obs"]), torch.as_tensor(test["action"])
    actor = MLPActor(x.shape[1], y.shape[1], (args.hidden, args.hidden))
    opt = torch.optim.Adam(actor.parameters(), lr=1e-3)
    scale = np.tile([cfg.max_speed_horizontal] * 2 + [cfg.max_speed_vertical, 0.0], cfg.num_uavs) * cfg.slot_duration
    steady = np.tile(np.arange(cfg.episode_length) >= 3, args.test_episodes)
    print(f"demonstrations: {len(x)} training rows, {len(xt)} held-out rows ({time.perf_counter() - t0:.0f} s)")
    print("| steps | train MSE | held-out RMS move error, m (x, y, z) | held-out RMS, m |\n|---|---|---|---|")
    for step in range(1, args.steps + 1):
        idx = torch.randint(0, len(x), (256,))
        loss = ((actor(x[idx]) - y[idx]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % (args.steps // 4) == 0:
            with torch.no_grad():
                err = ((actor(xt) - yt).numpy() * scale)[steady].reshape(-1, cfg.num_uavs, 4)[..., :3]
            axes = np.sqrt((err**2).mean(axis=(0, 1)))
            print(
                f"| {step} | {loss.item():.2e} | {', '.join(f'{a:.4f}' for a in axes)} | "
                f"{np.sqrt((err**2).mean()):.4f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
