"""Stage 3 of the formation-mode recipe: does the analytic gradient through the twin refine the DAgger clone?

Trains (or reuses, ``--dagger-run``) the main job's recipe (:func:`train.main_job.recipe_config`, DAgger in
the formation mode), then fine-tunes it with :class:`agents.apg.APG` (``--algo apg --set init_from=...``:
windows of ``horizon`` slots through :meth:`swarm_env.reward_model.FormationRewardModel.rollout`, the
imitation term as regulariser) for ``--episodes`` more episodes, beside the control: the same DAgger run
continued for as many episodes.  Every policy is evaluated deterministically on ``--eval-episodes``
validation episodes (seeds :data:`VALIDATION_SEED_BASE` + i: neither training nor evaluation seeds) beside
LAA on the same episodes.

Run: ``python studies/apg_finetune.py [--dagger-run DIR] [--episodes 60] [--eval-episodes 10]
[--out runs/apg] [--arms NAME ...]`` (about 5 min per arm and for the control at 60 episodes; a
window update costs ~2 orders of magnitude more than an imitation update, so APG updates once per 3.3 env steps).
"""

from __future__ import annotations

import argparse
import shutil
from dataclasses import replace
from pathlib import Path

import torch

from swarm_env.evaluation import VALIDATION_SEED_BASE
from train.evaluate import evaluate, evaluate_deployment, summarise
from train.loop import load_run_config, load_trained, train
from train.main_job import recipe_config

ARMS: dict[str, dict] = {  # name -> APG overrides
    "APG, lr 1e-5, bc 1": {"apg_lr": 1e-5, "bc_weight": 1.0},
    "APG, lr 1e-4, bc 1": {"apg_lr": 1e-4, "bc_weight": 1.0},
    "APG, lr 1e-4, bc 0.1": {"apg_lr": 1e-4, "bc_weight": 0.1},
}


def _row(name: str, run: Path, laa: float, eval_episodes: int) -> str:
    env, learner, _ = load_trained(run)
    s = summarise(evaluate(env, lambda o: learner.act(o, explore=False), eval_episodes, VALIDATION_SEED_BASE))
    seconds = float((run / "progress.csv").read_text().splitlines()[-1].split(",")[9])
    r = s["secrecy_rate"]["mean"]
    return (
        f"| {name} | {r:.3f} ± {s['secrecy_rate']['std']:.3f} | {r / laa:.2f} | {s['energy_j']['mean']:.1f} | "
        f"{s['collisions']['mean']:.2f} | {s['out_of_area']['mean']:.2f} | {seconds:.0f} |"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dagger-run", default=None, help="a finished recipe run to start from (default: train one)")
    p.add_argument("--episodes", type=int, default=60)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--out", default="runs/apg")
    p.add_argument("--arms", nargs="+", choices=sorted(ARMS), default=None)
    args = p.parse_args()
    torch.set_num_threads(1)
    out = Path(args.out)
    base_run = Path(args.dagger_run) if args.dagger_run else out / "dagger"
    if not args.dagger_run:
        train(
            replace(recipe_config(), eval_every=0), base_run, resume=(base_run / "config.json").exists(), progress=False
        )
    base = load_run_config(base_run)
    laa = evaluate_deployment("laa", base.swarm_config(), args.eval_episodes, seed_base=VALIDATION_SEED_BASE)[
        "secrecy_rate"
    ]["mean"]
    print(
        f"LAA on these episodes: {laa:.3f}\n| policy | secrecy | x LAA | energy (J) | collisions / ep | "
        f"out of area / ep | training (s) |\n|---|---|---|---|---|---|---|"
    )
    print(_row(f"DAgger clone ({base.episodes} episodes)", base_run, laa, args.eval_episodes), flush=True)
    control = out / "dagger_continued"
    if not (control / "config.json").exists():
        shutil.copytree(base_run, control)
    train(replace(base, episodes=base.episodes + args.episodes), control, resume=True, progress=False)
    print(_row(f"DAgger continued (+{args.episodes} episodes)", control, laa, args.eval_episodes), flush=True)
    for index, (name, overrides) in enumerate(ARMS.items()):
        if args.arms and name not in args.arms:
            continue
        cfg = replace(
            base,
            algo="apg",
            episodes=args.episodes,
            eval_every=0,
            init_from=str(base_run),
            agent={**base.agent, "imitation_episodes": 0, "apg_updates_per_step": 0.3, **overrides},
        )
        run = out / f"apg{index}"
        train(cfg, run, resume=(run / "config.json").exists(), progress=False)
        print(_row(f"{name} (+{args.episodes} episodes)", run, laa, args.eval_episodes), flush=True)


if __name__ == "__main__":
    main()
