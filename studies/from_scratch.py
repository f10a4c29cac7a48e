"""GDMTD3 with no demonstrator in the formation mode: what each change is worth against plain GDMTD3.

Trains, for each ``--seeds`` seed, every ``--variants`` variant of :data:`VARIANTS` (the paper's GDMTD3, flat, on
the formation mode and the phase observation, ``--episodes`` episodes after 1,000 random warm-up steps), two
runs at a time, and evaluates each deterministically on ``--eval-episodes`` validation episodes (seeds
:data:`VALIDATION_SEED_BASE` + i: neither training nor evaluation episodes) beside LAA on the same episodes.

Run: ``python studies/from_scratch.py [--seeds 0] [--episodes 200] [--variants plain "per-channel noise"]
[--out runs/from_scratch] [--eval-seed-base N] [--csv FILE]``; ``--probe [--probe-refine N]`` evaluates only the
fixed policies that hold the random start (:func:`probe`), per eavesdropper speed; ``--critic-probe RUN...`` ranks
the null by finished runs' critics (:func:`critic_probe`).
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np
import torch

from swarm_env import FlatSwarmEnv
from swarm_env.evaluation import VALIDATION_SEED_BASE
from train.config import TrainConfig
from train.evaluate import evaluate, evaluate_deployment, summarise
from train.logs import atomic_write_rows
from train.loop import evaluation_policy, load_run_config, load_trained
from train.plots import train_wall_time
from train.runner import RunSpec, run_all

#: One UAV's formation-mode channels: translation x, y, z; coarse offsets (x 40 m); fine offsets (x 0.5 m); phase
#: (x pi); weight.  Exploration of 0.1 x these: 1 m/s of translation, 10 cm of coarse offset, 5 mm of fine offset,
#: 0.3 rad of phase, 0.1 of weight (the plain noise, 0.1 on every channel, moves a coarse offset by 4 m).
SCRATCH_NOISE = (0.5, 0.5, 0.1, 0.025, 0.025, 0.025, 0.1, 0.1, 0.1, 1.0, 1.0)
#: The same exploration in the relative offset channels (x 2 m per slot): 10 cm of offset change per slot.
RELATIVE_NOISE = (0.5, 0.5, 0.1, 0.5, 0.5, 0.5, 0.1, 0.1, 0.1, 1.0, 1.0)
#: The env of the formation mode whose zero action holds the formation (``formation_offsets='relative'``).
HOLD = {"formation_offsets": "relative"}
#: The product-array phase channels (``formation_phases='factored'``): any pair step nearer pi than 0 zeros her
#: exactly, so a random formation already holds a zero (random actions x 0.2: 2.40 bps/Hz on 3 validation
#: episodes against 1.27 with the per-UAV snap).
FACTORED = {"formation_phases": "factored"}
#: Training pays the out-of-area count plus a slope in the excursion (evaluation pays the paper's count alone).
SHAPED = {"out_of_area_shape": "excursion"}
#: The reach of an actor on a fixed base (``residual_base='zero'`` or ``'hold'``) in the relative channels: 2 m/s of translation
#: (1 m/s vertical), 0.5 m of offset change per slot, no fine channel, the phase and the weight free.
HOLD_REACH = (0.1, 0.1, 0.1, 0.25, 0.25, 0.25, 0.0, 0.0, 0.0, 1.0, 1.0)
#: The curriculum over the eavesdropper's mean speed (m/s; the scenario's is 5): a quarter of the run each.
EVE_CURRICULUM = [0.1, 1.0, 2.5, 5.0]
_REACH = {"residual_scale": list(HOLD_REACH), "noise_scale": list(RELATIVE_NOISE)}
#: The phase channel is an angle: a residual's phase wraps around the Box instead of saturating (``wrap_channels``).
PHASE_WRAPS = (0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0)
#: Only the phase and the weight move (the stage a curriculum starts with: at 0.1 m/s the alternating phases on the
#: held start reach 4.9 bps/Hz, ``--probe``).
_PHASES_ONLY = {"residual_scale": [0.0] * 9 + [1.0, 1.0], "noise_scale": [0.0] * 9 + [1.0, 1.0]}
#: The same with no translation channel (reach 0): the formation hovers where it starts, so only its offsets can
#: take a UAV out of the area (a still swarm needs the K votes' mean to be exactly zero otherwise).
_STILL = {"residual_scale": [0.0, 0.0, 0.0, *HOLD_REACH[3:]], "noise_scale": [0.0, 0.0, 0.0, *RELATIVE_NOISE[3:]]}
#: variant -> (agent overrides, env overrides[, TrainConfig overrides]).
VARIANTS: dict[str, tuple] = {
    "plain": ({}, {}),
    "per-channel noise": ({"noise_scale": list(SCRATCH_NOISE)}, {}),
    "per-channel noise, LayerNorm critic": ({"noise_scale": list(SCRATCH_NOISE), "critic_layer_norm": True}, {}),
    "factored phases": ({}, FACTORED),
    "factored phases, per-channel noise": ({"noise_scale": list(SCRATCH_NOISE)}, FACTORED),
    "hold: relative offsets": ({}, HOLD),
    "hold: relative offsets, per-channel noise": ({"noise_scale": list(RELATIVE_NOISE)}, HOLD),
    "excursion penalty": ({}, SHAPED),
    "hold, excursion penalty": ({}, {**HOLD, **SHAPED}),
    "hold, excursion penalty, per-channel noise": ({"noise_scale": list(RELATIVE_NOISE)}, {**HOLD, **SHAPED}),
    "hold, excursion penalty, zero base": (_REACH, {**HOLD, **SHAPED}, {"residual_base": "zero"}),
    "hold, excursion penalty, zero base, eve curriculum": (
        _REACH,
        {**HOLD, **SHAPED},
        {"residual_base": "zero", "eve_speed_schedule": EVE_CURRICULUM},
    ),
    "hold, excursion penalty, zero base, shield": (
        _REACH,
        {**HOLD, **SHAPED},
        {"residual_base": "zero", "shield": 0.05},
    ),
    "hold base, excursion penalty": (_REACH, {**HOLD, **SHAPED}, {"residual_base": "hold"}),
    "hold base, excursion penalty, eve curriculum": (
        _REACH,
        {**HOLD, **SHAPED},
        {"residual_base": "hold", "eve_speed_schedule": EVE_CURRICULUM},
    ),
    "td3 (MLP actor): hold base, excursion penalty, eve curriculum": (
        _REACH,
        {**HOLD, **SHAPED},
        {"algo": "td3", "residual_base": "hold", "eve_speed_schedule": EVE_CURRICULUM},
    ),
    "hold base, no translation, eve curriculum": (
        _STILL,
        {**HOLD, **SHAPED},
        {"residual_base": "hold", "eve_speed_schedule": EVE_CURRICULUM},
    ),
    "td3 (MLP actor): hold base, no translation, eve curriculum": (
        _STILL,
        {**HOLD, **SHAPED},
        {"algo": "td3", "residual_base": "hold", "eve_speed_schedule": EVE_CURRICULUM},
    ),
    "hold base, no translation, phase wraps, eve curriculum": (
        {**_STILL, "wrap_channels": list(PHASE_WRAPS)},
        {**HOLD, **SHAPED},
        {"residual_base": "hold", "eve_speed_schedule": EVE_CURRICULUM},
    ),
    "td3 (MLP actor): hold base, no translation, phase wraps, eve curriculum": (
        {**_STILL, "wrap_channels": list(PHASE_WRAPS)},
        {**HOLD, **SHAPED},
        {"algo": "td3", "residual_base": "hold", "eve_speed_schedule": EVE_CURRICULUM},
    ),
    "td3 (MLP actor): hold base, phases and weights only, phase wraps, eve at 0.1 m/s": (
        {**_PHASES_ONLY, "wrap_channels": list(PHASE_WRAPS)},
        {**HOLD, **SHAPED},
        {"algo": "td3", "residual_base": "hold", "eve_speed_schedule": [0.1]},
    ),
    "hold base, phases and weights only, phase wraps, eve at 0.1 m/s": (
        {**_PHASES_ONLY, "wrap_channels": list(PHASE_WRAPS)},
        {**HOLD, **SHAPED},
        {"residual_base": "hold", "eve_speed_schedule": [0.1]},
    ),
    "td3 (MLP actor): set critic, hold base, phases and weights only, phase wraps, eve at 0.1 m/s": (
        {**_PHASES_ONLY, "wrap_channels": list(PHASE_WRAPS), "critic_arch": "set"},
        {**HOLD, **SHAPED},
        {"algo": "td3", "residual_base": "hold", "eve_speed_schedule": [0.1]},
    ),
    "set critic, hold base, phases and weights only, phase wraps, eve at 0.1 m/s": (
        {**_PHASES_ONLY, "wrap_channels": list(PHASE_WRAPS), "critic_arch": "set"},
        {**HOLD, **SHAPED},
        {"residual_base": "hold", "eve_speed_schedule": [0.1]},
    ),
    "td3 (MLP actor): set critic, zero base, phases and weights only, phase wraps, eve at 0.1 m/s": (
        {**_PHASES_ONLY, "wrap_channels": list(PHASE_WRAPS), "critic_arch": "set"},
        {**HOLD, **SHAPED},
        {"algo": "td3", "residual_base": "zero", "eve_speed_schedule": [0.1]},
    ),
    "td3 (MLP actor): set critic, pessimistic actor, zero base, phases and weights only, phase wraps, eve at 0.1 m/s": (
        {**_PHASES_ONLY, "wrap_channels": list(PHASE_WRAPS), "critic_arch": "set", "actor_objective": "min"},
        {**HOLD, **SHAPED},
        {"algo": "td3", "residual_base": "zero", "eve_speed_schedule": [0.1]},
    ),
    "td3 (MLP actor): set critic, gamma 0, hold base, phases and weights only, phase wraps, eve at 0.1 m/s": (
        {**_PHASES_ONLY, "wrap_channels": list(PHASE_WRAPS), "critic_arch": "set", "gamma": 0.0},
        {**HOLD, **SHAPED},
        {"algo": "td3", "residual_base": "hold", "eve_speed_schedule": [0.1]},
    ),
    "td3 (MLP actor): set critic, zero base, no translation, phase wraps, eve curriculum": (
        {**_STILL, "wrap_channels": list(PHASE_WRAPS), "critic_arch": "set"},
        {**HOLD, **SHAPED},
        {"algo": "td3", "residual_base": "zero", "eve_speed_schedule": EVE_CURRICULUM},
    ),
    "set critic, zero base, no translation, phase wraps, eve curriculum": (
        {**_STILL, "wrap_channels": list(PHASE_WRAPS), "critic_arch": "set"},
        {**HOLD, **SHAPED},
        {"residual_base": "zero", "eve_speed_schedule": EVE_CURRICULUM},
    ),
    "td3 (MLP actor): set critic, pessimistic actor, zero base, no translation, phase wraps, eve curriculum": (
        {**_STILL, "wrap_channels": list(PHASE_WRAPS), "critic_arch": "set", "actor_objective": "min"},
        {**HOLD, **SHAPED},
        {"algo": "td3", "residual_base": "zero", "eve_speed_schedule": EVE_CURRICULUM},
    ),
    "set critic, pessimistic actor, zero base, no translation, phase wraps, eve curriculum": (
        {**_STILL, "wrap_channels": list(PHASE_WRAPS), "critic_arch": "set", "actor_objective": "min"},
        {**HOLD, **SHAPED},
        {"residual_base": "zero", "eve_speed_schedule": EVE_CURRICULUM},
    ),
    "td3 (MLP actor): zero base, phases and weights only, phase wraps, eve at 0.1 m/s": (
        {**_PHASES_ONLY, "wrap_channels": list(PHASE_WRAPS)},
        {**HOLD, **SHAPED},
        {"algo": "td3", "residual_base": "zero", "eve_speed_schedule": [0.1]},
    ),
    "zero base, phases and weights only, phase wraps, eve at 0.1 m/s": (
        {**_PHASES_ONLY, "wrap_channels": list(PHASE_WRAPS)},
        {**HOLD, **SHAPED},
        {"residual_base": "zero", "eve_speed_schedule": [0.1]},
    ),
    # The paper's reward read, not fitted (ctde: the centralised learner reads the global state): the actor step
    # also ascends the slot's reward model of the joint action (model_weight), and with the slot planner the swarm
    # flies the best translation of it on that model.
    "ctde, hold: relative offsets, reward model in the actor step": (
        {"noise_scale": list(RELATIVE_NOISE), "model_weight": 1.0},
        HOLD,
        {"setting": "ctde"},
    ),
    "ctde, hold: relative offsets, reward model in the actor step, slot planner": (
        {"noise_scale": list(RELATIVE_NOISE), "model_weight": 1.0, "plan_candidates": 32},
        HOLD,
        {"setting": "ctde"},
    ),
}


def folder_name(variant: str) -> str:
    """The variant's run folder name: its words joined by ``_``, every other character dropped."""
    return "_".join(re.sub(r"[^A-Za-z0-9.]+", " ", variant).split())


def config(variant: str, episodes: int, seed: int) -> TrainConfig:
    """The variant's run: GDMTD3 (or the variant's algo), flat, formation mode, phase observation, no
    demonstrations."""
    agent, env, *rest = VARIANTS[variant]
    run = {"algo": "gdmtd3", "eval_every": 0, "eval_episodes": 5, "checkpoint_every": 25, **(rest[0] if rest else {})}
    return TrainConfig(
        **run,
        episodes=episodes,
        seed=seed,
        env={"action_mode": "formation", "observation": "phase", **env},
        agent={"learning_starts": 1000, **agent},
    )


def with_null(hold: np.ndarray) -> np.ndarray:
    """``hold (K, 11)`` with the phases alternating 0 and pi: a null at her observed position (equal weights)."""
    null = hold.copy()
    null[:, 9] = np.arange(len(hold)) % 2
    return null


def write_csv(path: str, rows: list[dict]) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_rows(path, rows, lineterminator="\n")


def probe(episodes: int, seed_base: int, refine_steps: int = 0) -> list[tuple]:
    """What a policy that holds the random start can reach, per eavesdropper speed (m/s): the hold action
    (:func:`swarm_env.flat.hold_action`: each UAV keeps its phase) and the same with the phases alternating 0 and
    pi (a null at her observed position, equal weights), deterministic, on ``episodes`` episodes from
    ``seed_base``; with ``refine_steps``, also the hold action through the slot planner refining that many steps
    every slot (no learner: what planning on the reward model finds from the start alone; the episodes fly in
    lockstep).  Rows ``(policy, speed, secrecy, reward, collisions)``."""
    from agents.planner import PlannedPolicy, SlotPlanner, SlotPlannerConfig
    from swarm_env.evaluation import evaluate_batched
    from swarm_env.flat import hold_action
    from swarm_env.vector import SwarmVectorEnv

    rows = []

    def row(name: str, speed: float, results: list[dict[str, float]]) -> tuple:
        r = summarise(results)
        return (name, speed) + tuple(r[key]["mean"] for key in ("secrecy_rate", "reward", "collisions"))

    for speed in EVE_CURRICULUM:
        swarm = config("hold base, excursion penalty", 1, 0).evaluation_swarm_config().replace(eve_mean_speed=speed)
        k = swarm.num_uavs
        for name in ("hold", "hold, phases alternating"):

            def policy(obs, name=name):
                action = hold_action(obs, swarm).reshape(k, -1)
                return (action if name == "hold" else with_null(action)).reshape(-1).astype(np.float32)

            rows.append(row(name, speed, evaluate(FlatSwarmEnv(swarm), policy, episodes, seed_base)))
        if refine_steps:
            planner = SlotPlanner(swarm, SlotPlannerConfig(refine_steps=refine_steps))
            planned = PlannedPolicy(lambda obs: np.asarray(hold_action(obs, swarm), np.float32), planner)
            results = evaluate_batched(SwarmVectorEnv(swarm, episodes), planned, seed_base)
            rows.append(row(f"hold, planned and refined {refine_steps} steps", speed, results))
    return rows


def critic_probe(folder: Path, speed: float, episodes: int, slots: int = 30) -> dict[str, float]:
    """Whether a finished run's critic knows the null: on ``episodes`` validation episodes at eavesdropper speed
    ``speed`` m/s, flying the hold action for ``slots`` slots, its twin-minimum Q of the hold action, of the same
    with the phases alternating 0 and pi (the null, :func:`probe`'s better row) and of the policy's own action;
    ``alternating_above_hold`` the share of states where it ranks the null above holding.  The flat setting."""
    from swarm_env.flat import hold_action

    cfg = load_run_config(folder)
    _, agent, _ = load_trained(folder)
    swarm = cfg.evaluation_swarm_config().replace(eve_mean_speed=speed)
    env, k = FlatSwarmEnv(swarm), swarm.num_uavs
    agent.seed_evaluation()
    values = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=VALIDATION_SEED_BASE + episode)
        for _ in range(slots):
            hold = hold_action(obs, swarm).reshape(k, -1)
            actions = np.stack([hold.reshape(-1), with_null(hold).reshape(-1), agent.act(obs, explore=False)])
            with torch.no_grad():
                q1, q2 = agent.learner.critic(
                    torch.as_tensor(np.repeat(obs[None], 3, 0)), torch.as_tensor(actions.astype(np.float32))
                )
            values.append(torch.minimum(q1, q2).numpy().ravel())
            obs, *_ = env.step(hold.reshape(-1).astype(np.float32))
    q = np.array(values)
    return {
        "q_hold": float(q[:, 0].mean()),
        "q_alternating": float(q[:, 1].mean()),
        "q_policy": float(q[:, 2].mean()),
        "alternating_above_hold": float((q[:, 1] > q[:, 0]).mean()),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default="runs/from_scratch")
    p.add_argument("--eval-seed-base", type=int, default=VALIDATION_SEED_BASE, help="first evaluation episode's seed")
    p.add_argument("--csv", default=None, help="also write the table here")
    p.add_argument("--probe", action="store_true", help="only the fixed hold policies per eavesdropper speed")
    p.add_argument(
        "--probe-refine", type=int, default=0, help="with --probe: the hold action planned and refined N steps"
    )
    p.add_argument(
        "--critic-probe", nargs="+", default=None, metavar="RUN", help="only rank the null by these runs' critics"
    )
    p.add_argument("--probe-speed", type=float, default=0.1, help="the eavesdropper's speed of --critic-probe, m/s")
    p.add_argument("--eve-speed", type=float, default=None, help="evaluate at this eavesdropper speed, m/s")
    p.add_argument("--plot", default=None, help="also draw PREFIX_secrecy_rate.png and PREFIX_out_of_area.png")
    args = p.parse_args()
    torch.set_num_threads(1)
    if args.critic_probe:
        print("| run | Q of holding | Q of the null (alternating phases) | Q of its policy | null above holding |")
        print("|---|---|---|---|---|")
        probes = []
        for folder in args.critic_probe:
            c = critic_probe(Path(folder), args.probe_speed, args.eval_episodes)
            probes.append({"run": Path(folder).name, **c})
            print(
                f"| {Path(folder).name} | {c['q_hold']:.2f} | {c['q_alternating']:.2f} | {c['q_policy']:.2f} | "
                f"{100 * c['alternating_above_hold']:.0f} % |"
            )
        if args.csv:
            write_csv(args.csv, probes)
        return
    if args.probe:
        print("| policy | eavesdropper speed (m/s) | secrecy (bps/Hz) | reward / episode | collisions |")
        print("|---|---|---|---|---|")
        rows = probe(args.eval_episodes, args.eval_seed_base, args.probe_refine)
        for name, speed, secrecy, reward, collisions in rows:
            print(f"| {name} | {speed} | {secrecy:.3f} | {reward:.1f} | {collisions:.2f} |")
        if args.csv:
            keys = ("policy", "eve_speed_m_s", "secrecy_rate", "reward", "collisions")
            write_csv(args.csv, [dict(zip(keys, row)) for row in rows])
        return
    folders = {(v, s): Path(args.out) / f"{folder_name(v)}_s{s}" for v in args.variants for s in args.seeds}
    specs = [RunSpec(f"{v} s{s}", config(v, args.episodes, s).to_dict(), str(f)) for (v, s), f in folders.items()]
    run_all(specs, jobs=args.jobs, progress=True)
    speed = {} if args.eve_speed is None else {"eve_mean_speed": args.eve_speed}
    swarm = config("plain", 1, 0).swarm_config().replace(**speed)
    laa = evaluate_deployment("laa", swarm, args.eval_episodes, seed_base=args.eval_seed_base)
    laa_secrecy = laa["secrecy_rate"]["mean"]
    header = "variant,seed,secrecy_rate,x_laa,energy_j,reward,collisions,out_of_area,wall_s"
    rows = [
        ("LAA", "", laa_secrecy, 1.0, laa["energy_j"]["mean"], laa["reward"]["mean"], laa["collisions"]["mean"])
        + (laa["out_of_area"]["mean"], float("nan"))
    ]
    for (v, s), folder in folders.items():
        run = load_run_config(folder)
        trained_env, agent, _ = load_trained(folder)
        if run.setting != "flat" and speed:
            raise SystemExit(f"--eve-speed evaluates the flat variants only; {v!r} is {run.setting}")
        env = trained_env if run.setting != "flat" else FlatSwarmEnv(run.evaluation_swarm_config().replace(**speed))
        agent.seed_evaluation()
        policy = evaluation_policy(agent, run)  # with the run's shield where it has one
        r = summarise(evaluate(env, policy, args.eval_episodes, args.eval_seed_base))
        wall = train_wall_time(folder)
        secrecy = r["secrecy_rate"]["mean"]
        rows.append(
            (v, s, secrecy, secrecy / laa_secrecy, r["energy_j"]["mean"], r["reward"]["mean"])
            + (r["collisions"]["mean"], r["out_of_area"]["mean"], wall)
        )
    print(
        "| variant | seed | secrecy (bps/Hz) | x LAA | energy (J) | reward / episode | collisions | out of area | wall (s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for v, s, sec, x, e, rew, col, out, wall in rows:
        print(f"| {v} | {s} | {sec:.3f} | {x:.2f} | {e:.0f} | {rew:.1f} | {col:.2f} | {out:.1f} | {wall:.0f} |")
    if args.plot:
        from train.plots import plot_curves

        labels = [f"{v} s{s}" for v, s in folders]
        for metric in ("secrecy_rate", "out_of_area"):
            plot_curves(list(folders.values()), metric, f"{args.plot}_{metric}.png", labels=labels, window=10)
    if args.csv:
        keys = header.split(",")
        write_csv(args.csv, [dict(zip(keys, row)) for row in rows])


if __name__ == "__main__":
    main()
