"""Trained runs against the causal controller in each run's own world, on paired episodes.

For each ``--runs`` folder: the run's evaluation policy (:func:`train.loop.evaluation_policy`: its deterministic
action, behind its collision shield where it has one) and the causal controller
(:func:`swarm_env.evaluation.evaluate_causal`) in the run's evaluation world, on ``--episodes`` episodes from each
of ``--seed-bases`` (each episode the same start and eavesdropper walk for both).  Per run and seed range: both
means, the run as a fraction of the causal controller, their paired difference with its standard error, and the
run's collisions (all, and while forming) and energy.

Writes ``OUT/against_causal.csv`` (one row per run, seed range, policy and episode) and ``OUT/summary.md``.

Run (from the repository's root, as it imports the paired difference of ``studies/imperfect_paired.py``; this is
``studies/against_causal.py``): ``python -m studies.against_causal --runs runs/robustness_sph/runs/enull_spherical
[--episodes 20] [--seed-bases 2500000000 3000000000 4000000000] [--out runs/against_causal]``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from studies.imperfect_paired import paired
from swarm_env.evaluation import METRICS, evaluate, evaluate_causal
from train.logs import atomic_write_rows, atomic_write_text
from train.loop import evaluation_policy, load_run_config, load_trained


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", nargs="+", required=True)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed-bases", type=int, nargs="+", default=[2_500_000_000, 3_000_000_000, 4_000_000_000])
    p.add_argument("--out", default="runs/against_causal")
    args = p.parse_args()
    if args.episodes < 2:
        p.error(f"--episodes must be >= 2 (a paired standard error), got {args.episodes}")
    torch.set_num_threads(1)
    rows, lines = [], []
    for run in args.runs:
        cfg = load_run_config(run)
        env, agent, _ = load_trained(run, cfg)
        world = env.unwrapped.config.replace(action_mode="velocity")
        for base in args.seed_bases:
            if hasattr(agent, "seed_evaluation"):
                agent.seed_evaluation()
            runs = {
                "run": evaluate(env, evaluation_policy(agent, cfg), args.episodes, seed_base=base),
                "causal controller": evaluate_causal(world, args.episodes, base),
            }
            for name, results in runs.items():
                rows += [
                    dict(run=run, seed_base=base, policy=name, episode=i, **{k: r[k] for k in METRICS})
                    for i, r in enumerate(results)
                ]
            ours, theirs = ([r["secrecy_rate"] for r in runs[name]] for name in runs)
            d, se = paired(ours, theirs)
            mine = runs["run"]
            lines.append(
                f"| {run} | {base} | {np.mean(ours):.3f} | {np.mean(theirs):.3f} | "
                f"{100 * np.mean(ours) / max(np.mean(theirs), 1e-12):.1f} % | {d:+.3f} ± {se:.3f} | "
                f"{np.mean([r['collisions'] for r in mine]):.2f} ({np.mean([r['forming_collisions'] for r in mine]):.2f}) | "
                f"{np.mean([r['energy_j'] for r in mine]):.0f} |"
            )
            print(lines[-1], flush=True)
    out = Path(args.out)
    atomic_write_rows(out / "against_causal.csv", rows, lineterminator="\n")
    text = (
        f"Secrecy rate (bps/Hz per slot) on {args.episodes} paired episodes per seed range (seeds base + i); the run "
        "flies its evaluation policy (its collision shield where it has one).\n\n"
        "| run | seeds from | run | causal controller | fraction | paired difference ± s.e. | "
        "collisions / episode (forming) | run's energy (J/slot) |\n|---|---|---|---|---|---|---|---|\n"
        + "\n".join(lines)
        + "\n"
    )
    atomic_write_text(out / "summary.md", text)
    print(text)


if __name__ == "__main__":
    main()
