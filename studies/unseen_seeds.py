"""The main job's trained policies and LAA on episodes the project never evaluates on (seeds 4_000_000_000 + i).

Run after ``make run``: ``python studies/unseen_seeds.py [--run results/main] [--episodes 20]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from swarm_env.controllers.demonstrator import EndfireDemonstrator
from swarm_env.evaluation import evaluate_causal
from train.evaluate import evaluate_controller, evaluate_deployment, summarise
from train.loop import evaluate_trained, load_run_config

UNSEEN_SEED_BASE = 4_000_000_000


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", default="results/main")
    p.add_argument("--episodes", type=int, default=20)
    args = p.parse_args()
    torch.set_num_threads(1)
    rows = {}
    for name in ("gdmtd3", "recipe", "clone_ctde", "clone_ctde_planned", "clone_ctde_refined", "mission", "planned"):
        if not (Path(args.run) / name).exists():  # a main job from before one of the later rows
            continue
        cfg = load_run_config(Path(args.run) / name)
        rows[name] = summarise(evaluate_trained(Path(args.run) / name, args.episodes, UNSEEN_SEED_BASE, cfg))
    swarm = cfg.swarm_config()
    rows["LAA"] = evaluate_deployment("laa", swarm, args.episodes, seed_base=UNSEEN_SEED_BASE)
    rows["causal controller"] = summarise(evaluate_causal(swarm, args.episodes, UNSEEN_SEED_BASE))
    rows["demonstrator"] = summarise(
        evaluate_controller(swarm, EndfireDemonstrator(swarm), args.episodes, UNSEEN_SEED_BASE, "formation")
    )
    laa = rows["LAA"]["secrecy_rate"]["mean"]
    print(
        f"| policy ({args.episodes} episodes, seeds {UNSEEN_SEED_BASE}+) | secrecy | x LAA | energy (J) | "
        f"team reward / ep | collisions / ep |\n|---|---|---|---|---|---|"
    )
    for name, s in rows.items():
        print(
            f"| {name} | {s['secrecy_rate']['mean']:.3f} ± {s['secrecy_rate']['std']:.3f} | "
            f"{s['secrecy_rate']['mean'] / laa:.2f} | {s['energy_j']['mean']:.1f} | {s['reward']['mean']:.1f} | "
            f"{s['collisions']['mean']:.2f} |"
        )


if __name__ == "__main__":
    main()
