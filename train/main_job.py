"""The main job (``make run`` / ``swarmcb run``): learners against the deployments and the ceilings.

Trains, on the default :class:`SwarmConfig` (K = 8):

- **GDMTD3 (paper)**: the paper's networks, hyper-parameters, state and actions (:func:`main_job_config`);
- **the recipe** (:func:`recipe_config`): the project's best-measured way to train on the same scenario
  (see the README's Results): DAgger on the end-fire demonstrator
  (:class:`swarm_env.controllers.demonstrator.EndfireDemonstrator`) in the formation action mode, with the
  phase-structure observation;

then, from the recipe's clones, the recipe continued through :class:`agents.planner.SlotPlanner` (``PLANNED``:
every slot the swarm flies the best translation of the network's action on the slot's reward model), the ctde
clone continued through it alike (``PLANNED_CLONE``), that continued on the flights of the planner refining every
plan on the model (``MISSION_BASE``, :func:`train.finetune.refined_base_config`) and, from that, the mission's
GDMTD3 fine-tune through the planner (:func:`train.finetune.mission_config`); evaluates on the same seeded episodes the
learned policies, every deployment (the paper's random,
LAA, PAA, CAA, the null-steering ones of :mod:`swarm_env.controllers.strong` and the recipe's
demonstrator), the causal controller
(:mod:`swarm_env.controllers.causal`: the ceiling without an oracle, every row's "of causal ceiling") and,
on the first ``optimizer_episodes`` of them, the per-step optimiser (the oracle ceiling).  Writes into
``out``: ``results.md`` and ``results.csv`` (the table), ``results.json``, ``curves.png`` (training curves)
and ``comparison.png``.  A second call resumes the finished runs instead of training again; both runs keep
their replay buffer in the checkpoint (40,000 transitions, a few MB), so an interrupted job resumed
gives the numbers of an uninterrupted one.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import multiprocessing
import os
import shutil
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import astuple, replace
from pathlib import Path
from typing import Any

import torch

from swarm_env.evaluation import evaluate_causal
from train.config import TrainConfig
from train.evaluate import (
    POLICY_LABELS,
    evaluate_baselines,
    evaluate_controller,
    evaluate_optimizer,
    format_table,
    summarise,
)
from train.finetune import (
    MISSION_REFINE_LR,
    MISSION_REFINE_STEPS,
    lever_config,
    mission_config,
    refined_base_config,
)
from train.logs import atomic_write_text, provenance, read_json, write_json
from train.loop import evaluate_trained
from train.plots import figure, plot_comparison, read_progress, smooth, train_wall_time
from train.runner import RunResult, RunSpec, check_trained, is_finished, run_one

MAIN_JOB_EPISODES = 100
"""Training episodes of the paper's GDMTD3 in the main job (90 of them learning, after 1,000 warm-up steps): what
fits ``make run``'s 20 minutes on the 2-core machine beside the recipe; its secrecy rate does not move with
more (400 episodes: 0.921 bps/Hz; 1500: within the episode noise, README "Results")."""
RECIPE_EPISODES = 200
"""Training episodes of the recipe in the main job (100 updates each, ~3 min)."""
MISSION_EPISODES = 40
"""Fine-tuning episodes of the mission's row (GDMTD3, centralised critic, formation mode) from its DAgger base."""
PLANNED_CLONE_EPISODES = 200
"""Episodes of the ctde clone continued through the slot planner (``dagger: slot planner``)."""
MISSION_BASE_EPISODES = 40
"""Episodes of that continued on refined flights (:func:`train.finetune.refined_base_config`): the mission's base.
On validation episodes, deployed refined, this chain (200 then 40) paid 772.8 ± 1.3 reward per episode over three
seeds against 764.7 ± 8.7 for 400 planned episodes alone, and the mission's GDMTD3 on it 773.8 ± 2.7 against 768.2
± 7.3 on the 400 (docs "results", expert iteration), at about the same training time."""
PAPER, RECIPE = "GDMTD3 (paper)", "DAgger, formation mode"
CLONE, MISSION = "DAgger clone, ctde", "GDMTD3, centralised critic, formation mode"
PLANNED_CLONE = "DAgger clone through the slot planner, ctde"
MISSION_BASE = "DAgger clone on refined flights, ctde (the mission's base)"
PLANNED = "DAgger through the slot planner, formation mode"
PLANNED_EPISODES = 200
"""Episodes of the recipe continued with :class:`agents.planner.SlotPlanner` choosing the swarm's translation on
the slot's reward model (the lever ``dagger: slot planner`` of :data:`train.finetune.LEVERS`); docs "results".
200, not the lever's measured 400, so that ``make run`` fits its 20 minutes on an AVX2 CPU (docs "reproducibility")."""
MISSION_BASE_LOCKSTEP = 20
"""Training episodes the mission's base flies at once (:func:`train.finetune.refined_base_config`'s ``lockstep``;
the lever's 10 made the longest chain 1021 s on an AVX2 CPU, its refinement most of the base's 325 s)."""
CAUSAL, ORACLE = "causal controller (ceiling)", "optimiser (oracle)"
DEMONSTRATOR = "end-fire {pattern} line (the recipe's demonstrator)"


def main_job_config(episodes: int = MAIN_JOB_EPISODES, seed: int = 0, torch_threads: int | None = None) -> TrainConfig:
    """The paper's GDMTD3.  ``torch_threads``: None keeps :class:`TrainConfig`'s default (a machine
    setting, not part of the run)."""
    threads = {} if torch_threads is None else {"torch_threads": torch_threads}
    return TrainConfig(
        algo="gdmtd3",
        episodes=episodes,
        seed=seed,
        eval_every=50,
        eval_episodes=5,
        checkpoint_every=25,
        save_buffer=True,
        agent={"learning_starts": 1000},
        **threads,
    )


def recipe_config(episodes: int = RECIPE_EPISODES, seed: int = 0, torch_threads: int | None = None) -> TrainConfig:
    """The recipe: DAgger (:class:`agents.dagger.DAgger`, a 3 x 256 MLP, one update of 256 rows per env step)
    imitating the end-fire demonstrator in the formation action mode on the phase-structure observation;
    the demonstrator flies episode i with probability 0.5^i."""
    threads = {} if torch_threads is None else {"torch_threads": torch_threads}
    return TrainConfig(
        algo="dagger",
        episodes=episodes,
        seed=seed,
        eval_every=50,
        eval_episodes=5,
        checkpoint_every=25,
        save_buffer=True,
        env={"observation": "phase", "action_mode": "formation"},
        agent={
            "hidden": [256, 256, 256],
            "batch_size": 256,
            "updates_per_step": 1.0,
            "lr_decay_updates": 100 * RECIPE_EPISODES,
        },
        **threads,
    )


#: The E-null teacher of the factored formation mode (``enull_recipe_config(factored=True)``): constant pair
#: spacings ``(D_min + 0.2 m) 2^i`` (compact: the zeros move less with her), factor i on eavesdropper ``i mod E``
#: (``assignment="fixed"``), the anchor under the ceiling.  Chosen on 5 validation episodes (``studies/multi_eve.py``,
#: docs "experiments"): 8.258 / 6.755 bps/Hz at E = 2 / 3, against the per-UAV snap's constant teacher's 7.001 /
#: 3.838 (3 episodes) and the hovering E-null controller's 8.452 / 7.130.  Assigning from the strongest channel
#: flies 8.510 / 7.345, but its formation jumps where two channels cross, and a clone averaging the two collides
#: there (7.1 collisions per episode at E = 2, 10 validation episodes).
FACTORED_TEACHER = {"spacing": "constant", "spacing_margin": 0.2, "assignment": "fixed", "altitude": "ceiling"}


def enull_recipe_config(
    eavesdroppers: int,
    episodes: int,
    spacing: str = "constant",
    seed: int = 0,
    counts: tuple[int, ...] = (),
    factored: bool = False,
) -> TrainConfig:
    """The recipe on the E-null teacher (``teacher="multinull"``, its pair ``spacing`` rule) for ``eavesdroppers``
    eavesdroppers, with a phase channel for each where there are several (``formation_phases="every"``):
    ``studies/multi_eve.py``'s learned swarms.  ``counts``: how many of them each episode has
    (``SwarmConfig.eavesdropper_counts``; ``studies/mixed_eve.py``'s one policy for several E).  ``factored``:
    the product-array phase channels instead (``formation_phases="factored"``, at every E), the teacher
    :data:`FACTORED_TEACHER` (``spacing`` ignored) and the collision shield (:data:`SHIELD_CLEARANCE_M`: its clone's
    UAVs meet only while the formation forms, 0.5 collisions per episode at E = 3 without it, none behind it)."""
    base = recipe_config(episodes, seed)
    env = {**base.env, "num_eavesdroppers": eavesdroppers}
    if factored:
        env["formation_phases"] = "factored"
    elif eavesdroppers > 1:
        env["formation_phases"] = "every"
    if counts:
        env["eavesdropper_counts"] = list(counts)
    if factored:
        return replace(
            base,
            teacher="multinull",
            eval_every=0,
            env=env,
            demonstrator=dict(FACTORED_TEACHER),
            shield=SHIELD_CLEARANCE_M,
        )
    return replace(base, teacher="multinull", eval_every=0, env=env, demonstrator={"spacing": spacing})


#: bps/Hz per m of the error-aware teacher's placement (``MultiNullController.travel_cost``), chosen on 20
#: validation episodes at 1 cm: 0 / 0.002 / 0.005 / 0.01 / 0.02 fly +0.053 / +0.082 / +0.083 / +0.066 / +0.029 bps/Hz
#: over the error-aware controller (standard errors 0.012-0.025).  At 0 the best corner flips 38 m as she walks, and
#: DAgger's loss stays near 1 with out-of-area events every episode, where the same teacher placed blind fits to 0.05.
ERROR_AWARE_TRAVEL_COST = 0.005
#: The SwarmConfig fields of the errors an error-aware teacher plans for.
ERROR_FIELDS = ("position_error_std_m", "phase_error_std_rad")


def error_aware_recipe_config(
    episodes: int,
    errors: dict[str, float],
    seed: int = 0,
    spacing_margin: float = 0.2,
    travel_cost: float = ERROR_AWARE_TRAVEL_COST,
) -> TrainConfig:
    """The factored E-null recipe at E = 1 (:func:`enull_recipe_config`, behind the collision shield) in a world with
    ``errors`` (``position_error_std_m`` m per axis, ``phase_error_std_rad`` rad), its teacher error-aware: the
    formation placed by the expected secrecy those errors leave, ``travel_cost`` bps/Hz per m from the swarm, with
    constant pair spacings ``(D_min + spacing_margin) 2^i`` m (``studies/imperfect_learner.py``)."""
    unknown = sorted(set(errors) - set(ERROR_FIELDS))
    if unknown or not any(v > 0 for v in errors.values()):
        raise ValueError(f"errors must set some of {ERROR_FIELDS} above 0, got {errors!r}")
    base = enull_recipe_config(1, episodes, seed=seed, factored=True)
    demonstrator = {"error_aware": True, "spacing_margin": spacing_margin, "travel_cost": travel_cost}
    return replace(base, env={**base.env, **errors}, demonstrator={**base.demonstrator, **demonstrator})


def clone_config(episodes: int = RECIPE_EPISODES, seed: int = 0, torch_threads: int | None = None) -> TrainConfig:
    """The recipe in the ctde setting (one network shared by the UAVs with a one-hot id, each UAV's own
    observation): the frozen base of the mission's row (:func:`train.finetune.mission_config`)."""
    return dataclasses.replace(recipe_config(episodes, seed, torch_threads), setting="ctde")


def clone_at_size(
    num_uavs: int, episodes: int, seed: int = 0, demonstrator: dict[str, Any] | None = None
) -> TrainConfig:
    """:func:`clone_config` at ``num_uavs`` UAVs for a study: its learning rate decays over its own ``episodes``, no
    periodic evaluation, the teacher built with ``demonstrator`` (EndfireDemonstrator keyword arguments)."""
    base = clone_config(episodes, seed)
    agent = {**base.agent, "lr_decay_updates": 100 * episodes}
    return dataclasses.replace(base.at_size(num_uavs), eval_every=0, demonstrator=dict(demonstrator or {}), agent=agent)


#: m of clearance of the recipe's collision shield beyond 8 UAVs (:class:`swarm_env.controllers.shield.CollisionShield`).
SHIELD_CLEARANCE_M = 0.05
#: DAgger updates per env step of the recipe beyond 8 UAVs: a step holds K rows, so at 1 each row is fitted K/8 times
#: less often than at K = 8 (at K = 16, 200 episodes: 9.830 bps/Hz at 3 against 9.388 at 1, 10 validation episodes).
LARGE_SWARM_UPDATES_PER_STEP = 3.0
#: Slots per training episode of the recipe beyond 16 UAVs, its episodes as many more (the same slots): a swarm flies
#: in from a random start once per episode, and at K = 32 the clone's offsets are metres off in those forming states
#: (200 episodes of 100 slots: 11.018 and 11.118 bps/Hz on 10 validation episodes, seeds 0 and 1; 800 of 25: 11.357,
#: seed 0).  Evaluations still fly the scenario's episodes (``TrainConfig.eval_episode_length``).
LARGE_SWARM_TRAIN_SLOTS = 25


def recipe_at_size(cfg: TrainConfig, num_uavs: int) -> TrainConfig:
    """The recipe or its ctde clone (:func:`recipe_config`, :func:`clone_config`) at ``num_uavs`` UAVs, with what a
    swarm of more than 8 needs (docs/performance.md, "Learned swarms at K = 16 and 32"; ``studies/forming.py``):

    - a closer line: the teacher's ``spacing_margin`` 0.5 m up to 16 UAVs and 0.2 m beyond (the teacher alone at
      K = 16: 10.533 bps/Hz at 0.5 m, 10.126 at the default 1 m; at K = 32 the 1 m line no longer fits the area);
    - the collision shield (:data:`SHIELD_CLEARANCE_M`): the clone's UAVs meet while the line forms, where its
      offsets are metres off, and nowhere else;
    - :data:`LARGE_SWARM_UPDATES_PER_STEP` updates per env step, the learning rate decaying over all of them;
    - beyond 16 UAVs, training episodes of :data:`LARGE_SWARM_TRAIN_SLOTS` slots, as many more of them as give the
      same slots (``checkpoint_every`` and ``eval_every`` scaled alike), evaluated on the scenario's episodes.

    At 8 UAVs or fewer it is ``cfg.at_size(num_uavs)``, the recipe as it is."""
    cfg = cfg.at_size(num_uavs)
    if num_uavs <= 8:
        return cfg
    ups = LARGE_SWARM_UPDATES_PER_STEP
    agent = {**cfg.agent, "updates_per_step": ups, "lr_decay_updates": int(cfg.agent["lr_decay_updates"] * ups)}
    teacher = {**cfg.demonstrator, "spacing_margin": 0.5 if num_uavs <= 16 else 0.2}
    cfg = dataclasses.replace(cfg, demonstrator=teacher, shield=SHIELD_CLEARANCE_M, agent=agent)
    if num_uavs <= 16:
        return cfg
    length = cfg.swarm_config().episode_length
    more = max(1, length // LARGE_SWARM_TRAIN_SLOTS)
    return dataclasses.replace(
        cfg,
        episodes=cfg.episodes * more,
        eval_every=cfg.eval_every * more,
        checkpoint_every=cfg.checkpoint_every * more,
        env={**cfg.env, "episode_length": min(LARGE_SWARM_TRAIN_SLOTS, length)},
        eval_episode_length=length,
    )


def _slots(cfg: TrainConfig, scenario) -> str:
    """`` (episodes of 25 slots)`` where a run trains on episodes shorter or longer than the scenario's, else ``''``."""
    length = cfg.swarm_config().episode_length
    return "" if length == scenario.episode_length else f" (episodes of {length} slots)"


def follow_up_config(
    name: str,
    base_dir: str,
    episodes: int,
    seed: int,
    torch_threads: int | None,
    refine_steps: int,
    refine_lr: float = MISSION_REFINE_LR,
) -> TrainConfig:
    """The follow-up ``name`` of the trained run in ``base_dir``: the mission (``MISSION``, the row's name) is
    :func:`train.finetune.mission_config` (deployed with ``refine_steps`` of refinement at step ``refine_lr``), its
    base (``MISSION_BASE``) :func:`train.finetune.refined_base_config` (its flights and its deployment refined
    alike), the others the base continued through the slot planner."""
    if name == MISSION:
        cfg = mission_config(base_dir, episodes, seed, refine_steps, refine_lr)
    elif name == MISSION_BASE:
        cfg = refined_base_config(base_dir, episodes, seed, refine_steps, refine_lr, lockstep=MISSION_BASE_LOCKSTEP)
    else:
        cfg = lever_config("dagger: slot planner", base_dir, episodes, seed)
    # The job evaluates every follow-up itself on its 20 episodes: the run's own 5 would only repeat it (for the
    # mission, 5 episodes refined are 50 s on the longest chain).
    cfg = dataclasses.replace(cfg, eval_episodes=0)
    return cfg if torch_threads is None else dataclasses.replace(cfg, torch_threads=torch_threads)


def _train_chain(chain: list[tuple], progress: bool = False, niceness: int = 0) -> list:
    """Train the runs ``chain`` one after the other in this process, one torch thread each, skipping a finished
    one.  Each is ``(name, run_dir, config, follow_up)``: a ready ``config`` dict, or None and the arguments of
    :func:`follow_up_config` after ``name``, whose configuration is built once its base (the run before it) has
    trained.  Stops at the first that fails (the next starts from it).  ``niceness`` > 0 lowers this process's
    scheduling priority first (a worker's; the runs' numbers do not depend on it).  Returns their results."""
    if niceness:
        os.nice(niceness)
    results = []
    for name, run_dir, config, follow_up in chain:
        try:
            config = config if config is not None else follow_up_config(name, *follow_up).to_dict()
        except ValueError as exc:  # a ConfigError: reported like a failed run
            results.append(RunResult(name, run_dir, "failed", 0.0, f"{type(exc).__name__}: {exc}"))
            break
        spec = RunSpec(name, config, run_dir)
        results.append(RunResult(name, run_dir, "done", 0.0) if is_finished(spec) else run_one(*astuple(spec), 1))
        if progress:
            print(f"{name} {results[-1].status} ({results[-1].wall_time_s:.1f} s)", file=sys.stderr, flush=True)
        if results[-1].status == "failed":
            break
    return results


def run_main_job(
    out: Path,
    episodes: int | None = None,
    seed: int = 0,
    eval_episodes: int = 20,
    progress: bool = True,
    optimizer_episodes: int = 2,
    optimizer_args: dict | None = None,
    torch_threads: int | None = None,
    recipe_episodes: int | None = None,
    weight_iterations: int = 200,
    jobs: int = 2,
    mission_episodes: int | None = None,
    num_uavs: int | None = None,
    planner_episodes: int | None = None,
    planned_clone_episodes: int | None = None,
    mission_base_episodes: int | None = None,
    mission_refine_steps: int | None = None,
    mission_refine_lr: float | None = None,
) -> Path:
    """Train (or resume) both learners, evaluate, write the files listed in the module docstring; returns ``out``.

    episodes / recipe_episodes / mission_episodes: training episodes of the paper's GDMTD3 / the recipe and the
    mission's ctde clone / the mission's fine-tune from that clone (defaults :data:`MAIN_JOB_EPISODES`,
    :data:`RECIPE_EPISODES`, :data:`MISSION_EPISODES`); planner_episodes / planned_clone_episodes: the recipe / the
    ctde clone continued through the slot planner (defaults :data:`PLANNED_EPISODES`,
    :data:`PLANNED_CLONE_EPISODES`); mission_base_episodes: that continued on refined flights (default
    :data:`MISSION_BASE_EPISODES`).  mission_refine_steps: the refinement of those flights and the one the mission
    and its base deploy with (default :data:`train.finetune.MISSION_REFINE_STEPS`), deployed at step
    mission_refine_lr (default :data:`train.finetune.MISSION_REFINE_LR`).  optimizer_episodes: evaluation episodes of the
    per-step optimiser (about 10 s each at K = 8).  weight_iterations: the strong deployments' per-slot
    weight optimisation steps.  jobs: with 2 (the default) two chains of runs train at once (the clone, it
    planned, the mission's base and the mission; the paper's GDMTD3, the recipe and the planner row), one process and one torch
    thread each, while this process evaluates what has finished (the numbers of a run do not depend on it); 1
    trains them one after the other here.
    num_uavs: the swarm's size K for every policy (default the scenario's 8); the recipe's end-fire demonstrator
    takes the Thue-Morse pattern where K is a power of 2, binomial weights otherwise, and beyond 8 UAVs the recipe
    takes what larger swarms need (:func:`recipe_at_size`: its demonstrator row is that teacher).
    """
    if not 0 <= optimizer_episodes <= eval_episodes:
        raise ValueError(f"optimizer_episodes must be in [0, eval_episodes={eval_episodes}], got {optimizer_episodes}")
    start = time.perf_counter()
    recipe_episodes = recipe_episodes or RECIPE_EPISODES
    if num_uavs is not None and (isinstance(num_uavs, bool) or not isinstance(num_uavs, int) or num_uavs < 2):
        raise ValueError(f"num_uavs must be an integer >= 2 (an array), got {num_uavs!r}")

    def at_size(cfg: TrainConfig) -> TrainConfig:
        return cfg if num_uavs is None else cfg.at_size(num_uavs)

    def recipe_sized(cfg: TrainConfig) -> TrainConfig:
        return cfg if num_uavs is None else recipe_at_size(cfg, num_uavs)

    runs = {
        PAPER: (at_size(main_job_config(episodes or MAIN_JOB_EPISODES, seed, torch_threads)), out / "gdmtd3"),
        RECIPE: (recipe_sized(recipe_config(recipe_episodes, seed, torch_threads)), out / "recipe"),
        CLONE: (recipe_sized(clone_config(recipe_episodes, seed, torch_threads)), out / "clone_ctde"),
    }
    # jobs=2: two chains of runs, each in one worker process with one torch thread, a run after its base; the runs
    # share nothing but the cores, and each gives the numbers it gives alone (seeded; tests/test_main_job.py
    # checks resume against straight).  The mission's chain is the longest: the clone, it planned, its base and the
    # mission.
    chains = [[CLONE, PLANNED_CLONE, MISSION_BASE, MISSION], [PAPER, RECIPE, PLANNED]]
    print(
        "training "
        + ", ".join(f"{name} for {cfg.episodes} episodes into {run_dir}" for name, (cfg, run_dir) in runs.items())
        + f"; {PLANNED} from the recipe, {PLANNED_CLONE} from the clone, {MISSION_BASE} from that and {MISSION} "
        + "from that; "
        + (f"{jobs} processes, " + " and ".join(" then ".join(chain) for chain in chains) if jobs > 1 else "in turn")
    )
    # name -> (base's name, folder, episodes)
    follow_ups = {
        PLANNED: (RECIPE, "planned", planner_episodes or PLANNED_EPISODES),
        PLANNED_CLONE: (CLONE, "clone_ctde_planned", planned_clone_episodes or PLANNED_CLONE_EPISODES),
        MISSION_BASE: (PLANNED_CLONE, "clone_ctde_refined", mission_base_episodes or MISSION_BASE_EPISODES),
        MISSION: (MISSION_BASE, "mission", mission_episodes or MISSION_EPISODES),
    }
    refine_steps = MISSION_REFINE_STEPS if mission_refine_steps is None else mission_refine_steps
    refine_lr = MISSION_REFINE_LR if mission_refine_lr is None else mission_refine_lr
    items: dict[str, tuple] = {}
    retrained: set[str] = set()
    for name, (base_name, folder, follow_episodes) in follow_ups.items():
        base_dir = runs[base_name][1] if base_name in runs else out / follow_ups[base_name][1]
        base_episodes = runs[base_name][0].episodes if base_name in runs else follow_ups[base_name][2]
        # A follow-up is stale when its base has trained further since (a longer --recipe-episodes) or was itself
        # trained again, or when it is asked for another number of episodes (its replay buffer is sized by them,
        # so it cannot be continued): it is derived data, trained again from the base as it is now.
        base = {"clone": str(base_dir.resolve()), "clone_episodes": base_episodes, "episodes": follow_episodes}
        if name in (MISSION, MISSION_BASE):  # deployment options, but part of the run's config: another run
            base["deploy_refine_steps"] = refine_steps
            base["deploy_refine_lr"] = refine_lr
        marker = out / folder / "base.json"
        stale = not marker.exists() or read_json(marker) != base or base_name in retrained
        if (out / folder).exists() and stale:
            shutil.rmtree(out / folder)
            retrained.add(name)
        (out / folder).mkdir(parents=True, exist_ok=True)
        write_json(marker, base)
        items[name] = (
            name,
            str((out / folder).resolve()),
            None,
            (str(base_dir.resolve()), follow_episodes, seed, torch_threads, refine_steps, refine_lr),
        )
    for name in (CLONE, PAPER, RECIPE):
        items[name] = (name, str(runs[name][1]), runs[name][0].to_dict(), None)
    # With two jobs each chain trains in a worker while this process evaluates everything else (the same numbers
    # as one after the other: the runs are seeded and share nothing but the cores).  A follow-up's configuration
    # is built once its base has trained (a residual's base must exist).
    pool = ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) if jobs > 1 else None
    # The mission's chain is the longest, so the other runs at a lower priority: it trains in the second core's
    # spare time beside this process's evaluations, and the mission's chain keeps a core.
    pending = (
        [pool.submit(_train_chain, [items[n] for n in chain], progress, 10 * i) for i, chain in enumerate(chains)]
        if pool
        else []
    )
    if pool is None:
        for chain in chains:
            for result in _train_chain([items[n] for n in chain], progress):
                check_trained(result)

    swarm = runs[PAPER][0].swarm_config()
    summaries: dict[str, dict] = {}
    per_episode: dict[str, list[dict]] = {}

    def evaluate_run(name: str) -> None:
        cfg, run_dir = runs[name]
        torch.set_num_threads(cfg.torch_threads if pool is None else 1)
        per_episode[name] = evaluate_trained(run_dir, eval_episodes)
        summaries[name] = summarise(per_episode[name])

    torch.set_num_threads(1)  # one swarm per call: one thread is fastest
    baselines = evaluate_baselines(swarm, eval_episodes, seed=seed, weight_iterations=weight_iterations)
    summaries.update({POLICY_LABELS[name]: s for name, s in baselines.items()})
    demonstrator = runs[CLONE][0].make_demonstrator()
    summaries[DEMONSTRATOR.format(pattern=demonstrator.pattern.replace("_", "-"))] = summarise(
        evaluate_controller(swarm, demonstrator, eval_episodes, action_mode="formation")
    )
    causal = evaluate_causal(swarm, eval_episodes)
    summaries[CAUSAL] = summarise(causal)
    if optimizer_episodes:  # before the runs' evaluations: it needs none of them, and they wait on the chains
        oracle_summary = summarise(evaluate_optimizer(swarm, optimizer_episodes, **(optimizer_args or {})))
    # Each chain's runs are evaluated as soon as it is done, while the other may still train.
    chain_of = dict(zip(pending, chains))
    order = ((chain_of[job], job) for job in as_completed(pending)) if pending else ((c, None) for c in chains)
    for chain, job in order:
        for result in job.result() if job is not None else []:
            check_trained(result)
        for name in chain:
            if name in follow_ups:
                runs[name] = (follow_up_config(name, *items[name][3]), Path(items[name][1]))
            evaluate_run(name)
    if pool is not None:
        pool.shutdown()
    torch.set_num_threads(1)
    learned = (PAPER, RECIPE, CLONE, PLANNED_CLONE, MISSION_BASE, MISSION, PLANNED)
    summaries = {name: summaries[name] for name in learned} | {
        name: v for name, v in summaries.items() if name not in runs
    }
    train_times = {name: train_wall_time(run_dir) for name, (_, run_dir) in runs.items()}
    ceiling = summaries[CAUSAL]["secrecy_rate"]["mean"]
    ceilings = {name: ceiling for name in summaries}
    fractions = ""
    if optimizer_episodes:
        # Evaluation episode i has seed EVAL_SEED_BASE + i for every policy, so the optimiser's episodes are
        # the first ones of everybody's evaluation.
        summaries[ORACLE] = oracle_summary
        ceilings[ORACLE] = summarise(causal[:optimizer_episodes])["secrecy_rate"]["mean"]
        oracle = summaries[ORACLE]["secrecy_rate"]["mean"]
        subset = {
            name: summarise(rows[:optimizer_episodes])["secrecy_rate"]["mean"] for name, rows in per_episode.items()
        }
        subset[CAUSAL] = ceilings[ORACLE]
        fractions = (
            f"On the first {optimizer_episodes} episodes (the oracle's) the secrecy rate as a fraction of the "
            f"per-step optimiser's: " + ", ".join(f"{name} {v / oracle:.1%}" for name, v in subset.items()) + ".\n\n"
        )

    laa = summaries["LAA"]
    goals = "".join(
        f"- {name}: secrecy {summaries[name]['secrecy_rate']['mean'] / laa['secrecy_rate']['mean']:.2f}x LAA's, energy "
        f"{summaries[name]['energy_j']['mean']:.0f} J against LAA's {laa['energy_j']['mean']:.0f} J, "
        f"{summaries[name]['collisions']['mean']:.2f} collisions per episode (LAA {laa['collisions']['mean']:.2f}).\n"
        for name in runs
    )
    table = format_table(summaries, ceiling=ceilings)
    total_time = time.perf_counter() - start
    md = (
        f"# Main job: learned swarms against the deployments and the ceilings\n\n"
        f"Default scenario (K = {swarm.num_uavs}, N = {swarm.episode_length} slots). {PAPER} trained for "
        f"{runs[PAPER][0].episodes} episodes, {RECIPE} and {CLONE} for {runs[RECIPE][0].episodes}"
        f"{_slots(runs[RECIPE][0], swarm)}, {PLANNED_CLONE} {runs[PLANNED_CLONE][0].episodes} more from that clone"
        f"{_slots(runs[PLANNED_CLONE][0], swarm)}, {MISSION_BASE} {runs[MISSION_BASE][0].episodes} more from that"
        f"{_slots(runs[MISSION_BASE][0], swarm)}, {MISSION} {runs[MISSION][0].episodes} more from that base"
        f"{_slots(runs[MISSION][0], swarm)}, {PLANNED} {runs[PLANNED][0].episodes} more from the recipe"
        f"{_slots(runs[PLANNED][0], swarm)} (seed {seed}); every policy "
        f"evaluated on the same {eval_episodes} seeded episodes (the oracle on the first {optimizer_episodes}). "
        f'Mean ± std over episodes; "of causal ceiling" is the mean secrecy rate over the causal controller\'s on '
        f"the same episodes.\n\n{table}\n\n{fractions}"
        f"Goals of the project (K = {swarm.num_uavs}, deterministic policies):\n{goals}\n"
        f"Training took "
        + ", ".join(f"{train_times[name]:.0f} s ({name})" for name in runs)
        + f"; this call took {total_time:.0f} s.\n"
    )
    atomic_write_text(out / "results.md", md)
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(["policy", "metric", "mean", "std"])
    for name, s in summaries.items():
        for metric, v in s.items():
            writer.writerow([name, metric, f"{v['mean']:.6g}", f"{v['std']:.6g}"])
        writer.writerow([name, "fraction_of_causal", f"{s['secrecy_rate']['mean'] / ceilings[name]:.6g}", ""])
    atomic_write_text(out / "results.csv", buf.getvalue())
    write_json(
        out / "results.json",
        {
            "configs": {name: cfg.to_dict() for name, (cfg, _) in runs.items()},
            "eval_episodes": eval_episodes,
            "optimizer_episodes": optimizer_episodes,
            "train_time_s": train_times,
            "call_time_s": total_time,
            "causal_ceiling": ceiling,
            "metrics": summaries,
            "machine": provenance(),
        },
    )
    _plot_training({name: run_dir for name, (_, run_dir) in runs.items()}, out / "curves.png")
    plot_comparison(summaries, out / "comparison.png", highlight=list(runs))
    print(table)
    if fractions:
        print("\n" + fractions.strip())
    print("\n" + goals.strip())
    print(
        f"\nresults in {out}/: results.md, results.csv, results.json, curves.png, comparison.png; "
        f"this call {total_time:.0f} s"
    )
    return out


def _plot_training(run_dirs: dict[str, Path], out_png: Path) -> None:
    fig = figure(11.0, 3.4)
    axes = [fig.add_subplot(1, 3, i + 1) for i in range(3)]
    for i, (name, run_dir) in enumerate(run_dirs.items()):
        color = f"C{i}"
        data = read_progress(run_dir)
        for ax, (key, label) in zip(
            axes,
            [
                ("reward", "reward per episode"),
                ("secrecy_rate", "secrecy rate per step (bps/Hz)"),
                ("energy_j", "energy per step (J)"),
            ],
        ):
            ax.plot(data["episode"], data[key], color=color, alpha=0.2, lw=0.8)
            ax.plot(data["episode"], smooth(data[key], 20), color=color, lw=1.5, label=name)
            ax.set_xlabel("episode")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_png)


__all__ = [
    "DEMONSTRATOR",
    "MAIN_JOB_EPISODES",
    "MISSION_BASE_EPISODES",
    "MISSION_EPISODES",
    "PLANNED_CLONE_EPISODES",
    "RECIPE_EPISODES",
    "clone_config",
    "enull_recipe_config",
    "follow_up_config",
    "FACTORED_TEACHER",
    "main_job_config",
    "recipe_config",
    "run_main_job",
]
