"""Stable-Baselines3 PPO on the multi-agent SwarmCB env: one shared policy flies every UAV.

One self-contained script to copy: its boilerplate (arguments, seeding, the evaluation loop) is repeated in
every example on purpose.

``swarm_env.clients.sb3.sb3_vec_env(config, num_vec_envs=2)`` turns 2 copies of the PettingZoo parallel env
with the team reward (``SharedRewardWrapper``) into one SB3 ``VecEnv`` with 2 * K slots, one per UAV
(observation the UAV's own (4K + 6,) vector, action its (v_x, v_y, v_z, weight), reward the team
reward), so one SB3 policy is trained for every UAV (parameter sharing), seeded by ``PPO(seed=...)``.
``agent_index=True`` appends each slot's one-hot UAV index to its observation: the observation
carries no agent identity, and without it the shared deterministic policy sends every UAV to the same
spot (they stack up and collide; the secrecy rate falls to about 0.1 bps/Hz).  ``sb3_vec_env`` marks the
100-slot episode end as a time limit (``TimeLimit.truncated``), so that SB3 bootstraps there.
Then each UAV of fresh ``SharedRewardWrapper(parallel_env(config))`` episodes, seeded
4_000_000_000 + i, acts from its own observation and index with the deterministic policy, and the script
prints the mean per-slot secrecy rate (the info key ``secrecy_rate``, the same for every UAV).

Run:   python examples/sb3_ppo_multiagent.py --total-steps 200000 --seed 0
       (steps are SB3 timesteps, one per UAV per slot: 200_000 = 50_000 swarm slots with K = 4)
Time:  the default 200_000 steps took 71 s wall (45 s CPU) on this 2-core machine with other work
       beside it (load ~4); it printed ``evaluated secrecy rate: 0.999 bps/Hz per slot over 5 episodes``
       with --seed 0.  ``--total-steps 400 --n-steps 50 --eval-episodes 1`` takes about 3 s.
The result line also gives, on the same episodes, all-zero actions (hover, every weight 0.5) and
uniformly random actions (:func:`swarm_env.evaluation.baseline_secrecy`): read the trained figure against them.
"""

import argparse
import time

import numpy as np
import torch
from stable_baselines3 import PPO

from swarm_env import SharedRewardWrapper, SwarmConfig, parallel_env
from swarm_env.clients.sb3 import sb3_vec_env
from swarm_env.evaluation import baseline_secrecy

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--total-steps", type=int, default=200_000, help="SB3 timesteps: one per UAV per slot")
parser.add_argument("--seed", type=int, default=0)
parser.add_argument("--num-uavs", type=int, default=4)
parser.add_argument("--num-vec-envs", type=int, default=2, help="copies of the swarm env stepped together")
parser.add_argument("--eval-episodes", type=int, default=5)
parser.add_argument("--n-steps", type=int, default=500, help="slots per VecEnv slot per PPO update (5 episodes)")
args = parser.parse_args()

torch.set_num_threads(1)  # small networks: threads only add overhead on 2 cores

config = SwarmConfig(num_uavs=args.num_uavs)
K = config.num_uavs
agent_index = np.eye(K, dtype=np.float32)  # row k: UAV k's one-hot index


vec_env = sb3_vec_env(config, num_vec_envs=args.num_vec_envs, agent_index=True)  # num_vec_envs * K slots
n_steps = max(1, min(args.n_steps, args.total_steps // vec_env.num_envs))
model = PPO(
    "MlpPolicy",
    vec_env,
    n_steps=n_steps,
    batch_size=min(400, n_steps * vec_env.num_envs),
    n_epochs=5,
    gamma=0.99,
    gae_lambda=0.95,
    learning_rate=3e-4,
    seed=args.seed,
    device="cpu",
    verbose=0,
    policy_kwargs={"log_std_init": -1.0},
)  # initial std 0.37: less flying into the walls
start = time.time()
model.learn(total_timesteps=args.total_steps)
print(f"trained {model.num_timesteps} UAV-steps in {time.time() - start:.0f} s", flush=True)

# ---- evaluation: every UAV acts with the shared deterministic policy from (its observation, its index)
eval_env = SharedRewardWrapper(parallel_env(config))
seeds = [4_000_000_000 + i for i in range(args.eval_episodes)]
rates = []
for seed in seeds:
    observations, _ = eval_env.reset(seed=seed)
    slot_rates = []
    while eval_env.agents:
        agents = list(eval_env.agents)
        rows = [np.concatenate([observations[a], agent_index[eval_env.possible_agents.index(a)]]) for a in agents]
        actions, _ = model.predict(np.stack(rows), deterministic=True)  # (K, 4), one row per UAV
        observations, rewards, terminations, truncations, infos = eval_env.step(dict(zip(agents, actions)))
        slot_rates.append(infos[agents[0]]["secrecy_rate"])  # a swarm figure: every UAV's info has it
    rates.append(np.mean(slot_rates))
# The same episodes without learning: what every learned figure is read against.
base = baseline_secrecy(config, seeds)
print(
    f"evaluated secrecy rate: {np.mean(rates):.3f} bps/Hz per slot over {len(seeds)} episodes "
    f"(seeds {seeds[0]}..{seeds[-1]}); on the same episodes all-zero actions (hover) "
    f"{base['zero']:.3f}, uniformly random actions {base['random']:.3f}"
)
