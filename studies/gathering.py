"""The gathering teacher: the end-fire demonstrator that forms its line where every UAV reaches it in one slot, and
the main job's mission chain on it (``studies/gathering.py``).

``python -m studies.gathering --out runs/gathering --seed 0 [--eval-episodes 10] [--unseen-episodes 12]`` (from the
repository's root, as it imports ``studies/gap_to_causal.py``)

``studies/gap_to_causal.py`` found two thirds of the mission's leak (11.0 of its 38.8 reward an episode under the
causal controller) in the first five slots, while the swarm forms.  The end-fire demonstrator sends every UAV
straight to its place at the anchor, 20-57 m away after the paper's random start, and the swarm spends the two or
three slots that takes spread over the area.  Its zero at her observed position is exact even then once each UAV's
phase lands where it flies, but she moves about 5 m in the slot and a 40 m wide geometry's single zero does not hold
her.  ``EndfireDemonstrator(gather=True)`` forms the line round the centre nearest the anchor from which every UAV
reaches its place this slot, pointed from there at her, and flies it formed to the anchor; where no centre is in
reach (the swarm spread over more than a slot's flight) it gathers round the minimax one.

For each teacher, anchored (the main job's) and gathering, the main job's mission chain at ``--seed``
(:func:`train.main_job.clone_config`: the ctde clone, then through the slot planner, on refined flights (the
mission's base) and the mission's GDMTD3), the teacher given to every stage that imitates it.  The two chains train
at once, one process and one torch thread each; at seed 0 the anchored one is the main job's own.  Then the
teachers (their leak slot by slot) and every chain's clone (as flown), base and mission (deployed as the main job
deploys them, refined 100 steps at 3e-3) on ``--eval-episodes`` validation episodes (2_500_000_000 + i) and
``--unseen-episodes`` episodes from 4_000_000_000 (never used to choose anything).  Writes ``--csv`` (default
``OUT/gathering.csv``, atomically) and prints the table; ``--plot PNG`` draws the chains' training curves
(:func:`studies.searched_chain.plot`: the env's reward and the mission critic's, stage after stage).  ``--chains`` picks the chains (:data:`CHAINS`; ``gathering_reweighted``: the
gathering chain with the vertical vote's label weight cut to :data:`VERTICAL_REWEIGHTED`'s).  ``--label-errors`` then measures each chain's clone against its own teacher
(:func:`label_errors`: the mean absolute error per action channel, in the forming slots and after them, on the
states the clone flies).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import torch

from studies.gap_to_causal import fly_controller
from studies.searched_chain import plot, train_stage
from studies.unseen_seeds import UNSEEN_SEED_BASE
from swarm_env.controllers.demonstrator import EndfireDemonstrator
from swarm_env.evaluation import FORMING_SLOTS, VALIDATION_SEED_BASE
from swarm_env.vector import SwarmArrayVectorEnv
from train.evaluate import summarise
from train.finetune import MISSION_REFINE_STEPS
from train.logs import atomic_write_rows, atomic_write_text
from train.loop import evaluate_trained, evaluation_policy, load_run_config, load_trained
from train.main_job import (
    CLONE,
    MISSION,
    MISSION_BASE,
    MISSION_BASE_EPISODES,
    MISSION_EPISODES,
    PLANNED_CLONE,
    PLANNED_CLONE_EPISODES,
    RECIPE_EPISODES,
    clone_config,
    follow_up_config,
)

#: The teachers compared: their demonstrator options.
TEACHERS = {"anchored": {}, "gathering": {"gather": True}}
#: DAgger's label weights that put the vertical vote's standardised error back on the anchored clone's scale: the
#: gathering teacher's first episode, from which DAgger fixes its label spreads, spreads its vertical votes by under
#: 0.01, so that channel's spread is DAgger's floor of 0.01 (0.065 and 0.061 for the anchored teacher at seeds 0 and 1), and every
#: later vertical vote weighs (0.065 / 0.01)^2 = 42 times what it weighs for the anchored clone.
VERTICAL_REWEIGHTED = (1.0, 1.0, (0.01 / 0.065) ** 2, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
#: The chains: (teacher, DAgger agent options of the clone, which its DAgger stages keep).
CHAINS = {
    "anchored": ("anchored", {}),
    "gathering": ("gathering", {}),
    "gathering_reweighted": ("gathering", {"label_weights": list(VERTICAL_REWEIGHTED)}),
}
#: The chain's stages: (name, folder, episodes); each after the one before it.
STAGES = (
    (CLONE, "clone_ctde", RECIPE_EPISODES),
    (PLANNED_CLONE, "clone_ctde_planned", PLANNED_CLONE_EPISODES),
    (MISSION_BASE, "clone_ctde_refined", MISSION_BASE_EPISODES),
    (MISSION, "mission", MISSION_EPISODES),
)
#: The stages evaluated (the planned clone is a step on the way, deployed with candidates only).
EVALUATED = (CLONE, MISSION_BASE, MISSION)
FIELDS = ("reward", "secrecy_rate", "energy_j", "collisions", "out_of_area")


def train_chain(out: Path, chain: str, seed: int) -> dict[str, float]:
    """Train the chain named ``chain`` (:data:`CHAINS`) into ``out/chain`` (each finished stage reused), one torch
    thread; returns each stage's training wall time, s."""
    torch.set_num_threads(1)
    walls, base_dir = {}, None
    teacher, agent = CHAINS[chain]
    for name, folder, episodes in STAGES:
        run_dir = out / chain / folder
        if base_dir is None:
            cfg = clone_config(episodes, seed)
            cfg = dataclasses.replace(cfg, demonstrator=dict(TEACHERS[teacher]), agent={**cfg.agent, **agent})
        else:
            cfg = follow_up_config(name, str(base_dir.resolve()), episodes, seed, None, MISSION_REFINE_STEPS)
        walls[name] = train_stage(f"{chain}: {name}", cfg, run_dir)
        base_dir = run_dir
    return walls


def evaluate_chain(out: Path, chain: str, seeds: dict[str, tuple[int, int]]) -> list[dict]:
    """Rows of ``chain``'s evaluated stages, deployed as trained, on each ``seeds`` name's ``(episodes, seed
    base)``."""
    torch.set_num_threads(1)
    rows = []
    for name, folder, _ in STAGES:
        if name not in EVALUATED:
            continue
        for split, (episodes, base) in seeds.items():
            s = summarise(evaluate_trained(out / chain / folder, episodes, base))
            rows.append({"chain": chain, "policy": name, "episodes": split, **_means(s)})
    return rows


def _means(summary: dict) -> dict:
    return {k: round(summary[k]["mean"], 4) for k in FIELDS} | {"reward_std": round(summary["reward"]["std"], 2)}


def teacher_rows(seeds: dict[str, tuple[int, int]]) -> list[dict]:
    """Each teacher flown (one episode at a time, per slot), with its leak ``rate_bs - secrecy`` in the forming
    slots (:data:`swarm_env.evaluation.FORMING_SLOTS`) and after them, summed over the episode."""
    rows = []
    for teacher, options in TEACHERS.items():
        swarm = clone_config().evaluation_swarm_config()
        for split, (episodes, base) in seeds.items():
            slots, _ = fly_controller(swarm, lambda: EndfireDemonstrator(swarm, **options), episodes, base)
            leak = slots["rate_bs"] - slots["secrecy_rate"]
            reward = slots["team_reward"].sum(axis=0)
            rows.append(
                {
                    "chain": teacher,
                    "policy": "the teacher",
                    "episodes": split,
                    "reward": round(float(reward.mean()), 4),
                    "secrecy_rate": round(float(slots["secrecy_rate"].mean()), 4),
                    "energy_j": round(float(slots["energy_j"].mean()), 4),
                    "collisions": round(float(slots["collisions"].sum(axis=0).mean()), 4),
                    "out_of_area": round(float(slots["out_of_area"].sum(axis=0).mean()), 4),
                    "reward_std": round(float(reward.std()), 2),
                    "leak_forming": round(float(leak[:FORMING_SLOTS].sum(axis=0).mean()), 3),
                    "leak_after": round(float(leak[FORMING_SLOTS:].sum(axis=0).mean()), 3),
                }
            )
    return rows


#: The formation mode's channels of one UAV's action, as :func:`label_errors` names them.
CHANNELS = (
    "vote x",
    "vote y",
    "vote z",
    "coarse x",
    "coarse y",
    "coarse z",
    "fine x",
    "fine y",
    "fine z",
    "phase",
    "weight",
)


def label_errors(run_dir: Path, episodes: int, seed_base: int, slots: int = 40) -> dict[str, np.ndarray]:
    """The ctde DAgger run in ``run_dir`` flown (deployed) on ``episodes`` episodes seeded ``seed_base + i`` for
    ``slots`` slots, against its own teacher's label of every state it visits (from each UAV's own observation, as
    DAgger labels): ``{'forming': (A,), 'formed': (A,)}``, the mean absolute error per action channel in the first
    :data:`swarm_env.evaluation.FORMING_SLOTS` slots and after them (action units)."""
    torch.set_num_threads(1)
    cfg = load_run_config(run_dir)
    _env, agent, _ = load_trained(run_dir, cfg)
    getattr(agent, "seed_evaluation", lambda: None)()
    policy, teacher, swarm = evaluation_policy(agent, cfg), cfg.make_demonstrator(), cfg.evaluation_swarm_config()
    vector = SwarmArrayVectorEnv(swarm, episodes)
    obs, _ = vector.reset(seed=[seed_base + i for i in range(episodes)])
    errors: dict[str, list] = {"forming": [], "formed": []}
    for slot in range(slots):
        action = np.asarray(policy(obs)).reshape(episodes, swarm.num_uavs, -1)
        label = teacher.act_on_observations(np.asarray(obs.obs).reshape(episodes, swarm.num_uavs, -1))
        errors["forming" if slot < FORMING_SLOTS else "formed"].append(
            np.abs(action - label).reshape(-1, label.shape[-1])
        )
        obs, *_ = vector.step(action)
    return {k: np.concatenate(v).mean(axis=0) for k, v in errors.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("runs/gathering"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-episodes", type=int, default=10, help="validation episodes (2_500_000_000 + i)")
    p.add_argument("--unseen-episodes", type=int, default=12, help="episodes from 4_000_000_000 (0: none)")
    p.add_argument("--chains", nargs="+", default=["anchored", "gathering"], choices=list(CHAINS))
    p.add_argument("--csv", type=Path, help="the table's file (default OUT/gathering.csv)")
    p.add_argument("--plot", metavar="PNG", help="only draw the trained chains' training curves into PNG")
    p.add_argument("--label-errors", action="store_true", help="only measure the trained clones against their teachers")
    args = p.parse_args()
    if args.plot:
        plot([str(args.out / chain) for chain in args.chains], args.plot, tuple(folder for _, folder, _ in STAGES))
        return
    if args.label_errors:
        rows = []
        for chain in args.chains:
            for split, errors in label_errors(args.out / chain / STAGES[0][1], 6, VALIDATION_SEED_BASE).items():
                rows.append(
                    {"seed": args.seed, "chain": chain, "slots": split}
                    | {c: round(float(e), 5) for c, e in zip(CHANNELS, errors)}
                )
        atomic_write_rows(args.out / "label_errors.csv", rows)
        print((args.out / "label_errors.csv").read_text())
        return
    seeds = {"validation": (args.eval_episodes, VALIDATION_SEED_BASE)}
    if args.unseen_episodes > 0:
        seeds["unseen"] = (args.unseen_episodes, UNSEEN_SEED_BASE)
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        n = len(args.chains)
        walls = dict(zip(args.chains, pool.map(train_chain, [args.out] * n, args.chains, [args.seed] * n)))
        chains = list(pool.map(evaluate_chain, [args.out] * n, args.chains, [seeds] * n))
    rows = teacher_rows(seeds) + [
        row | {"train_s": round(walls[row["chain"]][row["policy"]])} for c in chains for row in c
    ]
    rows = [r | {"seed": args.seed} for r in rows]
    columns = ["seed", "chain", "policy", "episodes", *FIELDS, "reward_std", "leak_forming", "leak_after", "train_s"]
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=columns, restval="")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(args.csv or args.out / "gathering.csv", text.getvalue())
    print(text.getvalue())


__all__ = ["CHAINS", "CHANNELS", "STAGES", "TEACHERS", "evaluate_chain", "label_errors", "teacher_rows", "train_chain"]

if __name__ == "__main__":
    main()
