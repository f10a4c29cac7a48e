"""Flat, centralised-actor and decentralised DAgger in the formation mode: the settings comparison with seeds.

Trains ``--seeds`` x {flat (one network for the swarm, on the flat state), shared (every UAV's own
observation + its one-hot id, one network: what ``--setting ctde`` builds for DAgger), separate (every UAV its
own network on its own observation: ``--setting independent --no-share``)} for ``--episodes`` episodes
(K = 8, the recipe of :func:`train.main_job.recipe_config`), evaluates each on ``--eval-episodes`` evaluation
episodes (deterministic policy) and prints the mean secrecy rate per slot, energy and collisions per seed,
and the mean and spread over seeds, beside LAA on the same episodes.

Run: ``python studies/dagger_settings.py [--episodes 100] [--seeds 0 1] [--eval-episodes 10] [--out runs/settings]``
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from train.evaluate import evaluate, evaluate_deployment, summarise
from train.loop import load_trained, train
from train.main_job import recipe_config

SETTINGS = {
    "flat": dict(setting="flat"),
    "shared (ctde)": dict(setting="ctde", share=True),
    "separate (independent)": dict(setting="independent", share=False),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--out", default="runs/dagger_settings")
    args = p.parse_args()
    torch.set_num_threads(1)
    rows = {}
    for name, changes in SETTINGS.items():
        for seed in args.seeds:
            cfg = replace(recipe_config(args.episodes, seed), eval_every=0, **changes)
            run = Path(args.out) / f"{changes['setting']}_{int(changes.get('share', True))}_s{seed}"
            train(cfg, run, resume=(run / "config.json").exists(), progress=False)
            env, agent, _ = load_trained(run)
            s = summarise(evaluate(env, lambda o: agent.act(o, explore=False), args.eval_episodes))
            rows.setdefault(name, []).append(s)
            print(
                f"| {name} | {seed} | {s['secrecy_rate']['mean']:.3f} | {s['energy_j']['mean']:.0f} | "
                f"{s['collisions']['mean']:.2f} |",
                flush=True,
            )
    laa = evaluate_deployment(
        "laa", recipe_config(1).swarm_config().replace(action_mode="position"), args.eval_episodes
    )
    print(
        f"| LAA | - | {laa['secrecy_rate']['mean']:.3f} | {laa['energy_j']['mean']:.0f} | "
        f"{laa['collisions']['mean']:.2f} |"
    )
    for name, summaries in rows.items():
        values = np.array([s["secrecy_rate"]["mean"] for s in summaries])
        print(
            f"{name}: {values.mean():.3f} +- {values.std():.3f} over seeds {args.seeds} "
            f"({values.mean() / laa['secrecy_rate']['mean']:.2f}x LAA)"
        )


if __name__ == "__main__":
    main()
