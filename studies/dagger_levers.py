"""What each lever of the DAgger recipe is worth: demonstrator patterns, spacings, the analytic gradient.

Trains the main job's recipe (:func:`train.main_job.recipe_config`, DAgger in the formation mode) with each
lever changed in turn, evaluates the deterministic policy on ``--eval-episodes`` validation episodes (seeds
:data:`VALIDATION_SEED_BASE` + i: neither training nor evaluation seeds) beside its own demonstrator and LAA on
the same episodes, and prints one row per lever.

Run: ``python studies/dagger_levers.py [--episodes 200] [--eval-episodes 10] [--out runs/levers]
[--only NAME ...]`` (about 5 min per lever on the 2-core machine; ``model_weight`` about 2.3x that).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import torch

from swarm_env.evaluation import VALIDATION_SEED_BASE
from train.evaluate import evaluate, evaluate_controller, evaluate_deployment, summarise
from train.loop import load_trained, train
from train.main_job import recipe_config

LEVERS: dict[str, tuple[dict, dict]] = {  # name -> (demonstrator options, agent overrides)
    "binomial, 1 m": ({"pattern": "binomial", "spacing_margin": 0.5}, {}),
    "binomial, 1 m, + analytic gradient (model_weight 0.01)": (
        {"pattern": "binomial", "spacing_margin": 0.5},
        {"model_weight": 0.01},
    ),
    "Thue-Morse, 1 m": ({"pattern": "thue_morse", "spacing_margin": 0.5}, {}),
    "Thue-Morse, 1.5 m (the recipe)": ({}, {}),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--out", default="runs/levers")
    p.add_argument("--only", nargs="+", choices=sorted(LEVERS), default=None)
    args = p.parse_args()
    torch.set_num_threads(1)
    base = recipe_config(args.episodes)
    laa = evaluate_deployment("laa", base.swarm_config(), args.eval_episodes, seed_base=VALIDATION_SEED_BASE)[
        "secrecy_rate"
    ]["mean"]
    print(
        f"LAA on these episodes: {laa:.3f}\n| lever | secrecy | of its demonstrator | x LAA | energy (J) | "
        f"collisions / ep | out of area / ep | training (s) |\n|---|---|---|---|---|---|---|---|"
    )
    for index, (name, (demo, agent)) in enumerate(LEVERS.items()):
        if args.only and name not in args.only:
            continue
        cfg = replace(base, eval_every=0, demonstrator=demo, agent={**base.agent, **agent})
        run = Path(args.out) / f"lever{index}"
        train(cfg, run, resume=(run / "config.json").exists(), progress=False)
        env, learner, _ = load_trained(run)
        s = summarise(evaluate(env, lambda o: learner.act(o, explore=False), args.eval_episodes, VALIDATION_SEED_BASE))
        d = summarise(
            evaluate_controller(
                cfg.swarm_config(), cfg.make_demonstrator(), args.eval_episodes, VALIDATION_SEED_BASE, "formation"
            )
        )["secrecy_rate"]["mean"]
        seconds = float((run / "progress.csv").read_text().splitlines()[-1].split(",")[9])
        r = s["secrecy_rate"]["mean"]
        print(
            f"| {name} | {r:.3f} | {r / d:.1%} | {r / laa:.2f} | {s['energy_j']['mean']:.1f} | "
            f"{s['collisions']['mean']:.2f} | {s['out_of_area']['mean']:.2f} | {seconds:.0f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
