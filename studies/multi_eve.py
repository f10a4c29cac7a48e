"""Learned swarms against several eavesdroppers: the recipe imitating the E-null demonstrator, one run per E.

For each E in ``--eavesdroppers``: the main job's recipe (:func:`train.main_job.recipe_config`: DAgger, a 3 x 256
MLP, the formation mode, the phase observation) with ``teacher="multinull"``
(:class:`swarm_env.controllers.multinull_demonstrator.ENullDemonstrator`) and, for E > 1, ``formation_phases="every"`` (a phase
channel per eavesdropper, so the env sets every zero as the one-channel mode sets the first); ``--episodes``
episodes, two runs at a time.  Then, on ``--eval-episodes`` episodes (seeds ``--seed-base`` + i; default the
validation seeds :data:`swarm_env.evaluation.VALIDATION_SEED_BASE`): the learned policy, its teacher, the E-null
controller (:class:`swarm_env.controllers.multinull.MultiNullController`, strongest-first assignment) hovering
and cruising at the least-power speed, the causal controller, and the end-fire recipe's own demonstrator.

Writes ``OUT/multi_eve.csv`` (one row per E, policy and episode), ``OUT/summary.md`` (means, and the learned
policy as a fraction of the hovering E-null controller) and ``OUT/curves.png`` (each run's training-episode secrecy
rate, a 10-episode running mean).

Run: ``python studies/multi_eve.py [--eavesdroppers 1 2 3] [--episodes 200] [--spacing constant] [--seed 0]
[--eval-episodes 10] [--propagation far_field] [--out runs/multi_eve]``; ``--factored`` trains in the factored
formation mode on its teacher behind the collision shield (``enull_recipe_config(factored=True)``;
``--assignment``, ``--spacing-margin`` change the teacher); ``--controllers-only`` trains nothing and flies the hand-made
policies alone (``--seed-base 4000000000 --eval-episodes 20``: the E-null controller's collisions and energy on
unseen episodes).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import torch

from swarm_env.config import PROPAGATIONS
from swarm_env.controllers.demonstrator import EndfireDemonstrator
from swarm_env.controllers.multinull import SPACING_RULES, MultiNullController
from swarm_env.evaluation import METRICS, VALIDATION_SEED_BASE, evaluate, evaluate_causal, evaluate_controller
from train.logs import atomic_write_rows, atomic_write_text
from train.loop import evaluation_policy, load_run_config, load_trained
from train.main_job import enull_recipe_config
from train.plots import plot_seed_bands
from train.runner import RunSpec, train_all

POLICIES = (
    "learned (E-null teacher)",
    "its teacher",
    "E-null controller, hovering",
    "E-null controller, cruising",
    "causal controller",
    "end-fire demonstrator",
)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--eavesdroppers", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument(
        "--spacing",
        choices=SPACING_RULES,
        default="constant",
        help="the teacher's pair spacings: 'constant' (floor 2^i, the env's snap makes the zeros) or 'zeroing'",
    )
    p.add_argument("--seed", type=int, default=0, help="the training runs' seed")
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--seed-base", type=int, default=VALIDATION_SEED_BASE)
    p.add_argument(
        "--controllers-only",
        action="store_true",
        help="train nothing: the hand-made policies alone (the E-null controller's collisions and energy on any seeds)",
    )
    p.add_argument("--propagation", choices=PROPAGATIONS, default="far_field", help="the worlds' wave model")
    p.add_argument(
        "--factored",
        action="store_true",
        help="the product-array phase channels (formation_phases='factored') and their teacher "
        "(train.main_job.FACTORED_TEACHER; --spacing ignored)",
    )
    p.add_argument(
        "--assignment",
        choices=("strongest", "fixed"),
        default=None,
        help="with --factored: the teacher's factor assignment (default FACTORED_TEACHER's, 'fixed')",
    )
    p.add_argument(
        "--spacing-margin",
        type=float,
        default=None,
        help="with --factored: m above D_min of the teacher's shortest pair (default FACTORED_TEACHER's)",
    )
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default="runs/multi_eve")
    args = p.parse_args()
    if any(e < 1 for e in args.eavesdroppers):
        p.error(f"--eavesdroppers must be integers >= 1, got {args.eavesdroppers}")
    if not args.factored and (args.assignment or args.spacing_margin is not None):
        p.error("--assignment and --spacing-margin change the factored teacher: give --factored with them")
    if args.eval_episodes < 1:
        p.error(f"--eval-episodes must be >= 1, got {args.eval_episodes}")
    torch.set_num_threads(1)
    out = Path(args.out)

    def config(e: int):
        cfg = enull_recipe_config(e, args.episodes, args.spacing, args.seed, factored=args.factored)
        if args.factored and args.assignment:
            cfg = dataclasses.replace(cfg, demonstrator={**cfg.demonstrator, "assignment": args.assignment})
        if args.factored and args.spacing_margin is not None:
            cfg = dataclasses.replace(cfg, demonstrator={**cfg.demonstrator, "spacing_margin": args.spacing_margin})
        return dataclasses.replace(cfg, env={**cfg.env, "propagation": args.propagation})

    specs = [RunSpec(f"E = {e}", config(e).to_dict(), str(out / "runs" / f"e{e}")) for e in args.eavesdroppers]
    policies = POLICIES[1:] if args.controllers_only else POLICIES
    if not args.controllers_only:
        train_all(specs, jobs=args.jobs)
    rows, lines = [], []
    n, base = args.eval_episodes, args.seed_base
    for e, spec in zip(args.eavesdroppers, specs):
        runs = {}
        if args.controllers_only:
            swarm = config(e).evaluation_swarm_config()
        else:
            env, agent, _ = load_trained(spec.run_dir)
            swarm = env.unwrapped.config
            policy = evaluation_policy(agent, load_run_config(spec.run_dir))  # behind the run's shield, if any
            runs[POLICIES[0]] = evaluate(env, policy, n, seed_base=base)
        runs |= {
            POLICIES[1]: evaluate_controller(swarm, config(e).make_demonstrator(), n, base, action_mode="formation"),
            POLICIES[2]: evaluate_controller(swarm, MultiNullController(swarm), n, base),
            POLICIES[3]: evaluate_controller(swarm, MultiNullController(swarm, cruise_speed=None), n, base),
            POLICIES[4]: evaluate_causal(swarm, n, seed_base=base),
            POLICIES[5]: evaluate_controller(
                swarm.replace(formation_phases="first"),
                EndfireDemonstrator(swarm),
                n,
                base,
                action_mode="formation",
            ),
        }
        for name in policies:
            for i, r in enumerate(runs[name]):
                rows.append(dict(eavesdroppers=e, policy=name, episode=i, **{m: r[m] for m in METRICS}))
        mean = {name: {m: float(np.mean([r[m] for r in runs[name]])) for m in METRICS} for name in policies}
        cells = " | ".join(
            f"{mean[name]['secrecy_rate']:.3f} / {mean[name]['energy_j']:.0f} / {mean[name]['collisions']:.2f}"
            for name in policies
        )
        if args.controllers_only:
            peak = max(max(r["collisions"] for r in runs[name]) for name in policies)
            lines.append(f"| {e} | {cells} | {peak:.0f} |")
        else:
            ratio = mean[POLICIES[0]]["secrecy_rate"] / max(mean[POLICIES[2]]["secrecy_rate"], 1e-12)
            lines.append(f"| {e} | {cells} | {100 * ratio:.1f} % |")
        print(lines[-1], flush=True)
    phases = "factored phase channels" if args.factored else "per-UAV phase snap"
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_rows(out / "multi_eve.csv", rows, lineterminator="\n")
    if not args.controllers_only:
        plot_seed_bands(
            [(f"E = {e}, {phases}", [spec.run_dir]) for e, spec in zip(args.eavesdroppers, specs)],
            "secrecy_rate",
            10,
            out / "curves.png",
        )
    last = "most collisions in an episode" if args.controllers_only else "learned / E-null hovering"
    header = "| E | " + " | ".join(policies) + f" | {last} |\n|---|" + "---|" * (len(policies) + 1)
    teacher = f"the teacher {config(args.eavesdroppers[0]).demonstrator} ({phases})"
    trained = (
        f"{teacher}, nothing trained"
        if args.controllers_only
        else f"the learned policy trained {args.episodes} episodes on {teacher}"
    )
    text = (
        f"Secrecy rate (bps/Hz per slot) / energy (J per slot) / collisions per episode on {n} episodes "
        f"(seeds {base} + i), K = 8, propagation {args.propagation!r}; {trained}.\n\n{header}\n"
        + "\n".join(lines)
        + "\n"
    )
    atomic_write_text(out / "summary.md", text)
    print(text)


if __name__ == "__main__":
    main()
