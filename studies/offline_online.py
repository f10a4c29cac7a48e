"""Reinforcement learning past the teacher: fine-tuning levers against continued DAgger, with seeds and curves.

For each ``--seeds`` seed: trains (or reuses) the recipe's DAgger clone in ``--setting`` (ctde: one network shared
by the UAVs with a one-hot id; independent; flat) for ``--clone-episodes`` episodes, then every ``--levers``
lever of :data:`train.finetune.LEVERS` from it for ``--episodes`` episodes (the control: the same DAgger run
continued for as many episodes), two runs at a time (:func:`train.runner.run_all`).  Every policy is evaluated
deterministically on ``--eval-episodes`` validation episodes (seeds :data:`VALIDATION_SEED_BASE` + i: neither
training nor evaluation seeds) beside the demonstrator on the same episodes, and written to
``OUT/levers.csv``; ``OUT/curves.png`` draws each lever's training curve: the env's mean team reward per slot of
the training episodes beside the critic's (``q_policy``, the critic's Q of the policy's own action, times
1 - gamma: its per-slot return), so a gain the model sees and the env does not shows up.

``--base-lever L --base-episodes N`` first trains the DAgger lever ``L`` (``dagger: slot planner``) for ``N``
episodes from every clone and starts the ``--levers`` from those runs instead (their control: ``L`` continued);
the base's own row is ``base: L``.  ``--starts DIR ...`` (one finished run per ``--seeds`` seed, in that order)
starts the ``--levers`` from those runs instead and trains no clone.

Run: ``python studies/offline_online.py [--seeds 0 1 2] [--episodes 30] [--levers control residual+demos]
[--setting ctde] [--base-lever 'dagger: slot planner' --base-episodes 400 | --starts RUN ...] [--out runs/offline_online]``
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
from pathlib import Path

import numpy as np
import torch

from agents.td3 import TD3Config
from swarm_env.controllers.demonstrator import EndfireDemonstrator
from swarm_env.evaluation import VALIDATION_SEED_BASE
from train.evaluate import evaluate, evaluate_controller, summarise
from train.finetune import LEVERS, lever_config
from train.loop import load_trained
from train.main_job import recipe_config
from train.plots import figure, read_progress, smooth, train_wall_time
from train.runner import RunSpec, is_finished, run_all

FIELDS = ("secrecy_rate", "energy_j", "reward", "collisions", "out_of_area")


def _evaluate(run: Path, episodes: int, seed_base: int = VALIDATION_SEED_BASE) -> dict[str, float]:
    env, agent, _ = load_trained(run)
    s = summarise(evaluate(env, lambda o: agent.act(o, explore=False), episodes, seed_base))
    return {k: s[k]["mean"] for k in FIELDS}


def _curves(out: Path, runs: dict[str, list[Path]], gamma: float) -> None:
    fig = figure(7.0, 4.0)
    ax = fig.add_subplot(1, 1, 1)
    for i, (lever, folders) in enumerate(runs.items()):
        colour = f"C{i}"
        for j, run in enumerate(folders):
            progress = read_progress(run)
            env_reward = np.asarray(progress["reward"], dtype=float) / 100.0
            ax.plot(
                progress["episode"], smooth(env_reward, 5), color=colour, label=f"{lever} (env)" if j == 0 else None
            )
            q = np.asarray(progress.get("q_policy", []), dtype=float)
            if q.size and np.isfinite(q).any():
                ax.plot(
                    progress["episode"],
                    q * (1.0 - gamma),
                    color=colour,
                    ls="--",
                    lw=0.8,
                    label=f"{lever} (critic)" if j == 0 else None,
                )
    ax.set_xlabel("fine-tuning episode")
    ax.set_ylabel("team reward per slot")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "curves.png", dpi=110)


def _folder_name(name: str) -> str:
    return name.replace(" ", "_").replace("(", "").replace(")", "")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--clone-episodes", type=int, default=200)
    p.add_argument("--episodes", type=int, default=30)
    p.add_argument(
        "--control-episodes",
        type=int,
        default=None,
        help="episodes of the control (continued DAgger), default --episodes; about 2.5x matches the levers' wall time",
    )
    p.add_argument("--levers", nargs="+", default=list(LEVERS), choices=list(LEVERS))
    p.add_argument("--setting", default="ctde", choices=("ctde", "independent", "flat"))
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument(
        "--eval-seed-base",
        type=int,
        default=VALIDATION_SEED_BASE,
        help="first evaluation episode's seed (default the validation seeds; 4e9 for a check on unseen ones)",
    )
    p.add_argument(
        "--base-lever",
        default=None,
        choices=[name for name, (algo, _, _) in LEVERS.items() if algo == "dagger"],
        help="a DAgger lever trained from each clone first; the --levers start from its runs",
    )
    p.add_argument("--base-episodes", type=int, default=400)
    p.add_argument("--starts", nargs="*", default=[], help="finished runs to start the levers from, one per seed")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default="runs/offline_online")
    p.add_argument(
        "--report-only", action="store_true", help="train nothing: evaluate and plot the runs already finished"
    )
    args = p.parse_args()
    torch.set_num_threads(1)
    out = Path(args.out)
    # DAgger has no critic: its ctde and independent clones are one learner (one shared network).
    clone_setting = "flat" if args.setting == "flat" else "ctde"
    if args.starts and args.base_lever:
        p.error("--starts and --base-lever both name where the levers start: give one")
    if args.starts and len(args.starts) != len(args.seeds):
        p.error(f"--starts names {len(args.starts)} runs for {len(args.seeds)} seeds: give one per seed")
    clones = {} if args.starts else {s: out / f"clone_{clone_setting}_s{s}" for s in args.seeds}
    specs = [
        RunSpec(
            f"clone s{s}",
            dataclasses.replace(recipe_config(args.clone_episodes, s), setting=clone_setting).to_dict(),
            str(folder),
        )
        for s, folder in clones.items()
    ]
    if not args.report_only:
        run_all(specs, jobs=args.jobs, progress=True)
    bases: dict[int, Path] = {}
    if args.base_lever:
        name = f"base: {args.base_lever}"
        bases = {s: out / args.setting / f"base_{_folder_name(args.base_lever)}_s{s}" for s in args.seeds}
        specs = [
            RunSpec(
                f"{name} s{s}",
                lever_config(args.base_lever, str(clones[s].resolve()), args.base_episodes, s).to_dict(),
                str(folder),
            )
            for s, folder in bases.items()
        ]
        if not args.report_only:
            run_all(specs, jobs=args.jobs, progress=True)
    starts = {s: Path(d) for s, d in zip(args.seeds, args.starts)} or bases or clones
    runs: dict[str, list[Path]] = {}
    specs = []
    for lever in args.levers:
        for s in args.seeds:
            control = LEVERS[lever][0] == "dagger"
            episodes = args.control_episodes if control and args.control_episodes else args.episodes
            cfg = lever_config(lever, str(starts[s].resolve()), episodes, s)
            if args.setting != clone_setting and not control:
                cfg = dataclasses.replace(cfg, setting=args.setting)
            name = f"{lever} ({episodes} episodes)" if control and args.control_episodes else lever
            folder = out / args.setting / f"{_folder_name(name)}_s{s}"
            specs.append(RunSpec(f"{name} s{s}", cfg.to_dict(), str(folder)))
            runs.setdefault(name, []).append(folder)
    if args.report_only:
        finished = {str(Path(spec.run_dir).resolve()) for spec in specs if is_finished(spec)}
        runs = {lever: [f for f in folders if str(f.resolve()) in finished] for lever, folders in runs.items()}
        results = {}
    else:
        results = {r.run_dir: r for r in run_all(specs, jobs=args.jobs, progress=True)}
    swarm = recipe_config(1).swarm_config()
    demo = summarise(
        evaluate_controller(swarm, EndfireDemonstrator(swarm), args.eval_episodes, args.eval_seed_base, "formation")
    )
    rows = [{"lever": "demonstrator", "seed": "", "wall_time_s": "", **{k: demo[k]["mean"] for k in FIELDS}}]
    for s, folder in [*clones.items(), *bases.items()]:
        rows.append(
            {
                "lever": "clone" if folder == clones[s] else f"base: {args.base_lever}",
                "seed": s,
                "wall_time_s": "",
                **_evaluate(folder, args.eval_episodes, args.eval_seed_base),
            }
        )
    for lever, folders in runs.items():
        for folder in folders:
            s = int(folder.name.rsplit("_s", 1)[1])
            result = results.get(str(folder.resolve()))
            if result is not None and result.status == "failed":
                print(f"{lever} s{s} failed: {result.error}")
                continue
            wall = train_wall_time(folder)
            rows.append(
                {
                    "lever": lever,
                    "seed": s,
                    "wall_time_s": round(wall, 1),
                    **_evaluate(folder, args.eval_episodes, args.eval_seed_base),
                }
            )
    with open(out / f"levers_{args.setting}.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, ["lever", "seed", "wall_time_s", *FIELDS])
        writer.writeheader()
        writer.writerows(rows)
    print("| lever | seed | secrecy (bps/Hz) | energy (J/slot) | reward / episode | collisions | wall (s) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['lever']} | {r['seed']} | {r['secrecy_rate']:.3f} | {r['energy_j']:.0f} | {r['reward']:.1f} | "
            f"{r['collisions']:.2f} | {r['wall_time_s']} |"
        )
    for lever in ["clone", *([f"base: {args.base_lever}"] if bases else []), *runs]:
        values = [r["reward"] for r in rows if r["lever"] == lever]
        if values:
            print(f"{lever}: reward {np.mean(values):.1f} +- {np.std(values):.1f} over {len(values)} seeds")
    _curves(out, runs, TD3Config().gamma)


if __name__ == "__main__":
    main()
