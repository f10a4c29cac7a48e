"""A variant of the main job's mission row on the main job's own base: the lever against its control, on the end-fire
chain.

Trains :func:`train.finetune.mission_config` from the mission's base of a finished ``make run`` (``RUN/clone_ctde_refined``,
the DAgger clone on refined flights) with agent options ``--set KEY=VALUE`` (JSON values) into ``--out``, then
evaluates it, deployed as the mission is (refined 100 steps at 3e-3), beside that base and the job's own mission, on
``--eval-episodes`` episodes of each ``--seed-base`` (default: the evaluation episodes and the unseen ones, 4_000_000_000 +
i; never the validation ones, where levers are chosen, so a variant run here is a measurement, not a choice).

Run (from the repository's root, as ``studies/mission_variant.py`` imports ``studies/searched_chain.py``'s option
parser): ``python -m studies.mission_variant --run results/main --set 'diffusion_output="clamp"' --set
'bc_target="demonstrations"' --out runs/mission_old_lever`` (the mission's lever before 2026-12-25: clamped output,
the teacher's actions as its cloning target).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import torch

from studies.searched_chain import agent_override, train_stage
from studies.unseen_seeds import UNSEEN_SEED_BASE
from swarm_env.evaluation import EVAL_SEED_BASE
from train.evaluate import summarise
from train.finetune import mission_config
from train.loop import evaluate_trained

FIELDS = ("secrecy_rate", "energy_j", "reward", "collisions")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", default="results/main", help="a finished make run (swarmcb run) folder")
    p.add_argument("--set", type=agent_override, action="append", default=[], metavar="KEY=VALUE", dest="agent")
    p.add_argument("--episodes", type=int, default=40, help="the variant's training episodes (the mission's 40)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--seed-base", type=int, nargs="+", default=[EVAL_SEED_BASE, UNSEEN_SEED_BASE])
    p.add_argument("--out", default="runs/mission_variant")
    args = p.parse_args()
    base = Path(args.run) / "clone_ctde_refined"
    if not (base / "config.json").exists():
        p.error(f"--run {args.run}: no finished mission base (clone_ctde_refined); run make run first")
    torch.set_num_threads(1)
    cfg = dataclasses.replace(
        mission_config(str(base), args.episodes, args.seed, agent=dict(args.agent)), eval_episodes=0
    )
    train_stage("variant", cfg, Path(args.out))
    for seed_base in args.seed_base:
        for name, run in (("base", base), ("mission", Path(args.run) / "mission"), ("variant", Path(args.out))):
            s = summarise(evaluate_trained(run, args.eval_episodes, seed_base))
            print({"seeds": seed_base, "policy": name, **{k: round(s[k]["mean"], 3) for k in FIELDS}}, flush=True)


if __name__ == "__main__":
    main()
