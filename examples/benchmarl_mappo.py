"""BenchMARL MAPPO on the multi-agent SwarmCB env (``swarm_env.clients.benchmarl``).

One self-contained script to copy: its boilerplate (arguments, seeding, the evaluation loop) is repeated in
every example on purpose.

A BenchMARL ``Experiment`` trains MAPPO (``MappoConfig``: one shared Tanh-Normal MLP policy for every
UAV, a centralised MLP critic on the global state) on ``SwarmCBTask.SWARMCB`` (K = 4 UAVs, the paper's
team reward via ``SharedRewardWrapper``), on the CPU, for a small budget of ``--frames`` env steps
(``--envs`` seeded copies batched in a ``SerialEnv``), with BenchMARL's own evaluation, loggers and
checkpoints off (``--csv`` writes BenchMARL's CSV logs to a temporary folder instead).  Finally the
trained policy, deterministic (the Tanh-Normal's mode), flies fresh episodes seeded 4_000_000_000 + i
(not the project's evaluation seeds 3_000_000_000 + i) and the script prints, as its last line, the
per-slot secrecy rate (info key ``secrecy_rate``; mean over slots, then over episodes)::

    evaluated secrecy rate: X.XXX bps/Hz per slot over N episodes (seeds A..B)

Install: pip install torch==2.13.0 && pip install -e '.[benchmarl]'   (its own venv: BenchMARL 1.5.2 needs
         torchrl < 0.12, the dev extra torchrl >= 0.14)
Run:     python examples/benchmarl_mappo.py --frames 10000 --seed 0
Time:    about 130 s on this 2-core machine (CPU torch 2.13.0, other work beside it) for the default
         10_000 frames (100 episodes of 100 slots in 5 iterations: 90 s) plus ~10 s of imports and 10
         evaluation episodes; it printed 0.256 bps/Hz.  ``--frames 2000 --frames-per-batch 1000
         --eval-episodes 1`` takes about 40 s.  The result line also prints, on the same evaluation episodes,
         all-zero actions (hover, every weight 0.5) and uniformly random actions: a
         budget this small does not learn (30_000 frames in batches of 6_000, 7 minutes here, gave 0.130).
"""

import argparse
import tempfile
import time

import torch
from benchmarl.algorithms import MappoConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig
from torchrl.envs.utils import ExplorationType, set_exploration_type

from swarm_env import SwarmConfig
from swarm_env.clients.benchmarl import SwarmCBTask
from swarm_env.evaluation import baseline_secrecy

EVAL_SEED_BASE = 4_000_000_000
torch.set_num_threads(1)  # the networks are small: more threads only contend on a small CPU


def make_experiment(args, save_folder: str) -> Experiment:
    task = SwarmCBTask.SWARMCB.get_task({"num_uavs": args.num_uavs, "episode_length": args.episode_length})
    config = ExperimentConfig.get_from_yaml()
    config.sampling_device = config.train_device = config.buffer_device = "cpu"
    config.max_n_frames, config.max_n_iters = args.frames, None
    config.on_policy_collected_frames_per_batch = args.frames_per_batch
    config.on_policy_n_envs_per_worker = args.envs
    config.on_policy_minibatch_size = min(400, args.frames_per_batch)
    config.on_policy_n_minibatch_iters = args.minibatch_iters
    config.lr = args.lr
    config.evaluation = config.render = False
    config.loggers = ["csv"] if args.csv else []
    config.create_json = config.checkpoint_at_end = False
    config.checkpoint_interval = 0
    config.save_folder = save_folder
    return Experiment(
        task=task,
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=args.seed,
        config=config,
    )


@torch.no_grad()
def evaluate(experiment: Experiment, episodes: int) -> tuple[float, list[int]]:
    """Mean per-slot secrecy rate of the deterministic policy on fresh episodes seeded 4e9 + i."""
    seeds = [EVAL_SEED_BASE + i for i in range(episodes)]
    rates = []
    for seed in seeds:
        env = experiment.task.get_env_fun(num_envs=1, continuous_actions=True, seed=seed, device="cpu")()
        # rollout() would reset again without a seed (the next episode of the chain): reset with it here.
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            td = env.rollout(
                experiment.max_steps, policy=experiment.policy, auto_reset=False, tensordict=env.reset(seed=seed)
            )
        # The swarm's secrecy rate is in every UAV's info; each row of td is one slot.
        rates.append(td["next", "uav", "info", "secrecy_rate"][:, 0].mean().item())
        env.close()
    return sum(rates) / len(rates), seeds


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=10_000, help="env steps to train for")
    p.add_argument("--frames-per-batch", type=int, default=2_000, help="env steps per MAPPO iteration")
    p.add_argument("--envs", type=int, default=10, help="env copies batched for collection")
    p.add_argument("--minibatch-iters", type=int, default=15, help="minibatch updates per iteration")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--num-uavs", type=int, default=4)
    p.add_argument("--episode-length", type=int, default=100)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--csv", action="store_true", help="keep BenchMARL's CSV logger (in a temporary folder)")
    args = p.parse_args()

    start = time.time()
    with tempfile.TemporaryDirectory(prefix="benchmarl-swarmcb-") as folder:
        experiment = make_experiment(args, folder)
        experiment.run()
        print(
            f"trained {experiment.total_frames} frames in {experiment.n_iters_performed} iterations "
            f"in {time.time() - start:.0f} s",
            flush=True,
        )
        rate, seeds = evaluate(experiment, args.eval_episodes)
    # The same episodes without learning: what every learned figure is read against.
    base = baseline_secrecy(SwarmConfig(num_uavs=args.num_uavs, episode_length=args.episode_length), seeds)
    print(
        f"evaluated secrecy rate: {rate:.3f} bps/Hz per slot over {len(seeds)} episodes "
        f"(seeds {seeds[0]}..{seeds[-1]}); on the same episodes all-zero actions (hover) "
        f"{base['zero']:.3f}, uniformly random actions {base['random']:.3f}"
    )


if __name__ == "__main__":
    main()
