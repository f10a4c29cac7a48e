"""The learner ablation: what each lever is worth (K = 8, default scenario).

Each arm trains one run (seed 0, ``--episodes`` episodes, 1000 warm-up steps) with ``train.loop.train`` and
evaluates its deterministic policy on 10 *validation* episodes (seeds ``VALIDATION_SEED_BASE + i``: neither
training nor the project's evaluation seeds, so choosing a recipe here does not tune to the evaluation
episodes), then appends one JSON line to ``OUT/results.jsonl``.  Levers: the phase-structure observation
(``env.observation=phase``), the causal controller's demonstrations in the replay buffer
(``demonstrations=100``, DDPGfD), the behaviour-cloning term (``agent.bc_weight``), the actor (diffusion /
MLP) and the setting (flat / ctde / independent).

Run: ``python studies/ablation.py ARM [ARM ...] [--episodes 200] [--out runs/ablation]``; ``--list`` names
the arms.  About 5 min per TD3 arm and 5-10 min per GDMTD3 arm on one core.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from swarm_env.evaluation import VALIDATION_SEED_BASE
from train.config import TrainConfig
from train.evaluate import evaluate, summarise
from train.loop import load_trained, train

PHASE = {"observation": "phase"}
ARMS = {
    "gdmtd3_paper": dict(algo="gdmtd3"),
    "gdmtd3_phase": dict(algo="gdmtd3", env=PHASE),
    "gdmtd3_bc": dict(algo="gdmtd3", demonstrations=100, agent={"bc_weight": 0.4}),
    "gdmtd3_bc_phase": dict(algo="gdmtd3", demonstrations=100, agent={"bc_weight": 0.4}, env=PHASE),
    "gdmtd3_bc4_phase": dict(algo="gdmtd3", demonstrations=100, agent={"bc_weight": 4.0}, env=PHASE),
    "td3_paper": dict(algo="td3"),
    "td3_demos_phase": dict(algo="td3", demonstrations=100, env=PHASE),
    "td3_bc_phase": dict(algo="td3", demonstrations=100, agent={"bc_weight": 0.4}, env=PHASE),
    "td3_bc40_phase": dict(algo="td3", demonstrations=100, agent={"bc_weight": 40.0}, env=PHASE),
    "ctde_td3_paper": dict(algo="td3", setting="ctde"),
    "ctde_td3_bc_phase": dict(algo="td3", setting="ctde", demonstrations=100, agent={"bc_weight": 0.4}, env=PHASE),
    "independent_td3_bc_phase": dict(
        algo="td3", setting="independent", demonstrations=100, agent={"bc_weight": 0.4}, env=PHASE
    ),
}


def run_arm(name: str, episodes: int, out: Path) -> dict:
    arm = ARMS[name]
    cfg = TrainConfig(
        algo=arm["algo"],
        setting=arm.get("setting", "flat"),
        episodes=episodes,
        seed=0,
        eval_every=50,
        eval_episodes=3,
        checkpoint_every=50,
        demonstrations=arm.get("demonstrations", 0),
        env=arm.get("env", {}),
        agent={"learning_starts": 1000, **arm.get("agent", {})},
    )
    run_dir = out / f"{name}_{episodes}"
    start = time.perf_counter()
    train(cfg, run_dir, resume=(run_dir / "config.json").exists(), progress=False)
    seconds = time.perf_counter() - start
    torch.set_num_threads(1)
    env, agent, _ = load_trained(run_dir)
    agent.seed_evaluation()
    s = summarise(evaluate(env, lambda o: agent.act(o, explore=False), 10, seed_base=VALIDATION_SEED_BASE))
    row = {
        "arm": name,
        "episodes": episodes,
        "train_s": round(seconds),
        **{k: round(s[k]["mean"], 3) for k in ("secrecy_rate", "energy_j", "reward", "collisions")},
        "secrecy_std": round(s["secrecy_rate"]["std"], 3),
    }
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "results.jsonl", "a") as fh:
        fh.write(json.dumps(row) + "\n")
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("arms", nargs="*", help=f"arms to run: {', '.join(ARMS)}")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--out", default="runs/ablation")
    p.add_argument("--list", action="store_true")
    args = p.parse_args()
    if args.list or not args.arms:
        print("\n".join(f"{k}: {v}" for k, v in ARMS.items()))
        return
    unknown = [a for a in args.arms if a not in ARMS]
    if unknown:
        p.error(f"unknown arm(s) {unknown}; --list names them")
    for name in args.arms:
        print(json.dumps(run_arm(name, args.episodes, Path(args.out))), flush=True)


if __name__ == "__main__":
    main()
