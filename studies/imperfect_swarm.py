"""An imperfect swarm: the recipe trained and evaluated under a position error, beside the planners under it.

Trains the main job's recipe (:func:`train.main_job.recipe_config`, DAgger on the end-fire demonstrator in the
formation mode) with ``SwarmConfig(position_error_std_m=--error)`` (every slot each UAV radiates from a point
off where it believes it is by that std per axis: RTK grade is 1-2 cm), then evaluates on the same
``--eval-episodes`` evaluation episodes under the same error: the learned policy, the demonstrator, the
causal controller (error-blind) and the end-fire line.

Run: ``python studies/imperfect_swarm.py [--error 0.01] [--episodes 200] [--eval-episodes 20] [--out runs/imperfect]``
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import torch

from swarm_env.controllers.demonstrator import EndfireDemonstrator
from swarm_env.controllers.strong import StrongDeployment
from swarm_env.evaluation import evaluate_causal
from train.evaluate import evaluate, evaluate_controller, evaluate_deployment, summarise
from train.loop import load_trained, train
from train.main_job import recipe_config


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--error", type=float, default=0.01)
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--out", default="runs/imperfect")
    args = p.parse_args()
    if not args.error >= 0:
        p.error(f"--error must be >= 0 m, got {args.error}")
    torch.set_num_threads(1)
    base = recipe_config(args.episodes)
    cfg = replace(base, eval_every=0, env={**base.env, "position_error_std_m": args.error})
    run = Path(args.out)
    train(cfg, run, resume=(run / "config.json").exists(), progress=False)
    env, agent, _ = load_trained(run)
    swarm = cfg.swarm_config()
    rows = {
        "learned (recipe trained under the error)": summarise(
            evaluate(env, lambda o: agent.act(o, explore=False), args.eval_episodes)
        ),
        "end-fire demonstrator": summarise(
            evaluate_controller(swarm, EndfireDemonstrator(swarm), args.eval_episodes, action_mode="formation")
        ),
        "causal controller": summarise(evaluate_causal(swarm, args.eval_episodes)),
        "end-fire binomial line": summarise(
            evaluate_controller(
                swarm.replace(action_mode="velocity"),
                StrongDeployment("endfire_binomial", swarm.replace(action_mode="velocity")),
                args.eval_episodes,
            )
        ),
        "LAA": evaluate_deployment("laa", swarm, args.eval_episodes),
    }
    print(
        f"| policy (position error {args.error * 100:g} cm) | secrecy (bps/Hz per slot) | energy (J) | "
        f"collisions / episode |\n|---|---|---|---|"
    )
    for name, s in rows.items():
        print(
            f"| {name} | {s['secrecy_rate']['mean']:.3f} ± {s['secrecy_rate']['std']:.3f} | "
            f"{s['energy_j']['mean']:.0f} | {s['collisions']['mean']:.2f} |"
        )


if __name__ == "__main__":
    main()
