"""RLlib PPO (new API stack) on the unmodified SwarmCB PettingZoo parallel env.

One self-contained script to copy: its boilerplate (arguments, seeding, the evaluation loop) is repeated in
every example on purpose.

What it does
------------
* Registers ``swarm_env.parallel_env(SwarmConfig(num_uavs=4))`` (wrapped in
  ``swarm_env.SharedRewardWrapper``, the paper's team reward, eq. 20; ``--reward own``
  keeps each UAV's own energy/penalty reward instead) through RLlib's stock
  ``ray.rllib.env.wrappers.pettingzoo_env.ParallelPettingZooEnv`` with
  ``ray.tune.registry.register_env``.  No adapter code: the env is used as shipped.
* Trains PPO on RLlib's new API stack (RLModule + Learner, ``MultiAgentEnvRunner``)
  with ONE RLModule ``"shared"`` that every UAV maps to (parameter sharing), the
  local env runner only (``num_env_runners=0``) so it fits a 2-core machine, seeded
  with ``.debugging(seed=...)``.
* Then evaluates the trained RLModule deterministically: ``forward_inference`` on the
  batch of the 4 UAVs' observations, the inference action distribution's
  ``to_deterministic()`` (the Gaussian's mean), on fresh env episodes seeded
  ``4_000_000_000 + i`` (deliberately away from the project's 3_000_000_000+ evaluation
  seeds), and prints one last line::

      evaluated secrecy rate: X.XXX bps/Hz per slot over N episodes (seeds A..B)

  where the per-slot secrecy rate is the env's info key ``secrecy_rate`` (every agent's
  info carries the same swarm value): mean over the slots of an episode, then over episodes.

Install
-------
    pip install torch==2.13.0            # first: keeps the CPU build (unpinned pulls CUDA)
    pip install -e '.[rllib]'            # rllib = ["ray[rllib]==2.61.0", "gymnasium==1.2.2"]

``ray[rllib]`` 2.61.0 pins ``gymnasium==1.2.2`` itself and does not depend on torch, so
the extra only needs those two pins; torch stays whatever was installed first.
Tested with ray 2.61.0, gymnasium 1.2.2, pettingzoo 1.28.0, torch 2.13.0+cpu,
numpy 2.4.6, Python 3.11.

Run
---
    python examples/rllib_ppo.py                      # default budget, --iterations 20
    python examples/rllib_ppo.py --iterations 2 --eval-episodes 2   # smoke test

Measured on a shared, busy 2-core CPU machine (under ``nice``), wall clock including Ray
start-up: the default budget (20 iterations x 2000 env steps = 40k env steps, 160k agent
steps, then 5 evaluation episodes) 145-175 s; ``--iterations 2 --eval-episodes 2`` 20-37 s.
Runs are reproducible for a given ``--seed`` (the script re-executes itself once with
``PYTHONHASHSEED=0``, see ``main``).  The per-iteration "episode return mean" is RLlib's
multi-agent episode return: the sum over the UAVs (4 x the team return with the shared reward).

Results to expect (seed 0, default budget): the summed return climbs from about -1500 to
about -650, but the evaluated secrecy rate falls from 0.337 (untrained module,
``--iterations 0``) to 0.020 bps/Hz per slot: in this short budget PPO learns the energy
term of the team reward, which dwarfs the secrecy term, not the beamforming.  This script
is an integration example, not a tuned baseline.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

EVAL_SEED_BASE = 4_000_000_000
MODULE_ID = "shared"
ENV_NAME = "swarmcb_parallel_v0"


def make_env(num_uavs: int, reward: str):
    """The unmodified PettingZoo parallel env (optionally with the team reward)."""
    import swarm_env
    from swarm_env import SharedRewardWrapper, SwarmConfig

    env = swarm_env.parallel_env(SwarmConfig(num_uavs=num_uavs))
    if reward == "shared":
        env = SharedRewardWrapper(env)
    return env


def build_config(args):
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
    from ray.tune.registry import register_env

    register_env(
        ENV_NAME,
        lambda cfg: ParallelPettingZooEnv(make_env(cfg.get("num_uavs", 4), cfg.get("reward", "shared"))),
    )
    return (
        PPOConfig()
        .api_stack(enable_rl_module_and_learner=True, enable_env_runner_and_connector_v2=True)
        .environment(ENV_NAME, env_config={"num_uavs": args.num_uavs, "reward": args.reward})
        .framework("torch")
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1, rollout_fragment_length="auto")
        .learners(num_learners=0)
        .multi_agent(
            policies={MODULE_ID},
            # Every UAV uses the same module (parameter sharing).
            policy_mapping_fn=lambda agent_id, episode, **kwargs: MODULE_ID,
        )
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(
                rl_module_specs={MODULE_ID: RLModuleSpec(model_config={"fcnet_hiddens": [64, 64]})}
            )
        )
        .training(
            train_batch_size_per_learner=args.batch,  # env steps per iteration (x num_uavs agent steps)
            minibatch_size=256,
            num_epochs=5,
            lr=3e-4,
            gamma=0.95,
            lambda_=0.95,
            entropy_coeff=0.0,
            vf_clip_param=100.0,
        )
        .debugging(seed=args.seed, log_level="ERROR")
    )


def evaluate(module, num_uavs: int, reward: str, episodes: int) -> tuple[float, list[int]]:
    """Deterministic rollouts of ``module`` on fresh envs; mean per-slot ``secrecy_rate``."""
    import torch
    from ray.rllib.core import Columns

    dist_cls = module.get_inference_action_dist_cls()
    env = make_env(num_uavs, reward)
    low, high = env.action_space(env.possible_agents[0]).low, env.action_space(env.possible_agents[0]).high
    seeds = [EVAL_SEED_BASE + i for i in range(episodes)]
    per_episode = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        rates = []
        while env.agents:
            agents = list(env.agents)
            batch = torch.from_numpy(np.stack([obs[a] for a in agents]).astype(np.float32))
            with torch.no_grad():
                out = module.forward_inference({Columns.OBS: batch})
            dist = dist_cls.from_logits(out[Columns.ACTION_DIST_INPUTS]).to_deterministic()
            acts = np.clip(dist.sample().cpu().numpy(), low, high)
            obs, _, _, _, infos = env.step({a: acts[i] for i, a in enumerate(agents)})
            rates.append(float(infos[agents[0]]["secrecy_rate"]))
        per_episode.append(float(np.mean(rates)))
    env.close()
    return float(np.mean(per_episode)), seeds


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=20, help="PPO training iterations (budget)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--num-uavs", type=int, default=4)
    parser.add_argument("--reward", choices=("shared", "own"), default="shared")
    parser.add_argument("--batch", type=int, default=2000, help="env steps per training iteration")
    parser.add_argument("--eval-episodes", type=int, default=5)
    args = parser.parse_args(argv)

    if os.environ.get("PYTHONHASHSEED") is None and argv is None:
        # RLlib's multi-agent episode/connector code iterates over *sets* of agent ids, so the
        # order in which the UAVs' rows enter the shared module's batch (and so which UAV gets
        # which Gaussian noise sample) follows Python's randomised str hash: without a fixed
        # hash seed two runs with the same --seed differ.  Re-exec once with it fixed.
        os.environ["PYTHONHASHSEED"] = "0"
        os.execv(sys.executable, [sys.executable, *sys.argv])

    import ray
    import torch

    torch.set_num_threads(1)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    start = time.time()
    try:
        algo = build_config(args).build_algo()
        for it in range(1, args.iterations + 1):
            result = algo.train()
            runners = result.get("env_runners", {})
            ret = runners.get("episode_return_mean", float("nan"))
            steps = result.get("num_env_steps_sampled_lifetime", runners.get("num_env_steps_sampled_lifetime", 0))
            print(
                f"iter {it:3d}  env steps {int(steps):7d}  episode return mean (sum over UAVs) {ret:9.3f}"
                f"  ({time.time() - start:6.1f} s)",
                flush=True,
            )
        module = algo.get_module(MODULE_ID)
        rate, seeds = evaluate(module, args.num_uavs, args.reward, args.eval_episodes)
        algo.stop()
    finally:
        ray.shutdown()
    from swarm_env import SwarmConfig
    from swarm_env.evaluation import baseline_secrecy

    # The same episodes without learning: what every learned figure is read against.
    base = baseline_secrecy(SwarmConfig(num_uavs=args.num_uavs), seeds)
    print(
        f"evaluated secrecy rate: {rate:.3f} bps/Hz per slot over {len(seeds)} episodes "
        f"(seeds {seeds[0]}..{seeds[-1]}); on the same episodes all-zero actions (hover) "
        f"{base['zero']:.3f}, uniformly random actions {base['random']:.3f}"
    )


if __name__ == "__main__":
    main()
