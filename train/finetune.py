"""Reinforcement learning past a teacher: the DAgger clone fine-tuned from the paper's reward.

The recipe (:func:`train.main_job.recipe_config`) imitates the end-fire demonstrator and stops below it; the
configurations here start a TD3-family learner from that clone and the demonstrator's demonstrations and let
the team reward of eq. (20) move it (the anchors: Policy Decorator / ResFiT's bounded residual on a frozen base,
RLPD's 50/50 batches, TD3+BC's decaying cloning weight, WSRL / DPPO's critic warm-up).  Each lever is a
:class:`TrainConfig`; :data:`LEVERS` names them for ``studies/offline_online.py``, and
:func:`mission_config` is the main job's "GDMTD3, centralised critic, formation mode" row.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from train.config import TEACHER_SOURCES, TrainConfig
from train.loop import load_run_config

#: One UAV's formation-mode channels (:func:`swarm_env.slot.formation_targets`): the reach of the residual and
#: the scale of its exploration and target-smoothing noise, in action units.  Translation x, y: 0.5 (10 m/s,
#: the rotor's least-power speed is 10.1); z: 0.1 (1 m/s: climbing costs W v_z); the coarse offsets: 0 (they
#: are the clone's exactly; the fine channel moves the formation); fine offsets 0.02 (1 cm, a sixth of the
#: null's tolerance scale ``lambda / |u_E - u_B|``); phase 0.02 (0.063 rad); weight 0.1.
FORMATION_CHANNEL_SCALE = (0.5, 0.5, 0.1, 0.0, 0.0, 0.0, 0.02, 0.02, 0.02, 0.02, 0.1)

#: The fine-tune's TD3 hyper-parameters shared by every lever (the paper's otherwise): a narrower noise predictor
#: (128 units: the per-UAV actor runs on K = 8 rows per state, and CPU time is the budget), batches of 64, and
#: target networks 4x faster (tau 0.02: with the paper's 0.005 the critic's Q of the clone was still climbing,
#: 6 -> 45 against a return of about 55, after 3,600 updates, so the actor ascended an unfitted critic).
BASE_AGENT: dict[str, Any] = {
    "learning_starts": 0,
    "batch_size": 64,
    "updates_per_step": 1.0,
    "diffusion_hidden": 128,
    "tau": 0.02,
    "noise_scale": list(FORMATION_CHANNEL_SCALE),
}

#: The residual reach pointed away from the corner its base parks at: the translation residual in x and y lies in
#: [-0.5, 0] (up to 10 m/s towards -x, -y; the base flies it back), so no residual command pushes the formation
#: past the two walls the clone hovers 1 m from (the out-of-area penalty the critic otherwise extrapolates into).
AWAY_FROM_CORNER_SHIFT = (-0.25, -0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
AWAY_FROM_CORNER_SCALE = (0.25, 0.25) + FORMATION_CHANNEL_SCALE[2:]
#: What every residual lever shares: a LayerNorm critic, 2000 updates of critic warm-up on the clone's own
#: policy, then the residual ramped in over as many.
_RESIDUAL = {
    "residual_scale": list(FORMATION_CHANNEL_SCALE),
    "critic_layer_norm": True,
    "critic_warmup": 2000,
    "residual_ramp_updates": 2000,
}
_DEMOS = {"demonstrations": 20, "demonstrations_from": "endfire"}
_BC = {"demo_fraction": 0.5, "bc_weight": 1.0, "bc_decay_updates": 4000}
_AWAY = {"residual_scale": list(AWAY_FROM_CORNER_SCALE), "residual_shift": list(AWAY_FROM_CORNER_SHIFT)}
_NO_TRANSLATION = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.02, 0.02, 0.02, 0.02, 0.1]
_TRANSLATION_ONLY_SCALE = AWAY_FROM_CORNER_SCALE[:2] + (0.0,) * 9
_PLANNED_SCALE = (0.0, 0.0) + FORMATION_CHANNEL_SCALE[2:]
_NO_CLIMB = {"residual_scale": [0.0] * 3 + list(FORMATION_CHANNEL_SCALE[3:])}
_NO_CLIMB["noise_scale"] = _NO_CLIMB["residual_scale"]
_TRANSLATION_ONLY_SHIFT = AWAY_FROM_CORNER_SHIFT[:2] + (0.0,) * 9
#: Ten training episodes in lockstep, so the planner refines their ten states in one call a slot (1 to 20 states
#: cost about alike), and ten updates a step, the updates a run of one env at a time makes.  The ring of 40
#: episodes' rows (K = 8, 100 slots) holds the last 40 of the base's episodes at the start, the new ones' at the end.
_BATCHED = {"num_envs": 10}
_REFINED_FLIGHTS = {
    "plan_candidates": 32,
    "plan_refine_steps": 100,
    "plan_eval_refine_steps": 0,
    "updates_per_step": 10.0,
    "capacity": 32_000,
}

#: lever name -> (algo, TrainConfig changes, agent overrides).  ``control`` is continued DAgger; ``dagger: slot
#: planner`` is the control with :class:`agents.planner.SlotPlanner` choosing the swarm's translation on the reward
#: model every slot, in training and in evaluation (flat setting).
LEVERS: dict[str, tuple[str, dict[str, Any], dict[str, Any]]] = {
    "control": ("dagger", {}, {}),
    "dagger: slot planner": ("dagger", {}, {"plan_candidates": 32}),
    # Expert iteration on a planned base: DAgger continued with the planner refining every training plan
    # (_REFINED_FLIGHTS), its plans the labels; the control flies the same refined plans and keeps the teacher's
    # labels.  Both deploy with candidates only, the base's deployment (refinement at deployment is an
    # evaluation option: studies/slot_planner.py --refine).
    "expert iteration: refined plans as labels": ("dagger", _BATCHED, {**_REFINED_FLIGHTS, "plan_labels": True}),
    "control: refined flights, teacher's labels": ("dagger", _BATCHED, dict(_REFINED_FLIGHTS)),
    "residual": ("gdmtd3", {"residual_base": True}, dict(_RESIDUAL)),
    "residual+demos": ("gdmtd3", {"residual_base": True, **_DEMOS}, {**_RESIDUAL, **_BC}),
    "residual+demos, away from corner": ("gdmtd3", {"residual_base": True, **_DEMOS}, {**_RESIDUAL, **_BC, **_AWAY}),
    "residual+demos, no translation": (
        "gdmtd3",
        {"residual_base": True, **_DEMOS},
        {**_RESIDUAL, **_BC, "residual_scale": _NO_TRANSLATION, "noise_scale": _NO_TRANSLATION},
    ),
    "residual+demos, cloning in reach units": (
        "gdmtd3",
        {"residual_base": True, **_DEMOS},
        {**_RESIDUAL, **_AWAY, "demo_fraction": 0.5, "bc_weight": 1.0, "bc_in_reach": True},
    ),
    "td3 residual+demos, away from corner": ("td3", {"residual_base": True, **_DEMOS}, {**_RESIDUAL, **_BC, **_AWAY}),
    # The comparison row the issue asks for: the reach lever with an MLP actor in place of the diffusion actor.
    "td3: cloning in reach units": (
        "td3",
        {"residual_base": True, **_DEMOS},
        {**_RESIDUAL, **_AWAY, "demo_fraction": 0.5, "bc_weight": 1.0, "bc_in_reach": True},
    ),
    # Shorter horizons (the smoothness probe of studies/paired_es.py: one slot's reward is a smooth function of the
    # policy, the return over gamma 0.9's ten slots is not): the same row with gamma 0.5 (two slots) and 0 (the
    # critic fits the next slot's reward alone).
    **{
        f"td3: cloning in reach units, gamma {gamma:g}": (
            "td3",
            {"residual_base": True, **_DEMOS},
            {**_RESIDUAL, **_AWAY, "demo_fraction": 0.5, "bc_weight": 1.0, "bc_in_reach": True, "gamma": gamma},
        )
        for gamma in (0.5, 0.0)
    },
    # No exploration or target-smoothing noise on the null's channels (fine offsets, phase): the warm-up's training
    # returns show that their millimetres of noise, not the exploration itself, cost the null.
    "td3: cloning in reach units, quiet null": (
        "td3",
        {"residual_base": True, **_DEMOS},
        {
            **_RESIDUAL,
            **_AWAY,
            "demo_fraction": 0.5,
            "bc_weight": 1.0,
            "bc_in_reach": True,
            "noise_scale": [*FORMATION_CHANNEL_SCALE[:6], 0.0, 0.0, 0.0, 0.0, FORMATION_CHANNEL_SCALE[10]],
        },
    ),
    # The second objective alone: the residual moves only the swarm's x-y translation (away from the corner, up
    # to 10 m/s), the clone places every offset, phase and weight; no cloning term (the demonstrator hovers, so
    # cloning it would hold the translation at zero), its transitions still half of every batch for the critic.
    "translation only": (
        "gdmtd3",
        {"residual_base": True, **_DEMOS},
        {
            **_RESIDUAL,
            "residual_scale": list(_TRANSLATION_ONLY_SCALE),
            "residual_shift": list(_TRANSLATION_ONLY_SHIFT),
            "noise_scale": list(_TRANSLATION_ONLY_SCALE),
            "demo_fraction": 0.5,
        },
    ),
    # IBRL's Q-gated proposal on the reach lever (the flat setting only): act and bootstrap with the better of the
    # clone's action and the residual actor's by the critic.
    "ibrl: q-gated, cloning in reach units": (
        "gdmtd3",
        {"residual_base": True, **_DEMOS},
        {**_RESIDUAL, **_AWAY, "demo_fraction": 0.5, "bc_weight": 1.0, "bc_in_reach": True, "q_gated_base": True},
    ),
    # The pooled critic (issue 25, item 4: it ranks the null above holding in 99 % of states where the MLP ranks
    # it in 31 %) with SAC's pessimistic actor objective, on the reach lever: the mission row's critic replaced.
    **{
        name: (
            algo,
            {"residual_base": True, **_DEMOS},
            {
                **_RESIDUAL,
                **_AWAY,
                "demo_fraction": 0.5,
                "bc_weight": 1.0,
                "bc_in_reach": True,
                "critic_arch": "set",
                "actor_objective": "min",
            },
        )
        for name, algo in (
            ("set critic, pessimistic, cloning in reach units", "gdmtd3"),
            ("td3: set critic, pessimistic, cloning in reach units", "td3"),
        )
    },
    # Through the slot planner (agents.planner.SlotPlanner, plan_candidates): the mission's reach lever on a base
    # that was itself trained through the planner (``dagger: slot planner`` continued from the clone), flown and
    # trained through it in the ctde setting; the planner owns the swarm's horizontal translation, so the residual
    # has none.  ``+ reward model`` adds the slot's reward model to the actor's objective (model_weight).
    **{
        name: (
            "gdmtd3",
            {"residual_base": True, **_DEMOS},
            {
                **_RESIDUAL,
                "demo_fraction": 0.5,
                "bc_weight": 1.0,
                "bc_in_reach": True,
                "residual_scale": list(_PLANNED_SCALE),
                "noise_scale": list(_PLANNED_SCALE),
                "plan_candidates": 32,
                **extra,
            },
        )
        for name, extra in (
            ("gdmtd3 through the slot planner", {}),
            ("gdmtd3 through the slot planner + reward model", {"model_weight": 1.0}),
            # the base's altitude: no vertical reach (the reward model's out-of-area ramp is flat past 5 cm, so
            # nothing in it stops a climb through the ceiling: 95.9 out-of-area events an episode on one seed)
            ("gdmtd3 through the slot planner, no climb", _NO_CLIMB),
            ("gdmtd3 through the slot planner + reward model, no climb", {**_NO_CLIMB, "model_weight": 1.0}),
            ("gdmtd3 through the slot planner + reward model x0.1, no climb", {**_NO_CLIMB, "model_weight": 0.1}),
            # the residual off its bound: the diffusion chain's output through tanh, and the cloning term aimed at
            # the frozen base instead of the teacher's actions (beyond the residual's reach), a penalty on the
            # residual itself; the demonstrations stay half of every batch, for the critic
            (
                "gdmtd3 through the slot planner, no climb, tanh, anchored at the base",
                {**_NO_CLIMB, "diffusion_output": "tanh", "bc_target": "base"},
            ),
        )
    },
    # The same with no demonstrations and no cloning term: the critic and the residual learn from the planned
    # base's own flights alone (Policy Decorator's bounded residual).
    "gdmtd3 through the slot planner, no climb, no cloning": (
        "gdmtd3",
        {"residual_base": True},
        {**_RESIDUAL, **_NO_CLIMB, "plan_candidates": 32},
    ),
    "bc-start, no residual": (
        "gdmtd3",
        _DEMOS,
        {
            "critic_layer_norm": True,
            "critic_warmup": 2000,
            "demo_fraction": 0.5,
            "bc_weight": 2.5,
            "bc_decay_updates": 4000,
        },
    ),
}


def _base_agent(algo: str) -> dict[str, Any]:
    """:data:`BASE_AGENT` for ``algo``: an MLP actor (``td3``) takes the noise predictor's width as its own."""
    if algo != "td3":
        return dict(BASE_AGENT)
    base = {k: v for k, v in BASE_AGENT.items() if k != "diffusion_hidden"}
    return {**base, "actor_hidden": [BASE_AGENT["diffusion_hidden"]] * 2}


def lever_config(
    lever: str,
    clone_dir: str,
    episodes: int,
    seed: int = 0,
    torch_threads: int | None = None,
    agent: dict[str, Any] | None = None,
) -> TrainConfig:
    """The fine-tune ``lever`` (:data:`LEVERS`) of the ``--algo dagger`` clone in ``clone_dir`` for ``episodes``
    episodes, in the clone's setting, env and observation; ``agent`` overrides merge over the lever's."""
    if lever not in LEVERS:
        raise ValueError(f"unknown lever {lever!r}; valid: {', '.join(LEVERS)}")
    algo, changes, overrides = LEVERS[lever]
    clone = load_run_config(clone_dir)
    setting = clone.setting
    threads = {} if torch_threads is None else {"torch_threads": torch_threads}
    if algo == "dagger":  # the control: the clone's own learner, its data and optimiser, for more episodes
        learner = {**clone.agent, **overrides, **(agent or {})}
        return dataclasses.replace(
            clone, episodes=episodes, seed=seed, init_from=clone_dir, eval_every=0, agent=learner, **changes, **threads
        )
    changes = {k: (clone_dir if k == "residual_base" else v) for k, v in changes.items()}
    if changes.get("demonstrations_from") == "endfire" and clone.teacher in TEACHER_SOURCES:
        # the levers' demonstrations are the clone's own teacher's (a searched template's clone gets the template's)
        changes = {**changes, "demonstrations_from": clone.teacher, "teacher": clone.teacher}
    # The replay buffer holds every transition the run makes (its episodes and its demonstrations), so it never
    # evicts one; numpy maps its pages lazily, but the default 2e6 rows of a ctde swarm's joint transition (4,646
    # floats each at K = 32) are more address space than the machine lets a process map.
    held = (episodes + changes.get("demonstrations", 0) + 1) * clone.swarm_config().episode_length
    agent = {"buffer_capacity": held, **_base_agent(algo), **overrides, **(agent or {})}
    return TrainConfig(
        algo=algo,
        setting=setting,
        episodes=episodes,
        seed=seed,
        eval_every=0,
        eval_episodes=5,
        checkpoint_every=10,
        save_buffer=True,
        env=dict(clone.env),
        agent=agent,
        # the clone's teacher gives the demonstrations, and its shield flies the fine-tune too
        demonstrator=dict(clone.demonstrator) if changes.get("demonstrations_from") in TEACHER_SOURCES else {},
        shield=clone.shield,
        eval_episode_length=clone.eval_episode_length,
        **changes,
        **threads,
    )


#: The lever the main job's mission row trains (:func:`mission_config`): on the searched chain's three seeds
#: (validation, docs "results") 600.8 +- 2.1 reward per episode against 591.9 +- 4.6 for the same lever with the
#: paper's clamped output and the teacher's actions as the cloning target, and 597.3 +- 2.5 for the base.
MISSION_LEVER = "gdmtd3 through the slot planner, no climb, tanh, anchored at the base"
#: Adam steps on the reward model with which the mission's planner refines every deployed plan
#: (``agent.plan_eval_refine_steps``; training plans with candidates only): docs "results", deployment refinement.
MISSION_REFINE_STEPS = 100
#: Their step size in action units (``agent.plan_eval_refine_lr``), chosen on validation episodes: 3e-3 paid the three
#: seeds of the planned ctde base 764.7 against 745.2-757.3 at 1e-2 (docs "results", deployment refinement).
MISSION_REFINE_LR = 3e-3


def mission_config(
    clone_dir: str,
    episodes: int,
    seed: int = 0,
    refine_steps: int = MISSION_REFINE_STEPS,
    refine_lr: float = MISSION_REFINE_LR,
    agent: dict[str, Any] | None = None,
) -> TrainConfig:
    """The main job's "GDMTD3, centralised critic, formation mode": :data:`MISSION_LEVER` on the ctde DAgger run in
    ``clone_dir`` (the clone of :func:`train.main_job.clone_config` continued through the slot planner),
    ``episodes`` episodes, deployed with ``refine_steps`` of refinement on the reward model at step ``refine_lr``;
    ``agent`` overrides merge over the lever's (a variant of the mission, for a study)."""
    deployed = {"plan_eval_refine_steps": refine_steps, "plan_eval_refine_lr": refine_lr}
    return lever_config(MISSION_LEVER, clone_dir, episodes, seed, agent={**deployed, **(agent or {})})


#: The lever of the mission's base (:func:`refined_base_config`): DAgger continued on the states the refining
#: planner flies, the teacher's labels (docs "results", expert iteration: its control).
REFINED_FLIGHTS_LEVER = "control: refined flights, teacher's labels"


def refined_base_config(
    base_dir: str,
    episodes: int,
    seed: int = 0,
    refine_steps: int = MISSION_REFINE_STEPS,
    refine_lr: float = MISSION_REFINE_LR,
    lockstep: int | None = None,
) -> TrainConfig:
    """The main job's mission base: :data:`REFINED_FLIGHTS_LEVER` on the planned ctde run in ``base_dir`` for
    ``episodes`` episodes, every training plan refined ``refine_steps`` steps at the lever's 1e-2 (as measured), the
    policy deployed with ``refine_steps`` at ``refine_lr``, the mission's deployment.  ``lockstep``: training
    episodes flown at once (None: the lever's 10), with as many updates a step, so the run makes the same updates
    (the refinement costs about the same a call for 10 states as for 20, so 20 halve its calls)."""
    steps = {
        "plan_refine_steps": refine_steps,
        "plan_eval_refine_steps": refine_steps,
        "plan_eval_refine_lr": refine_lr,
    }
    if lockstep is not None:  # the lever's updates per episode-step, kept: its updates a step over its lockstep
        steps["updates_per_step"] = _REFINED_FLIGHTS["updates_per_step"] * lockstep / _BATCHED["num_envs"]
    cfg = lever_config(REFINED_FLIGHTS_LEVER, base_dir, episodes, seed, agent=steps)
    return cfg if lockstep is None else dataclasses.replace(cfg, num_envs=lockstep)


__all__ = [
    "BASE_AGENT",
    "FORMATION_CHANNEL_SCALE",
    "LEVERS",
    "MISSION_LEVER",
    "MISSION_REFINE_LR",
    "MISSION_REFINE_STEPS",
    "REFINED_FLIGHTS_LEVER",
    "lever_config",
    "mission_config",
    "refined_base_config",
]
