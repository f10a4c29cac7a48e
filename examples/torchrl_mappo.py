"""TorchRL MAPPO on the multi-agent SwarmCB env: one shared policy for every UAV, a centralised critic.

One self-contained script to copy: its boilerplate (arguments, seeding, the evaluation loop) is repeated in
every example on purpose.

The PettingZoo parallel env (K = 4 UAVs ``uav_0 .. uav_3``, which TorchRL's ``PettingZooWrapper``
puts in one group named ``"uav"``) with the paper's team reward (``SharedRewardWrapper``; the bare
parallel env pays each UAV only its own energy and penalty terms, without the secrecy rate).  Each
UAV acts from its own observation plus its one-hot index through one shared-parameter Tanh-Normal
policy (``MultiAgentMLP(share_params=True)``); the critic reads the global state
(``return_state=True``) and gives every UAV the same value.  Collection with
``torchrl.collectors.Collector`` (what ``SyncDataCollector`` is called since TorchRL 0.15), GAE and
``ClipPPOLoss``, after TorchRL's multi-agent PPO tutorial.  Finally the deterministic policy
(``tanh(loc)``) flies fresh episodes seeded 4_000_000_000 + i and the script prints the mean
per-slot secrecy rate (the info key ``secrecy_rate``, under ``("uav", "info")``).

Run:   python examples/torchrl_mappo.py --total-frames 20000 --seed 0
Time:  the default 20_000 frames (200 episodes) took 76 s wall (65 s CPU) on this 2-core machine
       with other work beside it (load ~3-4), 133 s at load ~6; it printed
       ``evaluated secrecy rate: 0.928 bps/Hz per slot over 5 episodes`` with --seed 0.
       ``--total-frames 400 --frames-per-batch 200 --minibatch-size 100 --epochs 1 --eval-episodes 1``
       takes about 7 s, most of it importing TorchRL.
The result line also gives, on the same episodes, all-zero actions (hover, every weight 0.5) and
uniformly random actions (:func:`swarm_env.evaluation.baseline_secrecy`): read the trained figure against them.
"""

import argparse
import random
import time
import warnings

import numpy as np
import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.data.replay_buffers import ReplayBuffer
from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
from torchrl.data.replay_buffers.storages import LazyTensorStorage
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from swarm_env import SharedRewardWrapper, SwarmConfig, parallel_env
from swarm_env.evaluation import baseline_secrecy

warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested")  # it tests 1.24.3; ours works

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--total-frames", type=int, default=20_000, help="env steps (swarm slots) to train on")
parser.add_argument("--frames-per-batch", type=int, default=1_000, help="env steps per PPO iteration")
parser.add_argument("--seed", type=int, default=0)
parser.add_argument("--num-uavs", type=int, default=4)
parser.add_argument("--eval-episodes", type=int, default=5)
parser.add_argument("--epochs", type=int, default=4, help="PPO epochs per batch")
parser.add_argument("--minibatch-size", type=int, default=250, help="env steps per minibatch")
parser.add_argument("--lr", type=float, default=3e-4)
parser.add_argument("--gamma", type=float, default=0.99)
parser.add_argument("--lmbda", type=float, default=0.95)
parser.add_argument("--clip-epsilon", type=float, default=0.2)
parser.add_argument("--entropy-coeff", type=float, default=1e-3)
args = parser.parse_args()

random.seed(args.seed)
np.random.seed(args.seed)
torch.manual_seed(args.seed)
torch.set_num_threads(1)  # small networks: threads only add overhead on 2 cores

config = SwarmConfig(num_uavs=args.num_uavs)


def make_env() -> PettingZooWrapper:
    return PettingZooWrapper(SharedRewardWrapper(parallel_env(config)), return_state=True)


env = make_env()
env.set_seed(args.seed)
group = "uav"  # the wrapper groups agents by their name's prefix: {"uav": ["uav_0", ..., "uav_3"]}
assert list(env.group_map) == [group], env.group_map
n_agents = len(env.group_map[group])
obs_dim = env.observation_spec[group, "observation"].shape[-1]  # 4K + 6
act_dim = env.full_action_spec[group, "action"].shape[-1]  # 4
state_dim = env.observation_spec["state"].shape[-1]  # 3K + 2


# ---- policy: one MLP shared by every UAV, (observation, UAV index) -> (loc, scale) of a Tanh-Normal in [-1, 1]^4.
# The one-hot UAV index matters: the observation carries no agent identity, so a shared deterministic
# policy without it sends every UAV to the same spot (they stack up and collide, the secrecy rate collapses).
class WithAgentIndex(nn.Module):
    def forward(self, obs: torch.Tensor) -> torch.Tensor:  # (..., K, D) -> (..., K, D + K)
        return torch.cat([obs, torch.eye(n_agents).expand(*obs.shape[:-1], n_agents)], dim=-1)


policy_net = nn.Sequential(
    WithAgentIndex(),
    MultiAgentMLP(
        n_agent_inputs=obs_dim + n_agents,
        n_agent_outputs=2 * act_dim,
        n_agents=n_agents,
        centralized=False,
        share_params=True,
        depth=2,
        num_cells=128,
        activation_class=nn.Tanh,
    ),
    NormalParamExtractor(scale_mapping="biased_softplus_0.5"),  # initial std 0.5: less flying into the walls
)
policy = ProbabilisticActor(
    TensorDictModule(policy_net, in_keys=[(group, "observation")], out_keys=[(group, "loc"), (group, "scale")]),
    spec=env.full_action_spec_unbatched,
    in_keys=[(group, "loc"), (group, "scale")],
    out_keys=[(group, "action")],
    distribution_class=TanhNormal,
    distribution_kwargs={"low": -1.0, "high": 1.0},
    return_log_prob=True,
    log_prob_key=(group, "action_log_prob"),
)


# ---- centralised critic: the global state (UAV positions, eavesdropper) -> one value, copied to every UAV
class StateCritic(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.mlp = nn.Sequential(
            nn.Linear(state_dim, 128), nn.Tanh(), nn.Linear(128, 128), nn.Tanh(), nn.Linear(128, 1)
        )

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        value = self.mlp(state)  # (..., 1)
        return value.unsqueeze(-2).expand(*value.shape[:-1], n_agents, 1)  # (..., K, 1), as the rewards


critic = TensorDictModule(StateCritic(), in_keys=["state"], out_keys=[(group, "state_value")])

# ---- collector, buffer, loss (PPO clip + GAE over the per-UAV team rewards)
collector = Collector(
    env,
    policy,
    frames_per_batch=args.frames_per_batch,
    total_frames=args.total_frames,
    auto_register_policy_transforms=False,
)  # a feed-forward policy needs no InitTracker
buffer = ReplayBuffer(
    storage=LazyTensorStorage(args.frames_per_batch),
    sampler=SamplerWithoutReplacement(),
    batch_size=args.minibatch_size,
)
loss_module = ClipPPOLoss(
    policy,
    critic,
    clip_epsilon=args.clip_epsilon,
    entropy_coeff=args.entropy_coeff,
    loss_critic_type="l2",
    normalize_advantage=True,
    normalize_advantage_exclude_dims=(-2,),
)  # normalise over the batch, per UAV
loss_module.set_keys(
    reward=(group, "reward"),
    action=(group, "action"),
    value=(group, "state_value"),
    sample_log_prob=(group, "action_log_prob"),
    done=(group, "done"),
    terminated=(group, "terminated"),
)  # per-agent done: the rewards' shape
loss_module.make_value_estimator(ValueEstimators.GAE, gamma=args.gamma, lmbda=args.lmbda)
optimizer = torch.optim.Adam(loss_module.parameters(), args.lr)

start = time.time()
frames = 0
for iteration, batch in enumerate(collector):
    with torch.no_grad():
        loss_module.value_estimator(
            batch, params=loss_module.critic_network_params, target_params=loss_module.target_critic_network_params
        )
    buffer.extend(batch.reshape(-1))
    for _ in range(args.epochs):
        for _ in range(args.frames_per_batch // args.minibatch_size):
            losses = loss_module(buffer.sample())
            loss = losses["loss_objective"] + losses["loss_critic"] + losses["loss_entropy"]
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(policy.parameters(), 1.0)  # apart: the critic's large gradients
            nn.utils.clip_grad_norm_(critic.parameters(), 1.0)  # would otherwise shrink the actor's
            optimizer.step()
    collector.update_policy_weights_()
    frames += batch.numel()
    secrecy = batch["next", group, "info", "secrecy_rate"][:, 0].mean().item()
    reward = batch["next", group, "reward"][:, 0].mean().item()
    print(
        f"iter {iteration:3d}  frames {frames:6d}  team reward/slot {reward:7.3f}  "
        f"secrecy rate/slot {secrecy:.3f}  ({time.time() - start:.0f} s)",
        flush=True,
    )
collector.shutdown()

# ---- evaluation: the deterministic policy on fresh seeded episodes (not the project's 3_000_000_000 + i)
eval_env = make_env()
seeds = [4_000_000_000 + i for i in range(args.eval_episodes)]
rates = []
with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
    for seed in seeds:
        first = eval_env.reset(seed=seed)
        episode = eval_env.rollout(config.episode_length, policy, auto_reset=False, tensordict=first)
        rates.append(episode["next", group, "info", "secrecy_rate"][:, 0].mean().item())  # same for every UAV
# The same episodes without learning: what every learned figure is read against.
base = baseline_secrecy(config, seeds)
print(
    f"evaluated secrecy rate: {np.mean(rates):.3f} bps/Hz per slot over {len(seeds)} episodes "
    f"(seeds {seeds[0]}..{seeds[-1]}); on the same episodes all-zero actions (hover) "
    f"{base['zero']:.3f}, uniformly random actions {base['random']:.3f}"
)
