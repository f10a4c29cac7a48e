"""One policy for any swarm size against a policy per size: the deep-sets DAgger clone trained on a mix of K.

Every run imitates the same teacher, the end-fire demonstrator with ``spacing_margin=0.2`` m (0.7 m between
neighbours: the 32-UAV line fits the 40 m area) and ``--order``: 'index' (default: UAV k takes place k, so the
any-K policy reads its place, ``--place``: k's binary digits (default) or ``k / (K - 1)``, ``agent.set_place``) or 'projection' (the UAVs ranked
along the line: a teacher blind to the UAVs' names, which a policy without any id could copy, if it can learn
it).  The runs, each the ctde clone of the main job's recipe (:func:`train.main_job.clone_config`: DAgger, the
formation mode, the phase observation, each UAV's own observation), ``--seed``:

- per K in ``--sizes``: the recipe's per-UAV MLP with a one-hot id, ``--episodes`` episodes at that K;
- any K: :class:`agents.set_policy.SetDAgger` (``agent.network='set'``), ``--any-episodes`` (default
  ``--episodes``) episodes per size with the sizes in turn (``TrainConfig.sizes``), the largest first (its first
  episode fixes the label scales).

Then each policy and the teacher on ``--eval-episodes`` episodes (seeds ``--seed-base`` + i; default the validation
seeds) at every size, the any-K policy also at ``--unseen-sizes``, sizes it never trained at (the teacher there takes
binomial weights where K is no power of 2) and, with ``--causal``, the causal controller (the ceiling).  Writes
``OUT/any_k.csv`` (one row per size, policy and episode), ``OUT/summary.md`` (means, the any-K policy as a
fraction of the per-K one and both of the ceiling; with ``--forming-slots N`` the learned policies' collisions in
the first N slots and after; with ``--teacher-margins`` the teacher alone at other spacings) and ``OUT/curves.png`` (training secrecy per run and size).

Run: ``python studies/any_k.py [--sizes 4 8 16 32] [--episodes 75] [--order index] [--place binary] [--seed 0]
[--eval-episodes 10] [--unseen-sizes 6 12 24] [--causal] [--forming-slots 5] [--teacher-margins 0.2 0.5 1]
[--out runs/any_k]``
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from agents.dagger import PLACE_CODES
from swarm_env.controllers.demonstrator import ORDERS, EndfireDemonstrator
from swarm_env.evaluation import METRICS, VALIDATION_SEED_BASE, evaluate, evaluate_causal, evaluate_controller
from train.config import TrainConfig
from train.logs import atomic_write_rows, atomic_write_text
from train.loop import load_trained
from train.main_job import clone_at_size
from train.plots import figure, read_progress, smooth
from train.runner import RunSpec, train_all

#: The teacher of every run, with ``order`` (the module docstring).
TEACHER = {"spacing_margin": 0.2}
POLICIES = ("any K (deep sets, one policy)", "per K (MLP, one-hot id)", "their teacher", "causal controller")


def per_size_config(num_uavs: int, episodes: int, seed: int = 0, order: str = "index") -> TrainConfig:
    """The recipe's ctde clone at ``num_uavs`` UAVs on the teacher with ``order``."""
    return clone_at_size(num_uavs, episodes, seed, {**TEACHER, "order": order})


def any_size_config(
    sizes: list[int], episodes: int, seed: int = 0, order: str = "index", place: str = "binary"
) -> TrainConfig:
    """The deep-sets clone on ``sizes`` in turn, largest first, ``episodes`` episodes per size (reading its place
    where the teacher assigns places by name); its own evaluations fly the largest size."""
    largest_first = sorted(sizes, reverse=True)
    total = episodes * len(largest_first)
    rows = episodes * 100 * sum(largest_first)  # every UAV-slot of the run is kept
    base = per_size_config(largest_first[0], total, seed, order)
    agent = {
        **base.agent,
        "network": "set",
        "set_place": place if order == "index" else "none",
        "capacity": rows,
        "lr_decay_updates": 100 * total,
    }
    return replace(base, sizes=largest_first, agent=agent)


def collisions_while_forming(env, policy, episodes: int, seed_base: int, slots: int) -> tuple[float, float]:
    """Collisions per episode in the first ``slots`` slots (while the line forms) and in the rest, over
    ``episodes`` episodes with seeds ``seed_base + i`` (the evaluation episodes, flown again)."""
    first = rest = 0.0
    for i in range(episodes):
        obs, _ = env.reset(seed=seed_base + i)
        done, t = False, 0
        while not done:
            obs, _r, terminated, truncated, info = env.step(policy(obs))
            first, rest = (first + info["collisions"], rest) if t < slots else (first, rest + info["collisions"])
            done, t = terminated or truncated, t + 1
    return first / episodes, rest / episodes


def plot_by_size(any_run: str, per_runs: dict[int, str], out_png: Path) -> None:
    """One panel per K: the training-episode secrecy of the per-K run and of the any-K run's episodes at that K
    (every ``len(sizes)``-th of its episodes, largest size first), each against the episodes flown at that size,
    a 10-episode running mean."""
    sizes = sorted(per_runs)
    any_secrecy = read_progress(any_run)["secrecy_rate"]
    fig = figure(4.0 * len(sizes), 3.4)
    for i, k in enumerate(sizes):
        ax = fig.add_subplot(1, len(sizes), i + 1)
        ax.plot(smooth(read_progress(per_runs[k])["secrecy_rate"], 10), label="per K (MLP, one-hot id)")
        ax.plot(smooth(any_secrecy[sizes[::-1].index(k) :: len(sizes)], 10), label="any K (deep sets)")
        ax.set_title(f"K = {k}")
        ax.set_xlabel(f"training episodes at K = {k}")
        ax.grid(alpha=0.3)
    fig.axes[0].set_ylabel("secrecy rate per slot (bps/Hz)")
    fig.axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_png)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[4, 8, 16, 32])
    p.add_argument("--episodes", type=int, default=75, help="training episodes per size (each run)")
    p.add_argument("--order", choices=ORDERS, default="index", help="the teacher's places: by name or ranked")
    p.add_argument(
        "--place",
        choices=[c for c in PLACE_CODES if c != "none"],
        default="binary",
        help="how the any-K policy reads its place (with --order index)",
    )
    p.add_argument(
        "--any-episodes", type=int, default=None, help="the any-K run's episodes per size (default --episodes)"
    )
    p.add_argument(
        "--unseen-sizes",
        type=int,
        nargs="*",
        default=[],
        help="sizes the any-K policy never trained at, evaluated beside its teacher there (at most agent.max_agents)",
    )
    p.add_argument(
        "--causal",
        action="store_true",
        help="also the causal controller, the ceiling (slow: ~1.5 min per episode at K = 32)",
    )
    p.add_argument(
        "--forming-slots",
        type=int,
        default=0,
        help="also split the learned policies' collisions into the first N slots (forming) and the rest",
    )
    p.add_argument(
        "--teacher-margins",
        type=float,
        nargs="*",
        default=[],
        help="also the teacher alone at these spacing_margin values (m), at every size",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--seed-base", type=int, default=VALIDATION_SEED_BASE)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default="runs/any_k")
    args = p.parse_args()
    if any(k < 2 for k in args.sizes):
        p.error(f"--sizes must be integers >= 2, got {args.sizes}")
    if args.eval_episodes < 1 or args.episodes < 1:
        p.error("--episodes and --eval-episodes must be >= 1")
    torch.set_num_threads(1)
    out = Path(args.out)
    sizes = sorted(args.sizes)
    any_spec = RunSpec(
        "any K",
        any_size_config(sizes, args.any_episodes or args.episodes, args.seed, args.order, args.place).to_dict(),
        str(out / "runs" / "any_k"),
    )
    per_specs = {
        k: RunSpec(
            f"K = {k}",
            per_size_config(k, args.episodes, args.seed, args.order).to_dict(),
            str(out / "runs" / f"k{k}"),
        )
        for k in sizes
    }
    train_all([any_spec] + [per_specs[k] for k in reversed(sizes)], jobs=args.jobs)
    rows, lines, forming, margins = [], [], [], []
    n, base = args.eval_episodes, args.seed_base
    any_cfg = any_size_config(sizes, args.any_episodes or args.episodes, args.seed, args.order, args.place)
    for k in sizes + sorted(set(args.unseen_sizes) - set(sizes)):
        env, any_agent, _ = load_trained(any_spec.run_dir, any_cfg.at_size(k))
        runs = {POLICIES[0]: evaluate(env, lambda o: any_agent.act(o, explore=False), n, seed_base=base)}
        if k in per_specs:
            per_env, per_agent, _ = load_trained(per_specs[k].run_dir)
            runs[POLICIES[1]] = evaluate(per_env, lambda o: per_agent.act(o, explore=False), n, seed_base=base)
        runs[POLICIES[2]] = evaluate_controller(
            env.config, any_cfg.make_demonstrator(k), n, base, action_mode="formation"
        )
        if args.causal:
            runs[POLICIES[3]] = evaluate_causal(env.config, n, seed_base=base)
        for margin in args.teacher_margins:
            swarm = env.config
            teacher = EndfireDemonstrator(swarm, **{**any_cfg.demonstrator, "spacing_margin": margin})
            done = evaluate_controller(swarm, teacher, n, base, action_mode="formation")
            margins.append(
                f"| {k} | {margin:g} | {np.mean([r['secrecy_rate'] for r in done]):.3f} | "
                f"{np.mean([r['collisions'] for r in done]):.2f} |"
            )
        if args.forming_slots:
            learned = [(POLICIES[0], env, any_agent)] + ([(POLICIES[1], per_env, per_agent)] if k in per_specs else [])
            for name, each_env, each_agent in learned:
                first, rest = collisions_while_forming(
                    each_env, lambda o: each_agent.act(o, explore=False), n, base, args.forming_slots
                )
                forming.append(f"| {k} | {name} | {first:.2f} | {rest:.2f} |")
        for name in runs:
            for i, r in enumerate(runs[name]):
                rows.append(dict(num_uavs=k, policy=name, episode=i, **{m: r[m] for m in METRICS}))
        mean = {name: {m: float(np.mean([r[m] for r in runs[name]])) for m in METRICS} for name in runs}
        cells = " | ".join(
            f"{mean[name]['secrecy_rate']:.3f} / {mean[name]['energy_j']:.0f} / {mean[name]['collisions']:.2f}"
            if name in mean
            else ("not run" if name == POLICIES[3] else "not trained")
            for name in POLICIES
        )
        if k in per_specs:
            ratio = f"{100 * mean[POLICIES[0]]['secrecy_rate'] / max(mean[POLICIES[1]]['secrecy_rate'], 1e-12):.1f} %"
        else:
            ratio = f"{100 * mean[POLICIES[0]]['secrecy_rate'] / max(mean[POLICIES[2]]['secrecy_rate'], 1e-12):.1f} % of the teacher"
        ceiling = (
            f"{100 * mean[POLICIES[0]]['secrecy_rate'] / max(mean[POLICIES[3]]['secrecy_rate'], 1e-12):.1f} % / "
            f"{100 * mean[POLICIES[1]]['secrecy_rate'] / max(mean[POLICIES[3]]['secrecy_rate'], 1e-12):.1f} %"
            if POLICIES[3] in mean and POLICIES[1] in mean
            else "-"
        )
        lines.append(f"| {k} | {cells} | {ratio} | {ceiling} |")
        print(lines[-1], flush=True)
    atomic_write_rows(out / "any_k.csv", rows, lineterminator="\n")
    plot_by_size(any_spec.run_dir, {k: spec.run_dir for k, spec in per_specs.items()}, out / "curves.png")
    header = (
        "| K | "
        + " | ".join(POLICIES)
        + " | any K / per K | any K, per K / causal |\n|---|"
        + "---|" * (len(POLICIES) + 2)
    )
    text = (
        f"Secrecy rate (bps/Hz per slot) / energy (J per slot) / collisions per episode on {n} episodes "
        f"(seeds {base} + i); per-K runs {args.episodes} episodes each, the any-K run "
        f"{args.any_episodes or args.episodes} per size ({sizes}), seed {args.seed}, teacher order {args.order!r}, the any-K policy's place code {args.place if args.order == 'index' else 'none'!r}.\n\n{header}\n"
        + "\n".join(lines)
        + "\n"
    )
    if margins:
        text += (
            "\nThe teacher alone at other neighbour spacings (D_min + spacing_margin):\n\n"
            "| K | spacing_margin (m) | secrecy | collisions / episode |\n|---|---|---|---|\n"
            + "\n".join(margins)
            + "\n"
        )
    if forming:
        text += (
            f"\nCollisions per episode of the learned policies, in the first {args.forming_slots} slots (the line "
            "forming) and in the rest:\n\n| K | policy | forming | after |\n|---|---|---|---|\n"
            + "\n".join(forming)
            + "\n"
        )
    atomic_write_text(out / "summary.md", text)
    print(text)


if __name__ == "__main__":
    main()
