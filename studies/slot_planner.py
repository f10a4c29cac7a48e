"""Decision-time planning on the reward model: the teacher, its clones and DAgger with the planner in the loop.

:class:`agents.planner.SlotPlanner` picks, every slot, the best of a policy's formation-mode action and
``--candidates`` horizontal translations of it on the slot's reward model (eq. (20) through the torch twin).  This
study flies, on the same ``--eval-episodes`` episodes (seeds ``--seed-base`` + i; default the validation seeds):

- the end-fire demonstrator alone and planned (a better teacher, a row of its own, not the lever);
- the causal controller (the hand-made ceiling that cruises);
- per seed of a finished ``studies/offline_online.py --setting flat`` folder (``--runs``): the DAgger clone alone
  and planned at deployment only, the control (DAgger continued) and the lever ``dagger: slot planner`` (DAgger
  continued with the planner choosing the translation in training and evaluation: the teacher labels the states
  the planned swarm visits), and with ``--refine N`` the lever with N Adam steps of refinement on top;

and writes ``OUT/rows.csv`` (means per policy and seed) and ``OUT/paired.csv`` (the lever minus the control,
episode by episode: mean and standard error).

``--run DIR ...`` adds other planned runs, flat or ctde (the main job's ``results/main/planned`` and
``results/main/mission``), as trained and, with ``--refine N``, refined; their episodes fly in lockstep in one
vector env (:func:`swarm_env.evaluation.evaluate_batched`), so the planner plans them all in one call a slot.

Run: ``python studies/slot_planner.py --runs runs/oo_plan --seeds 0 1 2 [--eval-episodes 10] [--seed-base S]
[--refine 0] [--refine-lr 0.01] [--run DIR ...] [--out runs/slot_planner]``
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
from pathlib import Path

import numpy as np

from agents.planner import PlannedPolicy, SlotPlanner, SlotPlannerConfig
from swarm_env.controllers.demonstrator import EndfireDemonstrator
from swarm_env.evaluation import VALIDATION_SEED_BASE, evaluate, evaluate_causal
from swarm_env.flat import FlatSwarmEnv
from train.loop import evaluate_trained, load_run_config, load_trained
from train.main_job import recipe_config

FIELDS = ("secrecy_rate", "energy_j", "reward", "collisions", "out_of_area")
LEVER, CONTROL = "dagger:_slot_planner", "control"


def _row(policy: str, seed: object, results: list[dict[str, float]]) -> dict[str, object]:
    return {"policy": policy, "seed": seed, **{k: float(np.mean([r[k] for r in results])) for k in FIELDS}}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--runs", default="runs/offline_online_plan", help="a studies/offline_online.py --setting flat folder"
    )
    p.add_argument("--seeds", type=int, nargs="*", default=[0, 1, 2])
    p.add_argument("--candidates", type=int, default=32)
    p.add_argument("--refine", type=int, default=0, help="Adam steps of refinement on the lever's plan (0: none)")
    p.add_argument("--refine-lr", type=float, default=1e-2, help="their step size in action units")
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--seed-base", type=int, default=VALIDATION_SEED_BASE)
    p.add_argument("--no-controllers", action="store_true", help="skip the demonstrator and causal rows")
    p.add_argument(
        "--run", nargs="*", default=[], help="other planned runs (e.g. results/main/planned): as trained, and refined"
    )
    p.add_argument("--out", default="runs/slot_planner")
    args = p.parse_args()
    out, runs = Path(args.out), Path(args.runs)
    out.mkdir(parents=True, exist_ok=True)
    swarm = recipe_config(1).swarm_config()
    n, base = args.eval_episodes, args.seed_base
    per_episode: dict[tuple[str, object], list[dict[str, float]]] = {}
    if not args.no_controllers:
        env, demo = FlatSwarmEnv(swarm), EndfireDemonstrator(swarm)
        per_episode[("demonstrator", "")] = evaluate(env, lambda o: demo.act_on_states(o[None])[0], n, base)
        planned = PlannedPolicy(demo.act_on_states, SlotPlanner(swarm, SlotPlannerConfig(args.candidates)))
        per_episode[("demonstrator, planned", "")] = evaluate(env, planned, n, base)
        per_episode[("causal controller", "")] = evaluate_causal(swarm, n, base)
    for folder in map(Path, args.run):
        cfg = load_run_config(folder)
        per_episode[(str(folder), cfg.seed)] = evaluate_trained(folder, n, base, cfg)
        if args.refine:
            steps = {"plan_eval_refine_steps": args.refine, "plan_eval_refine_lr": args.refine_lr}
            refined = dataclasses.replace(cfg, agent={**cfg.agent, **steps})
            per_episode[(f"{folder}, {args.refine} refinement steps at {args.refine_lr:g}", cfg.seed)] = (
                evaluate_trained(folder, n, base, refined)
            )
    for s in args.seeds:
        plan = SlotPlannerConfig(args.candidates, seed=s)
        for name, folder, planner in (
            ("clone", runs / f"clone_flat_s{s}", None),
            ("clone, planned at deployment", runs / f"clone_flat_s{s}", plan),
            ("control: DAgger continued", runs / "flat" / f"{CONTROL}_s{s}", None),
            ("lever: DAgger with the planner in the loop", runs / "flat" / f"{LEVER}_s{s}", None),
        ):
            if not (folder / "checkpoint.pt").exists():
                print(f"skipped {name} seed {s}: {folder} has no checkpoint.pt")
                continue
            policy_env, policy = _flat_policy(folder, planner, swarm)
            per_episode[(name, s)] = evaluate(policy_env, policy, n, base)
        lever = runs / "flat" / f"{LEVER}_s{s}"
        if args.refine and (lever / "checkpoint.pt").exists():
            refined = dataclasses.replace(plan, refine_steps=args.refine, refine_lr=args.refine_lr)
            policy_env, policy = _flat_policy(lever, refined, swarm)
            per_episode[(f"lever, {args.refine} refinement steps", s)] = evaluate(policy_env, policy, n, base)
    rows = [_row(name, seed, results) for (name, seed), results in per_episode.items()]
    with (out / "rows.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["policy", "seed", *FIELDS])
        w.writeheader()
        w.writerows(rows)
    paired = []
    for s in args.seeds:
        a = per_episode.get(("lever: DAgger with the planner in the loop", s))
        b = per_episode.get(("control: DAgger continued", s))
        if a and b:
            for k in FIELDS:
                d = np.array([x[k] - y[k] for x, y in zip(a, b)])
                paired.append({"seed": s, "metric": k, "mean": d.mean(), "se": d.std(ddof=1) / np.sqrt(len(d))})
    with (out / "paired.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["seed", "metric", "mean", "se"])
        w.writeheader()
        w.writerows(paired)
    for r in rows:
        print(
            f"{r['policy']:48s} {str(r['seed']):2s} secrecy {r['secrecy_rate']:.3f} energy {r['energy_j']:.1f} "
            f"reward {r['reward']:.1f} collisions {r['collisions']:.2f} out-of-area {r['out_of_area']:.1f}"
        )
    for r in paired:
        if r["metric"] in ("reward", "secrecy_rate", "energy_j"):
            print(f"lever - control, seed {r['seed']}, {r['metric']}: {r['mean']:+.3f} ± {r['se']:.3f}")


def _flat_policy(run: Path, planner: SlotPlannerConfig | None, swarm):
    """The flat run's deterministic policy; with ``planner``, a fresh :class:`SlotPlanner` in front of it."""
    env, agent, _ = load_trained(run)
    if planner is not None:
        agent.cfg = dataclasses.replace(
            agent.cfg, plan_candidates=planner.candidates, plan_refine_steps=planner.refine_steps
        )
        agent.planner = SlotPlanner(swarm, planner)
        agent.eval_planner = agent.planner.evaluation_copy()
    return env, lambda o: agent.act(o, explore=False)


if __name__ == "__main__":
    main()
