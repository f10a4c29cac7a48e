"""Imperfect arrays, settled with paired episodes: under each error, the policy trained under it against the
error-aware and the error-blind E-null controllers, every difference with its standard error.

For each condition (``--position-errors`` m and ``--phase-errors`` degrees): the main job's recipe
(:func:`train.main_job.recipe_config`, DAgger on the end-fire demonstrator in the formation mode) trains
``--episodes`` episodes under the condition's error (two runs at a time, :func:`train.runner.run_all`); then on the
same ``--eval-episodes`` evaluation episodes (seeds :data:`swarm_env.evaluation.EVAL_SEED_BASE` + i: each episode
draws the same start, the same eavesdropper path and the same error for every policy, the noise being
counter-based) fly the learned policy, the E-null controller error-aware and error-blind
(:class:`swarm_env.controllers.multinull.MultiNullController`) and the causal controller (error-blind).  Each
pair's difference is taken episode by episode: its mean and its standard error ``std(d) / sqrt(n)`` (ddof 1), and
whether the mean exceeds two of them.

Writes ``OUT/paired.csv`` (one row per condition, policy and episode) and ``OUT/summary.md``.

Run: ``python studies/imperfect_paired.py [--position-errors 0.005 0.01] [--phase-errors 10] [--episodes 200]
[--eval-episodes 20] [--out runs/imperfect_paired]``
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from swarm_env.controllers.multinull import MultiNullController
from swarm_env.evaluation import METRICS, evaluate_causal, evaluate_controller
from train.evaluate import evaluate
from train.logs import atomic_write_rows, atomic_write_text
from train.loop import load_trained
from train.main_job import recipe_config
from train.runner import RunSpec, train_all

POLICIES = ("learned", "E-null, error-aware", "E-null, error-blind", "causal, error-blind")
PAIRS = (
    ("learned", "E-null, error-aware"),
    ("E-null, error-aware", "E-null, error-blind"),
    ("learned", "causal, error-blind"),
)


def paired(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """``(mean, standard error)`` of the episode-by-episode difference ``a - b`` (ddof 1)."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    if d.size < 2:
        raise ValueError(f"paired: need at least 2 paired episodes, got {d.size}")
    return float(d.mean()), float(d.std(ddof=1) / math.sqrt(d.size))


def conditions(position_errors, phase_errors) -> list[tuple[str, dict]]:
    return [(f"{1000 * s:g} mm", {"position_error_std_m": s}) for s in position_errors] + [
        (f"{d:g} deg", {"phase_error_std_rad": math.radians(d)}) for d in phase_errors
    ]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--position-errors", type=float, nargs="*", default=[0.005, 0.01])
    p.add_argument("--phase-errors", type=float, nargs="*", default=[10.0])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default="runs/imperfect_paired")
    args = p.parse_args()
    if args.eval_episodes < 2:
        p.error(f"--eval-episodes must be >= 2 (a paired standard error), got {args.eval_episodes}")
    if any(not s > 0 for s in args.position_errors) or any(not d > 0 for d in args.phase_errors):
        p.error("every --position-errors (m) and --phase-errors (degrees) value must be > 0")
    torch.set_num_threads(1)
    out = Path(args.out)
    base = recipe_config(args.episodes)
    todo = conditions(args.position_errors, args.phase_errors)
    specs = [
        RunSpec(
            f"recipe {label}",
            replace(base, eval_every=0, env={**base.env, **changes}).to_dict(),
            str(out / "runs" / label.replace(" ", "_")),
        )
        for label, changes in todo
    ]
    train_all(specs, jobs=args.jobs)
    rows, lines = [], []
    for (label, _), spec in zip(todo, specs):
        env, agent, _ = load_trained(spec.run_dir)
        swarm = env.unwrapped.config
        runs = {
            "learned": evaluate(env, lambda o: agent.act(o, explore=False), args.eval_episodes),
            "E-null, error-aware": evaluate_controller(
                swarm, MultiNullController(swarm, error_aware=True), args.eval_episodes
            ),
            "E-null, error-blind": evaluate_controller(swarm, MultiNullController(swarm), args.eval_episodes),
            "causal, error-blind": evaluate_causal(swarm, args.eval_episodes),
        }
        secrecy = {name: np.array([r["secrecy_rate"] for r in runs[name]]) for name in POLICIES}
        for name in POLICIES:
            for i, r in enumerate(runs[name]):
                rows.append(dict(condition=label, policy=name, episode=i, **{m: r[m] for m in METRICS}))
        means = " | ".join(f"{secrecy[n].mean():.3f}" for n in POLICIES)
        diffs = []
        for a, b in PAIRS:
            m, se = paired(secrecy[a], secrecy[b])
            diffs.append(f"{m:+.3f} ± {se:.3f}{' (> 2 SE)' if abs(m) > 2 * se else ''}")
        lines.append(f"| {label} | {means} | " + " | ".join(diffs) + " |")
        print(lines[-1], flush=True)
    atomic_write_rows(out / "paired.csv", rows, lineterminator="\n")
    header = (
        "| condition | " + " | ".join(POLICIES) + " | " + " | ".join(f"{a} - {b}" for a, b in PAIRS) + " |\n"
        "|---|" + "---|" * (len(POLICIES) + len(PAIRS))
    )
    text = (
        f"Secrecy rate (bps/Hz per slot) on {args.eval_episodes} paired evaluation episodes; differences: mean ± "
        f"standard error of the episode-by-episode difference.\n\n{header}\n" + "\n".join(lines) + "\n"
    )
    atomic_write_text(out / "summary.md", text)
    print(text)


if __name__ == "__main__":
    main()
