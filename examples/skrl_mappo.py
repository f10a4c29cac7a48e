"""skrl's MAPPO (or IPPO) on the PettingZoo parallel env: one policy shared by every UAV, a value on the global state.

One self-contained script to copy: its boilerplate (arguments, seeding, the evaluation loop) is repeated in
every example on purpose.

``SharedRewardWrapper(parallel_env(SwarmConfig(num_uavs=4)))`` through skrl's ``wrap_env(..., wrapper="pettingzoo")``:
each UAV observes its own ``(4K + 6,)`` vector, acts ``(v_x, v_y, v_z, weight)`` and gets the team reward of eq. (20).
MAPPO's value sees ``env.state()`` (the paper's s = (q, q_E^xy)); ``--algo ippo`` gives each UAV a value on its own
observation.  The same ``Policy`` and ``Value`` instances go to every agent, so all UAVs share them.  Then the
deterministic policy (the Gaussian's mean) flies fresh episodes seeded 4_000_000_000 + i and the script prints the
mean per-slot secrecy rate.

Two workarounds for skrl 2.1.1, both of which reproduce on PettingZoo's own ``rps_v2``:

- ``MultiAgentCfg.expand`` rejects the config's default empty dicts (``observation_preprocessor_kwargs`` and the
  others: ``Specified keys (set()) do not match possible agents``), so every dict field is given per agent;
- IPPO allocates a ``states`` tensor from ``state_spaces`` even though its values do not read it, so
  ``state_spaces`` is passed to it too.

Run:   python examples/skrl_mappo.py --timesteps 2000 --seed 0 [--algo ippo]
Time:  see docs/clients.md (measured there, with what ran beside it).
"""

import argparse
import dataclasses
import time

import numpy as np
import torch
from skrl.envs.wrappers.torch import wrap_env
from skrl.memories.torch import RandomMemory
from skrl.models.torch import DeterministicMixin, GaussianMixin, Model
from skrl.multi_agents.torch.ippo import IPPO, IPPO_CFG
from skrl.multi_agents.torch.mappo import MAPPO, MAPPO_CFG
from skrl.trainers.torch import SequentialTrainer
from skrl.utils import set_seed
from torch import nn

from swarm_env import SharedRewardWrapper, SwarmConfig, parallel_env
from swarm_env.evaluation import baseline_secrecy

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--timesteps", type=int, default=20_000, help="env steps (swarm slots) to train on")
parser.add_argument("--algo", choices=("mappo", "ippo"), default="mappo")
parser.add_argument("--seed", type=int, default=0)
parser.add_argument("--num-uavs", type=int, default=4)
parser.add_argument("--eval-episodes", type=int, default=5)
parser.add_argument("--rollouts", type=int, default=200, help="env steps per update (two episodes)")
args = parser.parse_args()

torch.set_num_threads(1)  # small networks: threads only add overhead on 2 cores
set_seed(args.seed)
config = SwarmConfig(num_uavs=args.num_uavs)
env = wrap_env(SharedRewardWrapper(parallel_env(config)), wrapper="pettingzoo")
agents = env.possible_agents


class Policy(GaussianMixin, Model):
    def __init__(self, observation_space, action_space, device):
        Model.__init__(self, observation_space=observation_space, action_space=action_space, device=device)
        GaussianMixin.__init__(self, clip_actions=True)
        self.net = nn.Sequential(
            nn.Linear(self.num_observations, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, 4)
        )
        self.log_std = nn.Parameter(torch.full((self.num_actions,), -0.5))

    def compute(self, inputs, role):
        return self.net(inputs["observations"]), {"log_std": self.log_std}


class Value(DeterministicMixin, Model):
    def __init__(self, observation_space, device, use_state):
        space = observation_space
        Model.__init__(self, observation_space=space, state_space=space, action_space=None, device=device)
        DeterministicMixin.__init__(self)
        self.key = "states" if use_state else "observations"
        size = int(np.prod(space.shape))
        self.net = nn.Sequential(nn.Linear(size, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, 1))

    def compute(self, inputs, role):
        return self.net(inputs[self.key]), {}


mappo = args.algo == "mappo"
policy = Policy(env.observation_space(agents[0]), env.action_space(agents[0]), env.device)
value = Value(env.state_space(agents[0]) if mappo else env.observation_space(agents[0]), env.device, use_state=mappo)
models = {uid: {"policy": policy, "value": value} for uid in agents}
memories = {uid: RandomMemory(memory_size=args.rollouts, num_envs=env.num_envs, device=env.device) for uid in agents}

cfg_class = MAPPO_CFG if mappo else IPPO_CFG
cfg = cfg_class(rollouts=args.rollouts, learning_epochs=5, mini_batches=4, learning_rate=3e-4)
for field in dataclasses.fields(cfg):  # workaround 1: every dict field given per agent
    if isinstance(getattr(cfg, field.name), dict) and field.name != "experiment":
        setattr(cfg, field.name, {uid: dict(getattr(cfg, field.name)) for uid in agents})
cfg.experiment.write_interval = 0
cfg.experiment.checkpoint_interval = 0
common = dict(
    possible_agents=agents,
    models=models,
    memories=memories,
    observation_spaces={uid: env.observation_space(uid) for uid in agents},
    state_spaces={uid: env.state_space(uid) for uid in agents},  # workaround 2: IPPO needs them too
    action_spaces={uid: env.action_space(uid) for uid in agents},
    device=env.device,
    cfg=cfg,
)
agent = MAPPO(**common) if mappo else IPPO(**common)
trainer = SequentialTrainer(env=env, agents=agent, cfg={"timesteps": args.timesteps, "disable_progressbar": True})
start = time.time()
trainer.train()
print(f"trained {args.timesteps} steps in {time.time() - start:.0f} s", flush=True)

# ---- evaluation: the deterministic policy on fresh seeded episodes (not the project's 3_000_000_000 + i)
eval_env = parallel_env(config)
seeds = [4_000_000_000 + i for i in range(args.eval_episodes)]
rates = []
for seed in seeds:
    obs, _ = eval_env.reset(seed=seed)
    slot_rates = []
    while eval_env.agents:
        with torch.no_grad():
            actions = {
                a: policy.compute({"observations": torch.as_tensor(o[None])}, "policy")[0][0].clamp(-1, 1).numpy()
                for a, o in obs.items()
            }
        obs, _, _, _, infos = eval_env.step(actions)
        slot_rates.append(infos[agents[0]]["secrecy_rate"])
    rates.append(np.mean(slot_rates))
base = baseline_secrecy(config, seeds)
print(
    f"evaluated secrecy rate: {np.mean(rates):.3f} bps/Hz per slot over {len(seeds)} episodes "
    f"(seeds {seeds[0]}..{seeds[-1]}); on the same episodes all-zero actions (hover) "
    f"{base['zero']:.3f}, uniformly random actions {base['random']:.3f}"
)
