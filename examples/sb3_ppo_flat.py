"""Stable-Baselines3 PPO on the paper's single-agent setting: the whole UAV swarm as one agent.

One self-contained script to copy: its boilerplate (arguments, seeding, the evaluation loop) is repeated in
every example on purpose.

``gymnasium.make("SwarmCB-Flat-v0", num_uavs=4)``: observation the state s = (q, q_E^xy) in
[-1, 1]^(3K + 2), action every UAV's (v_x, v_y, v_z, weight) concatenated, [-1, 1]^(4K), reward the
team reward of eq. (20).  SB3's ``PPO("MlpPolicy", env, seed=...)`` trains it; then the deterministic
policy flies fresh episodes seeded 4_000_000_000 + i and the script prints the mean per-slot
secrecy rate (the env's info key ``secrecy_rate``, bps/Hz).

Run:   python examples/sb3_ppo_flat.py --total-steps 60000 --seed 0
Time:  the default 60_000 steps (600 episodes) took 110 s wall (57 s CPU) on this 2-core machine
       with other work beside it (load ~4.5); it printed
       ``evaluated secrecy rate: 1.013 bps/Hz per slot over 5 episodes`` with --seed 0.
       ``--total-steps 200 --n-steps 200 --eval-episodes 1`` takes about 3 s.
The result line also gives, on the same episodes, all-zero actions (hover, every weight 0.5) and
uniformly random actions (:func:`swarm_env.evaluation.baseline_secrecy`): read the trained figure against them.
"""

import argparse
import time

import gymnasium
import numpy as np
import torch
from stable_baselines3 import PPO

import swarm_env  # noqa: F401  (registers SwarmCB-Flat-v0)
from swarm_env import SwarmConfig
from swarm_env.evaluation import baseline_secrecy

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--total-steps", type=int, default=60_000, help="env steps (swarm slots) to train on")
parser.add_argument("--seed", type=int, default=0)
parser.add_argument("--num-uavs", type=int, default=4)
parser.add_argument("--eval-episodes", type=int, default=5)
parser.add_argument("--n-steps", type=int, default=1_000, help="rollout length per PPO update (10 episodes)")
args = parser.parse_args()

torch.set_num_threads(1)  # small networks: threads only add overhead on 2 cores

env = gymnasium.make("SwarmCB-Flat-v0", num_uavs=args.num_uavs)
model = PPO(
    "MlpPolicy",
    env,
    n_steps=min(args.n_steps, args.total_steps),
    batch_size=100,
    n_epochs=5,
    gamma=0.99,
    gae_lambda=0.95,
    learning_rate=3e-4,
    seed=args.seed,
    device="cpu",
    verbose=0,
)
start = time.time()
model.learn(total_timesteps=args.total_steps)
print(f"trained {model.num_timesteps} steps in {time.time() - start:.0f} s", flush=True)

# ---- evaluation: the deterministic policy on fresh seeded episodes (not the project's 3_000_000_000 + i)
eval_env = gymnasium.make("SwarmCB-Flat-v0", num_uavs=args.num_uavs)
seeds = [4_000_000_000 + i for i in range(args.eval_episodes)]
rates = []
for seed in seeds:
    obs, _ = eval_env.reset(seed=seed)
    slot_rates, done = [], False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = eval_env.step(action)
        slot_rates.append(info["secrecy_rate"])
        done = terminated or truncated
    rates.append(np.mean(slot_rates))
# The same episodes without learning: what every learned figure is read against.
base = baseline_secrecy(SwarmConfig(num_uavs=args.num_uavs), seeds)
print(
    f"evaluated secrecy rate: {np.mean(rates):.3f} bps/Hz per slot over {len(seeds)} episodes "
    f"(seeds {seeds[0]}..{seeds[-1]}); on the same episodes all-zero actions (hover) "
    f"{base['zero']:.3f}, uniformly random actions {base['random']:.3f}"
)
