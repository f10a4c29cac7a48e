"""CleanRL-style single-file TD3 on the natively batched SwarmCB vector env (the whole swarm as one agent).

One self-contained script to copy: its boilerplate (arguments, seeding, the evaluation loop) is repeated in
every example on purpose.

``swarm_env.vector.SwarmVectorEnv(num_envs=8, num_uavs=4)`` is a ``gymnasium.vector.VectorEnv`` of 8
flat envs stepped as one batch (observation the state s = (q, q_E^xy), action every UAV's
(v_x, v_y, v_z, weight) concatenated, reward the team reward of eq. (20)).  Everything else is in
this file, after CleanRL's ``td3_continuous_action.py``: the actor, the twin critics, the replay
buffer and the TD3 update (target policy smoothing, clipped double Q, delayed actor updates).

Autoreset: the env uses Gymnasium's default ``NEXT_STEP`` mode.  The step after an env's episode
ended resets that env: it ignores the action, returns the new episode's first observation and
reward 0.  That step is no transition, so it is not stored (``autoreset`` below).  Episodes end by
truncation only (100 slots, never terminated), so every stored transition bootstraps
(``done = terminated``); the final observation of an episode is the ``next_obs`` of its last real
step, as NEXT_STEP returns it before the reset.

Then the deterministic actor flies fresh episodes seeded 4_000_000_000 + i (one batch of
``--eval-episodes`` envs) and the script prints the mean per-slot secrecy rate (info key
``secrecy_rate``, bps/Hz).

Run:   python examples/cleanrl_td3_vector.py --total-steps 40000 --seed 0
       (steps are env transitions summed over the 8 envs: 40_000 = 5_000 batched steps = 400 episodes)
Time:  the default 40_000 steps (9_000 gradient steps) took 80 s wall (66 s CPU) on this 2-core
       machine with other work beside it (load ~3-4), 199 s at load ~6; it printed
       ``evaluated secrecy rate: 0.906 bps/Hz per slot over 5 episodes`` with --seed 0.
       ``--total-steps 400 --learning-starts 200 --batch-size 32 --eval-episodes 1`` takes about 3 s.
The result line also gives, on the same episodes, all-zero actions (hover, every weight 0.5) and
uniformly random actions (:func:`swarm_env.evaluation.baseline_secrecy`): read the trained figure against them.
"""

import argparse
import random
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from swarm_env.evaluation import baseline_secrecy
from swarm_env.vector import SwarmVectorEnv

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--total-steps", type=int, default=40_000, help="env transitions, summed over the envs")
parser.add_argument("--seed", type=int, default=0)
parser.add_argument("--num-envs", type=int, default=8)
parser.add_argument("--num-uavs", type=int, default=4)
parser.add_argument("--eval-episodes", type=int, default=5)
parser.add_argument("--buffer-size", type=int, default=100_000)
parser.add_argument("--learning-starts", type=int, default=4_000, help="random-action transitions first")
parser.add_argument("--gradient-steps", type=int, default=2, help="TD3 updates per batched env step")
parser.add_argument("--batch-size", type=int, default=256)
parser.add_argument("--learning-rate", type=float, default=3e-4)
parser.add_argument("--gamma", type=float, default=0.99)
parser.add_argument("--tau", type=float, default=0.005)
parser.add_argument("--exploration-noise", type=float, default=0.1)
parser.add_argument("--policy-noise", type=float, default=0.2)
parser.add_argument("--noise-clip", type=float, default=0.5)
parser.add_argument("--policy-frequency", type=int, default=2)
args = parser.parse_args()

random.seed(args.seed)
np.random.seed(args.seed)
torch.manual_seed(args.seed)
torch.set_num_threads(1)  # small networks: threads only add overhead on 2 cores
rng = np.random.default_rng(args.seed)
device = torch.device("cpu")

envs = SwarmVectorEnv(num_envs=args.num_envs, num_uavs=args.num_uavs)  # autoreset_mode NEXT_STEP
obs_dim = envs.single_observation_space.shape[0]  # 3K + 2
act_dim = envs.single_action_space.shape[0]  # 4K, in [-1, 1]


class Actor(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.fc1, self.fc2, self.fc_mu = nn.Linear(obs_dim, 256), nn.Linear(256, 256), nn.Linear(256, act_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.fc_mu(F.relu(self.fc2(F.relu(self.fc1(x))))))  # the action box is [-1, 1]


class QNetwork(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.fc1, self.fc2, self.fc3 = nn.Linear(obs_dim + act_dim, 256), nn.Linear(256, 256), nn.Linear(256, 1)

    def forward(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return self.fc3(F.relu(self.fc2(F.relu(self.fc1(torch.cat([x, a], 1))))))


class ReplayBuffer:
    """A ring buffer of (obs, action, reward, next_obs, terminated) rows."""

    def __init__(self, size: int) -> None:
        self.obs = np.zeros((size, obs_dim), np.float32)
        self.next_obs = np.zeros((size, obs_dim), np.float32)
        self.actions = np.zeros((size, act_dim), np.float32)
        self.rewards = np.zeros((size, 1), np.float32)
        self.dones = np.zeros((size, 1), np.float32)
        self.size, self.pos, self.full = size, 0, False

    def add(self, obs, next_obs, actions, rewards, dones) -> None:
        for row in range(len(obs)):
            self.obs[self.pos], self.next_obs[self.pos], self.actions[self.pos] = obs[row], next_obs[row], actions[row]
            self.rewards[self.pos], self.dones[self.pos] = rewards[row], dones[row]
            self.pos = (self.pos + 1) % self.size
            self.full = self.full or self.pos == 0

    def sample(self, batch_size: int):
        idx = rng.integers(0, self.size if self.full else self.pos, batch_size)
        return [
            torch.as_tensor(a[idx], device=device)
            for a in (self.obs, self.actions, self.rewards, self.next_obs, self.dones)
        ]


actor, target_actor = Actor().to(device), Actor().to(device)
qf1, qf2, qf1_target, qf2_target = (QNetwork().to(device) for _ in range(4))
target_actor.load_state_dict(actor.state_dict())
qf1_target.load_state_dict(qf1.state_dict())
qf2_target.load_state_dict(qf2.state_dict())
q_optimizer = torch.optim.Adam(list(qf1.parameters()) + list(qf2.parameters()), lr=args.learning_rate)
actor_optimizer = torch.optim.Adam(actor.parameters(), lr=args.learning_rate)
rb = ReplayBuffer(args.buffer_size)

start = time.time()
obs, _ = envs.reset(seed=args.seed)  # env i gets seed + i; later episodes continue each env's stream
autoreset = np.zeros(args.num_envs, dtype=bool)  # True: this env's next step is NEXT_STEP's reset step
episode_secrecy, episode_slots, finished = np.zeros(args.num_envs), np.zeros(args.num_envs), []
global_step, updates = 0, 0
while global_step < args.total_steps:
    # ---- act: random until learning starts, then the actor plus Gaussian exploration noise
    if global_step < args.learning_starts:
        actions = rng.uniform(-1.0, 1.0, (args.num_envs, act_dim)).astype(np.float32)
    else:
        with torch.no_grad():
            actions = actor(torch.as_tensor(obs, device=device)).cpu().numpy()
        actions = np.clip(actions + rng.normal(0.0, args.exploration_noise, actions.shape), -1.0, 1.0)
    next_obs, rewards, terminations, truncations, infos = envs.step(actions)

    # ---- store the real transitions only: an env that was resetting ignored its action
    real = ~autoreset
    rb.add(obs[real], next_obs[real], actions[real], rewards[real], terminations[real])
    global_step += int(real.sum())
    episode_secrecy[real] += infos["secrecy_rate"][real]
    episode_slots[real] += 1
    for i in np.flatnonzero(terminations | truncations):
        finished.append(episode_secrecy[i] / episode_slots[i])
        episode_secrecy[i] = episode_slots[i] = 0
        if len(finished) % 40 == 0:
            print(
                f"step {global_step:6d}  episodes {len(finished):4d}  secrecy rate/slot (last 40) "
                f"{np.mean(finished[-40:]):.3f}  ({time.time() - start:.0f} s)",
                flush=True,
            )
    autoreset = terminations | truncations
    obs = next_obs

    # ---- TD3 updates
    if global_step < args.learning_starts:
        continue
    for _ in range(args.gradient_steps):
        b_obs, b_actions, b_rewards, b_next_obs, b_dones = rb.sample(args.batch_size)
        with torch.no_grad():
            noise = (torch.randn_like(b_actions) * args.policy_noise).clamp(-args.noise_clip, args.noise_clip)
            next_actions = (target_actor(b_next_obs) + noise).clamp(-1.0, 1.0)
            next_q = torch.min(qf1_target(b_next_obs, next_actions), qf2_target(b_next_obs, next_actions))
            target_q = b_rewards + (1.0 - b_dones) * args.gamma * next_q
        qf_loss = F.mse_loss(qf1(b_obs, b_actions), target_q) + F.mse_loss(qf2(b_obs, b_actions), target_q)
        q_optimizer.zero_grad()
        qf_loss.backward()
        q_optimizer.step()
        updates += 1

        if updates % args.policy_frequency == 0:
            actor_loss = -qf1(b_obs, actor(b_obs)).mean()
            actor_optimizer.zero_grad()
            actor_loss.backward()
            actor_optimizer.step()
            with torch.no_grad():
                for net, target in ((actor, target_actor), (qf1, qf1_target), (qf2, qf2_target)):
                    for p, tp in zip(net.parameters(), target.parameters()):
                        tp.mul_(1.0 - args.tau).add_(args.tau * p)
print(f"trained {global_step} steps, {updates} gradient steps in {time.time() - start:.0f} s", flush=True)

# ---- evaluation: the deterministic actor on fresh seeded episodes (not the project's 3_000_000_000 + i)
seeds = [4_000_000_000 + i for i in range(args.eval_episodes)]
eval_envs = SwarmVectorEnv(num_envs=len(seeds), num_uavs=args.num_uavs)
obs, _ = eval_envs.reset(seed=seeds)  # a list: env i gets seeds[i]
slot_rates = []
for _ in range(eval_envs.config.episode_length):  # exactly one episode per env, no autoreset step
    with torch.no_grad():
        actions = actor(torch.as_tensor(obs, device=device)).cpu().numpy()
    obs, rewards, terminations, truncations, infos = eval_envs.step(actions)
    slot_rates.append(infos["secrecy_rate"])
assert truncations.all()
rates = np.mean(slot_rates, axis=0)  # per episode: mean over its slots
# The same episodes without learning: what every learned figure is read against.
base = baseline_secrecy(eval_envs.config, seeds)
print(
    f"evaluated secrecy rate: {np.mean(rates):.3f} bps/Hz per slot over {len(seeds)} episodes "
    f"(seeds {seeds[0]}..{seeds[-1]}); on the same episodes all-zero actions (hover) "
    f"{base['zero']:.3f}, uniformly random actions {base['random']:.3f}"
)
