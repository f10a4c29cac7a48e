"""Learned swarms that form without collisions: the recipe's ctde clone at K UAVs, per teacher, network, budget and
collision shield.

A clone of the end-fire demonstrator collides while its line forms, and only then (issue 28; ``studies/any_k.py
--forming-slots``): in the few, diverse states of a swarm flying in from a random start its coarse offsets are
metres off (the K = 16 recipe's clone: median 1.13 m in the first slot, 0.03 m once the line stands; the coarse channel
spans the 40 m area), so UAVs meet on their way in.  Levers measured here:

- the teacher: ``--margins`` (its ``spacing_margin``, m) and ``--staggers`` (``EndfireDemonstrator(stagger=s)``:
  arriving UAVs aim ``s`` m sideways, alternate sides, and close the line with the millimetre-precise fine channel);
- the budget: ``--episodes`` (in episodes of 100 slots), ``--train-slots`` (shorter training episodes, more of them:
  more forming states for the same slots), ``--updates-per-step`` and ``--label-weights`` (DAgger's);
- the network: ``--networks mlp set`` (the recipe's MLP with a one-hot id, or the deep-sets actor with its place's
  binary digits);
- the collision shield (:class:`swarm_env.controllers.shield.CollisionShield`, ``--shield-rules push hold``,
  ``--clearance``), flown after the trained clone;
- and a diagnosis, ``--swap-channels``: the clone flying some of its action channels from the teacher, to see
  which channels' precision its secrecy lacks.

Per K in ``--sizes`` and per variant it trains the recipe's ctde clone (:func:`train.main_job.clone_at_size`),
seed ``--seed``, and evaluates the clone, the clone behind each shield rule and the teacher on ``--eval-episodes``
episodes (seeds ``--seed-base`` + i, default the validation seeds), with the collisions of the first
:data:`swarm_env.evaluation.FORMING_SLOTS` slots and after; ``--causal`` adds the causal controller, the ceiling.
Finished runs are evaluated again, not retrained.  Writes ``OUT/forming.csv`` (one row per K, variant, policy and
episode), ``OUT/summary.md`` and ``OUT/curves.png`` (each run's training secrecy and collisions).

Run: ``python studies/forming.py [--sizes 16] [--margins 0.5] [--staggers 0 0.3] [--networks mlp] [--episodes 75]
[--train-slots 100] [--updates-per-step 1] [--shield-rules push] [--seed 0] [--eval-episodes 10] [--causal]
[--out runs/forming]``
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from swarm_env.controllers.shield import RULES, CollisionShield
from swarm_env.evaluation import (
    FORMING_SLOTS,
    METRICS,
    VALIDATION_SEED_BASE,
    evaluate,
    evaluate_causal,
    evaluate_controller,
)
from swarm_env.slot import offset_range
from train.config import TrainConfig
from train.logs import atomic_write_rows, atomic_write_text
from train.loop import load_trained
from train.main_job import clone_at_size
from train.plots import figure, read_progress, smooth
from train.runner import RunSpec, train_all


def forming_config(
    num_uavs: int,
    episodes: int,
    seed: int,
    margin: float,
    stagger: float,
    train_slots: int = 100,
    network: str = "mlp",
    updates_per_step: float = 1.0,
    label_weights: tuple[float, ...] = (),
) -> TrainConfig:
    """The recipe's ctde clone at ``num_uavs`` on the end-fire teacher with ``spacing_margin=margin`` m and
    ``stagger`` m; trained on episodes of ``train_slots`` slots, ``episodes * 100 // train_slots`` of them (the
    same UAV-slots as ``episodes`` episodes of 100); ``network`` 'mlp' (the recipe's, a one-hot id) or 'set' (the
    deep-sets actor reading its place's binary digits, every row kept); ``updates_per_step`` its DAgger updates per
    env step (the recipe's 1: each of the K rows of a step is then seen K/8 times less often than at K = 8);
    ``label_weights`` its squared error's weight per action channel (``agent.label_weights``)."""
    teacher = {"spacing_margin": float(margin), "stagger": float(stagger)}
    cfg = clone_at_size(num_uavs, episodes * 100 // train_slots, seed, teacher)
    agent = {
        **cfg.agent,
        "lr_decay_updates": int(100 * episodes * updates_per_step),
        "updates_per_step": updates_per_step,
    }
    if label_weights:
        agent["label_weights"] = list(label_weights)
    if network == "set":
        agent.update(network="set", set_place="binary", capacity=episodes * 100 * num_uavs)
    return replace(cfg, env={**cfg.env, "episode_length": train_slots}, agent=agent)


def evaluation_config(cfg: TrainConfig) -> TrainConfig:
    """``cfg`` flying the scenario's episodes (100 slots), whatever it trained on."""
    return replace(cfg, env={key: value for key, value in cfg.env.items() if key != "episode_length"})


#: Action channels of the formation mode a clone may fly from its teacher instead (``--swap-channels``).
CHANNELS = {"translation": [0, 1, 2], "coarse": [3, 4, 5], "fine": [6, 7, 8], "phase": [9], "phase+fine": [6, 7, 8, 9]}


def with_teacher_channels(policy, teacher, channels: list[int]):
    """``policy`` (a multi-agent clone: observation -> (K, 11)) flying ``channels`` of each action from ``teacher``
    (its label for the state the observation carries): which channels' precision the clone's secrecy lacks."""

    def swapped(observation):
        action = np.array(policy(observation), dtype=np.float32)
        label = teacher.act_on_states(np.asarray(observation.state)[None])[0].reshape(action.shape)
        action[:, channels] = label[:, channels]
        return action

    return swapped


def offset_errors(env, policy, teacher, episodes: int, seed_base: int, slots: int = 6) -> list[tuple[float, float]]:
    """Per slot ``t < slots`` and then over the rest: the (median, max) over UAVs and episodes of the clone's coarse
    offset error, m (``|a[3:6] - label[3:6]|`` times the area's span per axis, the largest axis), against its
    teacher's label for the state the clone flies."""
    scale = offset_range(env.config)
    errors: list[list[float]] = [[] for _ in range(slots + 1)]
    for i in range(episodes):
        obs, _ = env.reset(seed=seed_base + i)
        done, t = False, 0
        while not done:
            action = np.asarray(policy(obs), dtype=np.float64)
            label = teacher.act_on_states(np.asarray(obs.state)[None])[0].reshape(action.shape)
            errors[min(t, slots)].extend(np.max(np.abs(action[:, 3:6] - label[:, 3:6]) * scale, axis=-1))
            obs, _r, terminated, truncated, _info = env.step(action)
            done, t = terminated or truncated, t + 1
    return [(float(np.median(e)), float(np.max(e))) for e in errors]


def plot_runs(runs: dict[str, str], out_png: Path) -> None:
    """Training secrecy and collisions per episode of every run (10-episode running means)."""
    fig = figure(9.0, 3.4)
    axes = [fig.add_subplot(1, 2, i + 1) for i in range(2)]
    for label, run_dir in runs.items():
        progress = read_progress(run_dir)
        axes[0].plot(smooth(progress["secrecy_rate"], 10), label=label)
        axes[1].plot(smooth(progress["collisions"], 10), label=label)
    axes[0].set_ylabel("secrecy rate per slot (bps/Hz)")
    axes[1].set_ylabel("collisions per episode")
    for ax in axes:
        ax.set_xlabel("training episode")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_png)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[16])
    p.add_argument("--margins", type=float, nargs="+", default=[0.5], help="m: the teacher's spacing_margin")
    p.add_argument("--staggers", type=float, nargs="+", default=[0.0, 0.3], help="m: the teacher's stagger")
    p.add_argument("--episodes", type=int, default=75, help="training budget, in episodes of 100 slots")
    p.add_argument(
        "--train-slots", type=int, default=100, help="slots per training episode (more episodes, the same slots)"
    )
    p.add_argument("--networks", nargs="+", choices=("mlp", "set"), default=["mlp"], help="the clone's actor")
    p.add_argument("--updates-per-step", type=float, default=1.0, help="DAgger updates per env step")
    p.add_argument(
        "--label-weights", type=float, nargs="*", default=[], help="the clone's loss weight per action channel"
    )
    p.add_argument("--shield-rules", nargs="+", choices=RULES, default=["push"], help="the shield's rules to fly")
    p.add_argument(
        "--swap-channels", nargs="*", choices=list(CHANNELS), default=[], help="fly these channels from the teacher"
    )
    p.add_argument("--offset-errors", action="store_true", help="the clone's coarse offset error per slot")
    p.add_argument("--clearance", type=float, default=0.05, help="m: the shield's clearance beyond D_min")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--seed-base", type=int, default=VALIDATION_SEED_BASE)
    p.add_argument("--causal", action="store_true", help="also the causal controller (the ceiling)")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default="runs/forming")
    args = p.parse_args()
    torch.set_num_threads(1)
    out = Path(args.out)
    variants = [(m, s, net) for m in args.margins for s in args.staggers for net in args.networks]
    configs = {
        (k, m, s, net): forming_config(
            k, args.episodes, args.seed, m, s, args.train_slots, net, args.updates_per_step, tuple(args.label_weights)
        )
        for k in sorted(args.sizes, reverse=True)
        for m, s, net in variants
    }
    specs = {
        key: RunSpec(
            f"K = {key[0]}, margin {key[1]:g} m, stagger {key[2]:g} m, {key[3]}",
            cfg.to_dict(),
            str(out / "runs" / f"k{key[0]}_m{key[1]:g}_s{key[2]:g}_{key[3]}"),
        )
        for key, cfg in configs.items()
    }
    train_all(list(specs.values()), jobs=args.jobs)
    n, base = args.eval_episodes, args.seed_base
    rows, lines, offsets = [], [], []

    def report(k, m, s, net, name, done, ceiling):
        rows.extend(
            dict(
                num_uavs=k, margin=m, stagger=s, network=net, policy=name, episode=i, **{key: r[key] for key in METRICS}
            )
            for i, r in enumerate(done)
        )
        mean = {key: float(np.mean([r[key] for r in done])) for key in (*METRICS, "forming_collisions")}
        share = f"{100 * mean['secrecy_rate'] / ceiling:.1f} %" if ceiling else "-"
        lines.append(
            f"| {k} | {m} | {s} | {net} | {name} | {mean['secrecy_rate']:.3f} | {mean['energy_j']:.0f} | "
            f"{mean['collisions']:.2f} | {mean['forming_collisions']:.2f} | "
            f"{mean['collisions'] - mean['forming_collisions']:.2f} | {share} |"
        )
        print(lines[-1], flush=True)

    for k in sorted(args.sizes):
        ceiling = None
        if args.causal:
            causal = evaluate_causal(configs[(k, *variants[0])].swarm_config(), n, seed_base=base)
            ceiling = float(np.mean([r["secrecy_rate"] for r in causal]))
            report(k, "-", "-", "-", "causal controller", causal, ceiling)
        for m, s, net in variants:
            cfg = evaluation_config(configs[(k, m, s, net)])
            env, agent, _ = load_trained(specs[(k, m, s, net)].run_dir, cfg)
            clone = lambda o: agent.act(o, explore=False)  # noqa: E731
            report(k, m, s, net, "clone", evaluate(env, clone, n, seed_base=base), ceiling)
            for rule in args.shield_rules:
                shielded = CollisionShield(env.config, args.clearance, rule).wrap(clone)
                report(k, m, s, net, f"clone + shield ({rule})", evaluate(env, shielded, n, seed_base=base), ceiling)
            if args.offset_errors:
                errs = offset_errors(env, clone, cfg.make_demonstrator(), n, base)
                cells = " | ".join(f"{med:.2f} / {top:.2f}" for med, top in errs)
                offsets.append(f"| {k} | {m} | {s} | {net} | {cells} |")
            for group in args.swap_channels:
                swapped = with_teacher_channels(clone, cfg.make_demonstrator(), CHANNELS[group])
                report(
                    k, m, s, net, f"clone, {group} from the teacher", evaluate(env, swapped, n, seed_base=base), ceiling
                )
            if net == variants[0][2]:
                teacher = evaluate_controller(env.config, cfg.make_demonstrator(), n, base, action_mode="formation")
                report(k, m, s, "-", "teacher", teacher, ceiling)
    atomic_write_rows(out / "forming.csv", rows, lineterminator="\n")
    plot_runs({spec.name: spec.run_dir for spec in specs.values()}, out / "curves.png")
    header = (
        "| K | spacing margin (m) | stagger (m) | network | policy | secrecy (bps/Hz per slot) | energy (J per slot) | "
        f"collisions per episode | of them in the first {FORMING_SLOTS} slots | after | of the causal ceiling |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|"
    )
    text = (
        f"The recipe's ctde clone, {args.episodes * 100 // args.train_slots} training episodes of {args.train_slots} "
        f"slots, {args.updates_per_step:g} updates per env step, label weights {args.label_weights or 'equal'}, seed {args.seed}, and its teacher, on {n} "
        f"episodes (seeds {base} + i).\n\n{header}\n" + "\n".join(lines) + "\n"
    )
    if offsets:
        text += (
            "\nThe clone's coarse offset error against its teacher's label, m (median / max over UAVs and episodes), "
            "by slot:\n\n| K | spacing margin (m) | stagger (m) | network | slot 0 | 1 | 2 | 3 | 4 | 5 | after |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|\n" + "\n".join(offsets) + "\n"
        )
    atomic_write_text(out / "summary.md", text)
    print(text)


if __name__ == "__main__":
    main()
