"""Learned swarms under position (or phase) errors that read the error: DAgger on the error-aware E-null teacher,
then paired evolution strategies from the env's own reward, against the error-aware E-null controller on paired
episodes.

Under ``position_error_std_m`` the end-fire recipe trained "under the error" is the recipe's weights bit for bit
(its teacher plans for exact positions), and it loses to the error-aware controller
(``studies/imperfect_paired.py``).  Here the teacher is :class:`ENullDemonstrator` with ``error_aware=True`` (the
formation placed by the expected secrecy the error leaves, :meth:`MultiNullController.expected_secrecy`) and
constant pair spacings ``(D_min + spacing_margin) 2^i``: a compact formation reaches nearer the best place than
the controller's zeroing multiples.  The clone is trained under the error (the teacher's labels depend on it);
``studies/paired_es.py --clone RUN`` then fine-tunes its output layer from the reward under the same error.

Every policy flies the same ``--eval-episodes`` episodes (the same start, eavesdropper walk and error draws, the
noise being counter-based), so each difference is taken episode by episode: mean ± the standard error of the
paired difference.  Writes ``OUT/paired.csv`` (one row per policy and episode) and ``OUT/summary.md``.

Run (from the repository's root, as it imports ``studies/imperfect_paired.py`` and ``studies/paired_es.py``; this
is ``studies/imperfect_learner.py``): ``python -m studies.imperfect_learner [--position-error 0.01]
[--phase-error 0] [--seeds 0 1] [--episodes 400] [--es RUN_DIR ...] [--seed-base 3000000000] [--out
runs/imperfect_learner]``; ``--es`` names finished ``studies/paired_es.py`` folders (their ``head.pt``) whose clone
is one of this study's runs.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import torch

from studies.imperfect_paired import paired
from studies.paired_es import HeadCorrected, fly
from swarm_env.controllers.multinull import MultiNullController
from swarm_env.evaluation import EVAL_SEED_BASE, evaluate_controller
from train.finetune import FORMATION_CHANNEL_SCALE
from train.logs import atomic_write_rows, atomic_write_text
from train.loop import load_base_policy, load_run_config, make_shield
from train.main_job import error_aware_recipe_config
from train.runner import RunSpec, train_all

REFERENCE = "E-null controller, error-aware"


def fly_clone(run_dir: str | Path, seeds: list[int], head: dict | None = None) -> dict[str, np.ndarray]:
    """The clone of ``run_dir`` (with the output-layer correction ``head``, a loaded ``studies/paired_es.py``
    ``head.pt``, if given) on ``seeds``, behind the run's collision shield as its own evaluations fly it."""
    cfg = load_run_config(run_dir)
    swarm = cfg.evaluation_swarm_config()
    reach = np.tile(np.asarray(FORMATION_CHANNEL_SCALE, dtype=np.float32), swarm.num_uavs)
    policy = HeadCorrected(load_base_policy(run_dir, cfg), reach)
    n = len(seeds)
    if head is None:
        dw, db = torch.zeros(n, reach.size, policy.hidden), torch.zeros(n, reach.size)
    else:
        dw, db = head["dW"].expand(n, -1, -1), head["db"].expand(n, -1)
    return fly(policy, swarm, dw, db, seeds, make_shield(cfg))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--position-error", type=float, default=0.01, help="m, per axis")
    p.add_argument("--phase-error", type=float, default=0.0, help="degrees")
    p.add_argument("--spacing-margin", type=float, default=0.2, help="m beyond D_min of the teacher's pairs")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--episodes", type=int, default=400)
    p.add_argument("--es", nargs="*", default=[], help="finished studies/paired_es.py folders of these clones")
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--seed-base", type=int, default=EVAL_SEED_BASE)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default="runs/imperfect_learner")
    args = p.parse_args()
    if args.position_error < 0 or args.phase_error < 0 or not (args.position_error > 0 or args.phase_error > 0):
        p.error(
            f"--position-error (m) and --phase-error (degrees) must be >= 0, one > 0, got {args.position_error}, "
            f"{args.phase_error}"
        )
    errors = {"position_error_std_m": args.position_error, "phase_error_std_rad": math.radians(args.phase_error)}
    errors = {name: value for name, value in errors.items() if value > 0}
    if args.eval_episodes < 2:
        p.error(f"--eval-episodes must be >= 2 (a paired standard error), got {args.eval_episodes}")
    torch.set_num_threads(1)
    out = Path(args.out)
    configs = [error_aware_recipe_config(args.episodes, errors, seed, args.spacing_margin) for seed in args.seeds]
    specs = [
        RunSpec(f"clone s{seed}", cfg.to_dict(), str(out / "runs" / f"clone_s{seed}"))
        for seed, cfg in zip(args.seeds, configs)
    ]
    train_all(specs, jobs=args.jobs)
    seeds = [args.seed_base + i for i in range(args.eval_episodes)]
    teacher_cfg = configs[0]  # every seed's teacher is the same
    swarm = teacher_cfg.evaluation_swarm_config()
    flown: dict[str, dict[str, np.ndarray]] = {}

    def controller(name: str, ctrl, mode: str) -> None:
        runs = evaluate_controller(swarm, ctrl, args.eval_episodes, args.seed_base, action_mode=mode)
        flown[name] = {key: np.array([r[key] for r in runs]) for key in ("secrecy_rate", "energy_j", "collisions")}

    controller(REFERENCE, MultiNullController(swarm, error_aware=True), "velocity")
    controller("E-null controller, error-blind", MultiNullController(swarm), "velocity")
    controller("teacher (E-null demonstrator, error-aware)", teacher_cfg.make_demonstrator(), "formation")
    for spec in specs:
        flown[spec.name] = fly_clone(spec.run_dir, seeds)
    for es_dir in args.es:
        head = torch.load(Path(es_dir) / "head.pt", weights_only=False)
        clone = head["args"]["clone"]
        flown[f"paired ES on {Path(clone).name}"] = fly_clone(clone, seeds, head)
    rows, lines = [], []
    reference = flown[REFERENCE]["secrecy_rate"]
    for name, f in flown.items():
        for i in range(args.eval_episodes):
            rows.append(
                dict(
                    policy=name,
                    episode=i,
                    seed=seeds[i],
                    **{k: float(v[i]) for k, v in f.items() if k in ("secrecy_rate", "energy_j", "collisions")},
                )
            )
        m, se = paired(f["secrecy_rate"], reference) if name != REFERENCE else (0.0, 0.0)
        mark = " (> 2 SE)" if abs(m) > 2 * se > 0 else ""
        lines.append(
            f"| {name} | {f['secrecy_rate'].mean():.3f} | {m:+.3f} ± {se:.3f}{mark} | "
            f"{f['energy_j'].mean():.1f} | {f['collisions'].mean():.2f} |"
        )
        print(lines[-1], flush=True)
    atomic_write_rows(out / "paired.csv", rows, lineterminator="\n")
    text = (
        f"Secrecy rate (bps/Hz per slot) under {1000 * args.position_error:g} mm of position error and "
        f"{args.phase_error:g} degrees of phase error, K = 8, E = 1, on "
        f"{args.eval_episodes} paired episodes (seeds {args.seed_base} + i); difference from the {REFERENCE}: mean ± "
        "standard error of the episode-by-episode difference; energy J per slot; collisions per episode.\n\n"
        f"| policy | secrecy | minus {REFERENCE} | energy (J) | collisions |\n|---|---|---|---|---|\n"
        + "\n".join(lines)
        + "\n"
    )
    atomic_write_text(out / "summary.md", text)
    print(text)


if __name__ == "__main__":
    main()
