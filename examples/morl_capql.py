"""MORL-Baselines' CAPQL, unmodified, on the vector-reward env ``SwarmCB-MO-Flat-v0``: one weight-conditioned
policy for the whole front of secrecy rate against flight energy.

One self-contained script to copy.  ``gymnasium.make("SwarmCB-MO-Flat-v0", num_uavs=4)`` is the paper's single-agent
setting (velocity mode) paying the vector ``(secrecy rate bps/Hz, -energy / E_scale, -penalty)`` per slot
(``swarm_env.objectives``; E_scale: the whole swarm hovering for one slot).  CAPQL (Lu et al. 2023, SAC
conditioned on the weight vector) trains on it for ``--total-steps`` slots; then its deterministic policy flies
``--eval-episodes`` fresh episodes (seeds 4_000_000_000 + i) at each of ``--weights`` equally spaced weight
vectors, and the script prints, in the plane of the paper's two objectives (mean secrecy per slot, mean
``-energy / E_scale`` per slot), the hypervolume (MORL-Baselines' ``hypervolume``, pymoo's indicator) against the
reference point (0 bps/Hz, -1.5: 1.5x the hovering swarm's energy) and the expected utility over 11 equally
spaced weights, for CAPQL's points and for hand-made policies on the same episodes: hovering (all-zero actions,
every weight 0.5) and the causal controller (``swarm_env.controllers.causal``, the project's ceiling).

Run:   python examples/morl_capql.py --total-steps 5000 --seed 0
Time:  see docs/clients.md (measured there, with what ran beside it).
"""

import argparse
import time

import gymnasium
import numpy as np
import torch
from morl_baselines.common.evaluation import seed_everything
from morl_baselines.common.performance_indicators import expected_utility, hypervolume
from morl_baselines.common.weights import equally_spaced_weights
from morl_baselines.multi_policy.capql.capql import CAPQL

import swarm_env  # noqa: F401  (registers SwarmCB-MO-Flat-v0)
from swarm_env import SwarmConfig
from swarm_env.controllers.causal import CausalController
from swarm_env.evaluation import evaluate_controller
from swarm_env.objectives import OBJECTIVES

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--total-steps", type=int, default=5_000, help="env steps (swarm slots) to train on")
parser.add_argument("--seed", type=int, default=0)
parser.add_argument("--num-uavs", type=int, default=4)
parser.add_argument("--eval-episodes", type=int, default=2)
parser.add_argument("--weights", type=int, default=5, help="equally spaced weight vectors CAPQL is evaluated at")
parser.add_argument("--learning-starts", type=int, default=1_000)
args = parser.parse_args()
if args.learning_starts < 128:  # CAPQL samples batches of 128 from the first update on
    parser.error(f"--learning-starts must be at least CAPQL's batch size 128, got {args.learning_starts}")
if args.weights < 3:  # fewer weights than objectives take pymoo 0.6.2's reduction path, which fails
    parser.error(f"--weights must be at least 3 (one per objective), got {args.weights}")

torch.set_num_threads(1)  # small networks: threads only add overhead on 2 cores
REFERENCE = np.array([0.0, -1.5])  # (secrecy bps/Hz, -energy / E_scale)
SEEDS = [4_000_000_000 + i for i in range(args.eval_episodes)]
assert OBJECTIVES[:2] == ("secrecy_rate", "neg_energy")

# CAPQL's seed reaches only its numpy generator: seed torch, random and numpy (MORL-Baselines' seed_everything), the
# action space (its warm-up samples it) and the env's first reset (its later unseeded resets follow from it).
seed_everything(args.seed)
env = gymnasium.make("SwarmCB-MO-Flat-v0", num_uavs=args.num_uavs)
env.action_space.seed(args.seed)
env.reset(seed=args.seed)
agent = CAPQL(env, learning_starts=args.learning_starts, log=False, seed=args.seed, device="cpu")
start = time.time()
agent.train(total_timesteps=args.total_steps, eval_env=gymnasium.make("SwarmCB-MO-Flat-v0"), ref_point=np.zeros(3))
print(f"trained {args.total_steps} steps in {time.time() - start:.0f} s", flush=True)


def vector_per_slot(policy) -> np.ndarray:
    """The mean per-slot vector reward of ``policy(obs)`` over the evaluation episodes."""
    eval_env = gymnasium.make("SwarmCB-MO-Flat-v0", num_uavs=args.num_uavs)
    totals = []
    for seed in SEEDS:
        obs, _ = eval_env.reset(seed=seed)
        rewards, done = [], False
        while not done:
            obs, vector, terminated, truncated, _ = eval_env.step(policy(obs))
            rewards.append(vector)
            done = terminated or truncated
        totals.append(np.mean(rewards, axis=0))
    return np.mean(totals, axis=0)


capql = [vector_per_slot(lambda o, w=w: agent.eval(o, w)) for w in equally_spaced_weights(3, n=args.weights)]
hover = vector_per_slot(lambda o: np.zeros(env.action_space.shape, np.float32))
swarm = SwarmConfig(num_uavs=args.num_uavs)
causal_runs = evaluate_controller(swarm, CausalController(swarm), len(SEEDS), seed_base=SEEDS[0])
causal = np.array(
    [
        np.mean([r["secrecy_rate"] for r in causal_runs]),
        -np.mean([r["energy_j"] for r in causal_runs]) / swarm.energy_scale,
    ]
)
utility_weights = equally_spaced_weights(2, n=11)


def scores(points) -> str:
    plane = [np.asarray(p)[:2] for p in points]
    return f"hypervolume {hypervolume(REFERENCE, plane):.3f}, expected utility {expected_utility(plane, utility_weights):.3f}"


for w, p in zip(equally_spaced_weights(3, n=args.weights), capql):
    print(f"CAPQL at w = {np.round(w, 2)}: secrecy {p[0]:.3f} bps/Hz, energy {-p[1]:.3f} x hover, penalty {-p[2]:.3f}")
print(f"front scores in the (secrecy, -energy / E_scale) plane, reference point {REFERENCE.tolist()}:")
print(f"  hovering swarm: {scores([hover])}")
print(f"  causal controller: {scores([causal])}")
print(f"CAPQL front ({args.weights} weights, {len(SEEDS)} episodes each): {scores(capql)}")
