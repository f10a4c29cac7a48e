"""One policy for one to three eavesdroppers, against a policy per E, on paired episodes.

The per-E policies are ``studies/multi_eve.py``'s: the recipe on the E-null teacher
(:func:`train.main_job.enull_recipe_config`) trained in the world of E eavesdroppers, ``--episodes`` episodes each.
The mixed policies are the same recipe in the world of ``max(E)`` eavesdropper slots where each episode draws how
many are present (``SwarmConfig.eavesdropper_counts``: the absent slots copies of present ones, a mask of the
present ones in the observation; ``--mixed-draw`` the counts drawn from, uniformly, so a repeat weighs an E more),
one run per ``--mixed-episodes`` budget: as many episodes as one per-E run (a
third of them at each E) and as many as all of them together.  Each policy is evaluated deterministically on
``--eval-episodes`` episodes from ``--seed-base``; an episode of the mixed world with E present is the E world's
episode draw for draw (the same start and walks: ``tests/test_mixed_eavesdroppers.py``), so every difference is
taken episode by episode.  The E-null controller (hovering) and the teacher fly the same episodes.

Writes ``OUT/mixed_eve.csv`` (one row per E, policy and episode) and ``OUT/summary.md``: per E the means, the
mixed policy as a fraction of the per-E one and their paired difference with its standard error.

Run (this is ``studies/mixed_eve.py``; from the repository's root, as it imports the paired difference of
``studies/imperfect_paired.py``): ``python -m studies.mixed_eve [--eavesdroppers 1 2 3] [--episodes 300] [--mixed-episodes 300 900]
[--mixed-draw 1 2 3 3] [--eval-episodes 10] [--seed-base 2500000000] [--out runs/mixed_eve]``; ``--factored``: every
run in the factored formation mode on its teacher, behind the collision shield.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import torch

from studies.imperfect_paired import paired
from swarm_env.controllers.multinull import MultiNullController
from swarm_env.evaluation import METRICS, VALIDATION_SEED_BASE, evaluate, evaluate_controller
from train.logs import atomic_write_rows, atomic_write_text
from train.loop import evaluation_policy, load_run_config, load_trained
from train.main_job import enull_recipe_config
from train.runner import RunSpec, train_all


def _learned(run_dir: str, episodes: int, seed_base: int, present: int | None = None) -> list[dict[str, float]]:
    """The run's deterministic policy on the episodes; ``present``: in its mixed world with that many present."""
    cfg = load_run_config(run_dir)
    if present is not None:
        cfg = dataclasses.replace(cfg, env={**cfg.env, "eavesdropper_counts": [present]})
    env, agent, _ = load_trained(run_dir, cfg)
    return evaluate(env, evaluation_policy(agent, cfg), episodes, seed_base=seed_base)  # behind its shield, if any


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--eavesdroppers", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--episodes", type=int, default=300, help="each per-E policy's training episodes")
    p.add_argument("--mixed-episodes", type=int, nargs="+", default=[300, 900])
    p.add_argument("--seed", type=int, default=0, help="the training runs' seed")
    p.add_argument(
        "--scale-lr-decay",
        action="store_true",
        help="the mixed runs' step size decays over their own length (100 updates per episode), not the recipe's 200",
    )
    p.add_argument(
        "--mixed-draw",
        type=int,
        nargs="+",
        default=None,
        help="the counts each mixed episode draws from, uniformly (a repeat weighs that E more; default: "
        "--eavesdroppers once each)",
    )
    p.add_argument(
        "--factored",
        action="store_true",
        help="every run in the factored formation mode on its teacher, behind the shield "
        "(enull_recipe_config(factored=True))",
    )
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--seed-base", type=int, default=VALIDATION_SEED_BASE)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default="runs/mixed_eve")
    args = p.parse_args()
    counts = sorted(set(args.eavesdroppers))
    if counts[0] < 1 or len(counts) < 2:
        p.error(f"--eavesdroppers must be two or more integers >= 1, got {args.eavesdroppers}")
    if args.eval_episodes < 2:
        p.error(f"--eval-episodes must be >= 2 (a paired standard error), got {args.eval_episodes}")
    draw = tuple(args.mixed_draw) if args.mixed_draw else tuple(counts)
    if sorted(set(draw)) != counts:
        p.error(f"--mixed-draw must hold every one of --eavesdroppers {counts} and no other, got {args.mixed_draw}")
    torch.set_num_threads(1)
    out = Path(args.out)
    per_e = {
        e: RunSpec(
            f"E = {e}",
            enull_recipe_config(e, args.episodes, seed=args.seed, factored=args.factored).to_dict(),
            str(out / f"e{e}"),
        )
        for e in counts
    }

    def mixed_config(n: int) -> dict:
        cfg = enull_recipe_config(counts[-1], n, seed=args.seed, counts=draw, factored=args.factored)
        if args.scale_lr_decay:
            cfg = dataclasses.replace(cfg, agent={**cfg.agent, "lr_decay_updates": 100 * n})
        return cfg.to_dict()

    tag, label = ("_decay", ", step size over the run") if args.scale_lr_decay else ("", "")
    if draw != tuple(counts):
        tag += "_draw" + "".join(map(str, draw))
        label += f", drawn from {draw}"
    mixed = {
        n: RunSpec(f"mixed, {n} episodes{label}", mixed_config(n), str(out / f"mixed_{n}{tag}"))
        for n in args.mixed_episodes
    }
    train_all([*mixed.values(), *per_e.values()], jobs=args.jobs)  # the longest first: it sets the wall time
    n, base = args.eval_episodes, args.seed_base
    rows, lines = [], []
    names = ["per-E policy", *(spec.name for spec in mixed.values()), "its teacher", "E-null controller, hovering"]
    for e in counts:
        run = load_run_config(per_e[e].run_dir)
        world = run.swarm_config()
        runs = {names[0]: _learned(per_e[e].run_dir, n, base)}
        for spec in mixed.values():
            runs[spec.name] = _learned(spec.run_dir, n, base, present=e)
        runs["its teacher"] = evaluate_controller(world, run.make_demonstrator(), n, base, action_mode="formation")
        runs["E-null controller, hovering"] = evaluate_controller(world, MultiNullController(world), n, base)
        for name, results in runs.items():
            rows += [
                dict(eavesdroppers=e, policy=name, episode=i, **{k: r[k] for k in METRICS})
                for i, r in enumerate(results)
            ]
        mean = {name: {k: float(np.mean([r[k] for r in runs[name]])) for k in METRICS} for name in names}
        cells = " | ".join(
            f"{mean[name]['secrecy_rate']:.3f} / {mean[name]['energy_j']:.0f} / {mean[name]['collisions']:.2f}"
            for name in names
        )
        against = []
        for spec in mixed.values():
            d, se = paired(*([r["secrecy_rate"] for r in runs[name]] for name in (spec.name, names[0])))
            ratio = mean[spec.name]["secrecy_rate"] / max(mean[names[0]]["secrecy_rate"], 1e-12)
            against.append(f"{100 * ratio:.1f} %, {d:+.3f} ± {se:.3f}")
        lines.append(f"| {e} | {cells} | {' | '.join(against)} |")
        print(lines[-1], flush=True)
    atomic_write_rows(out / "mixed_eve.csv", rows, lineterminator="\n")
    header = (
        "| E | "
        + " | ".join(names)
        + " | "
        + " | ".join(f"{spec.name} / per-E, paired difference ± s.e." for spec in mixed.values())
        + " |\n|---|"
        + "---|" * (len(names) + len(mixed))
    )
    text = (
        f"Secrecy rate (bps/Hz per slot) / energy (J per slot) / collisions per episode on {n} episodes (seeds "
        f"{base} + i), K = 8; per-E policies {args.episodes} training episodes each, seed {args.seed}.\n\n"
        f"{header}\n" + "\n".join(lines) + "\n"
    )
    atomic_write_text(out / "summary.md", text)
    print(text)


if __name__ == "__main__":
    main()
