"""The climb: can GDMTD3's critic find the altitude that the one-slot planner and the hovering teacher never fly?

``python -m studies.altitude --run results/main [--band 2] [--gamma 0.97] [--teacher-altitude level] [--keep-altitude]
[--base-episodes 80] [--stages ...] [--out runs/altitude]`` (from the
repository's root, as ``studies/altitude.py`` imports ``studies/gap_to_causal.py``'s climb cost)

``studies/gap_to_causal.py`` measured where the main job's mission loses to the causal controller: a third of the gap
is altitude (the mission flies at about 103 m, the causal controller at 119 m under the 120 m ceiling).  The
end-fire demonstrator holds its lowest UAV's height, which the paper's start draws within a few metres of the floor,
so every clone of it hovers there; the slot planner is myopic, and one metre of climb costs ``W / P_hover`` = 0.118
reward at once and pays about 0.009 a slot after, so no one-slot score climbs; and a learner discounting at the
paper's gamma 0.9 values that metre at 0.09, under its cost: climbing pays only for gamma above about 0.92.  The
mission's network also places no null at heights it never visited (flown 7 m higher, its leak rises from 0.13 to 2.3
bps/Hz).  Stages, each its own run under ``--out`` (a finished one is reused):

- ``covered``: the mission's base (``RUN/clone_ctde_refined``) continued on refined flights, the teacher labelling,
  its episodes started at every height (``SwarmConfig.start_altitude_band``: the swarm drawn within ``--band`` m
  above a floor uniform in the altitude range), so the network learns the null at the heights a climb reaches;
- ``more``: the same continuation from the paper's start (no band), the band's control;
- ``hold``: the mission's lever on ``covered`` (no vertical reach, the paper's gamma), the control for the two
  changes below;
- ``climb``: the same with a one-sided vertical residual (0 to 1 m/s up, exploration on that channel) and
  ``--gamma``;
- ``climb_floored``: the same with every TD target floored at the episode's own discounted return
  (``agent.return_floor``: at gamma 0.97 the fresh critic is still far under the returns after the run's 4,000
  updates);
- ``climb_nstep``: the climb with ``--n-step`` targets (``agent.n_step``: that many slots of measured reward before
  the critic bootstraps);
- ``climb_free`` / ``climb_free_paper``: a vertical residual of +-1 m/s about the base's vote (:data:`FREE_CLIMB`),
  its cloning term off (``agent.bc_free_channels``: the anchor otherwise holds it), 20-step targets, at ``--gamma``
  and at the paper's 0.9; ``climb_free_clipped``: the first with the planner's plan kept inside the altitude range
  (``agent.plan_clip_vertical``); ``climb_gentle``: that with a fifth of the reach and a tenth of the exploration;
- ``control``: ``covered`` continued as DAgger on refined flights for ``--control-episodes`` (the issue's control);
  ``control_clipped`` the same with the clip.

``--teacher-altitude level`` trains ``covered`` on ``EndfireDemonstrator(altitude='level')`` (the line kept at the
swarm's mean altitude, never lowered), ``--vertical-label-weight`` weights its vertical vote's error, and
``--keep-altitude`` keeps the vertical vote out of the planner's refinement in every stage
(``agent.plan_refine_vertical=false``: the refinement otherwise ratchets the swarm down to the floor).  ``--stages``
trains only those named (``covered`` always).

Each is evaluated beside the main job's base and mission on ``--eval-episodes`` validation episodes (2_500_000_000 +
i), deployed as the mission is (refined 100 steps at 3e-3) and, with ``--unrefined``, with candidates only too; the
table gives the swarm centre's mean altitude after the forming slots.  ``--forced-climb RUN ...`` flies runs with
their centre made to climb to ``--target`` m (:func:`forced_climb`): does a network's null hold up there?
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from studies.gap_to_causal import climb_cost, fly_controller, fly_run
from studies.searched_chain import train_stage
from swarm_env.controllers.demonstrator import EndfireDemonstrator
from swarm_env.evaluation import FORMING_SLOTS, VALIDATION_SEED_BASE, evaluate_controller, summarise
from train.finetune import FORMATION_CHANNEL_SCALE, mission_config, refined_base_config
from train.logs import atomic_write_rows
from train.loop import load_run_config, load_trained
from train.main_job import MISSION_BASE_LOCKSTEP
from train.plots import train_wall_time

#: One UAV's channels with vertical reach: the mission's residual (no horizontal translation: the planner's) plus
#: a one-sided climb, ``shift = scale`` so the residual's vertical vote lies in [0, 2 scale] (1 m/s at 0.05).
CLIMB_SCALE = [0.0, 0.0, 0.05, *FORMATION_CHANNEL_SCALE[3:]]
#: Reward a slot per metre of altitude near the ceiling: the causal controller's secrecy under the 120 m ceiling
#: less under one at the mission's height, over the 15.3 m between (``studies/gap_to_causal.py``, 10 validation
#: episodes of the main job's mission, 2026-12-25).
ALTITUDE_GAIN_PER_M = 0.0092
CLIMB_SHIFT = [0.0, 0.0, 0.05] + [0.0] * (len(FORMATION_CHANNEL_SCALE) - 3)
#: The free climb's channels: a vertical residual of +-1 m/s about the base's vote (no bound at the base, where a
#: one-sided reach puts the anchored residual's tanh), its exploration 0.5 m/s, and its cloning term off
#: (``agent.bc_free_channels``): the Q term alone moves the swarm's altitude.
FREE_CLIMB = {
    "residual_scale": [0.0, 0.0, 0.1, *FORMATION_CHANNEL_SCALE[3:]],
    "noise_scale": [0.0, 0.0, 0.05, *FORMATION_CHANNEL_SCALE[3:]],
    "bc_free_channels": [2],
}
GENTLE_CLIMB = {
    **FREE_CLIMB,
    "residual_scale": [0.0, 0.0, 0.02, *FORMATION_CHANNEL_SCALE[3:]],
    "noise_scale": [0.0, 0.0, 0.005, *FORMATION_CHANNEL_SCALE[3:]],
}
#: The study's stages, in their training order (``covered`` is always trained: the others start from it).
STAGES = (
    "covered",
    "more",
    "hold",
    "climb",
    "climb_floored",
    "climb_nstep",
    "climb_free",
    "climb_free_paper",
    "climb_free_clipped",
    "climb_gentle",
    "control",
    "control_clipped",
)


def train(name: str, cfg, out: Path) -> float:
    """Train ``cfg`` into ``out / name`` unless finished there; the run's wall time in seconds."""
    return train_stage(name, dataclasses.replace(cfg, eval_episodes=0), out / name)


def evaluate(run: Path, episodes: int, seed_base: int, refine: bool) -> dict[str, float]:
    """Per-episode means of the run's deployed policy (refined as trained, or with candidates only), in lockstep."""
    cfg = load_run_config(run)
    if not refine:
        cfg = dataclasses.replace(cfg, agent={**cfg.agent, "plan_eval_refine_steps": 0})
    slots, altitude, _swarm = fly_run(run, episodes, seed_base, cfg)
    episode_reward = slots["team_reward"].sum(axis=0)
    return {
        "reward": round(float(episode_reward.mean()), 2),
        "reward_std": round(float(episode_reward.std()), 2),
        "secrecy_rate": round(float(slots["secrecy_rate"].mean()), 4),
        "leak": round(float((slots["rate_bs"] - slots["secrecy_rate"]).mean()), 4),
        "energy_j": round(float(slots["energy_j"].mean()), 1),
        "collisions": round(float(slots["collisions"].sum(axis=0).mean()), 2),
        "out_of_area": round(float(slots["out_of_area"].sum(axis=0).mean()), 2),
        "penalty": round(float(slots["penalty"].sum(axis=0).mean()), 2),
        "altitude_m": round(float(np.mean(altitude[FORMING_SLOTS:])), 2),
    }


def forced_climb(run: Path, target_m: float, rate_m: float, episodes: int, seed_base: int) -> dict[str, float]:
    """The run's deployed policy with the swarm's vertical vote raised, while its centre is below ``target_m``, so that
    it climbs there at up to ``rate_m`` m a slot, and its own votes after (``target_m`` 0: as flown): per-episode
    reward, per-slot secrecy, the BS link, the leak (``rate_bs - secrecy_rate``) in the climbing slots and in the
    rest after the forming slots, energy, out-of-area events and the mean altitude after the forming slots.  Whether
    the network's null survives the heights a climb reaches."""
    climbing: list[np.ndarray] = []

    def steer(action: np.ndarray, positions: np.ndarray, swarm) -> np.ndarray:
        up = np.clip(target_m - positions[..., 2].mean(axis=-1), 0.0, rate_m)
        climbing.append(up > 1e-3)
        if target_m > 0.0:  # 0: as flown
            vote = (up / (swarm.max_speed_vertical * swarm.slot_duration))[:, None]
            action[..., 2] = np.where(up[:, None] > 0.0, np.maximum(action[..., 2], vote), action[..., 2])
        return action

    slots, altitude, _swarm = fly_run(run, episodes, seed_base, steer=steer)
    leak, climbing = slots["rate_bs"] - slots["secrecy_rate"], np.array(climbing)
    held = ~climbing
    held[:FORMING_SLOTS] = False
    return {
        "reward": round(float(slots["team_reward"].sum(axis=0).mean()), 2),
        "secrecy_rate": round(float(slots["secrecy_rate"].mean()), 4),
        "rate_bs": round(float(slots["rate_bs"].mean()), 4),
        "leak_climbing": round(float(leak[climbing].mean()), 4) if climbing.any() else float("nan"),
        "leak_held": round(float(leak[held].mean()), 4),
        "energy_j": round(float(slots["energy_j"].mean()), 1),
        "out_of_area": round(float(slots["out_of_area"].sum(axis=0).mean()), 2),
        "altitude_m": round(float(np.mean(altitude[FORMING_SLOTS:])), 2),
    }


def teacher_at_height(swarm, top_m: float, episodes: int, seed_base: int) -> dict[str, float]:
    """The end-fire teacher with its line under a ceiling lowered to ``top_m`` m (``altitude='ceiling'`` with the
    area's top there, so the line's centre sits as high as it fits under it): per-episode reward, and per slot after
    the forming slots the centre's altitude, the BS link and the leak, with the forming slots' leak beside.  What
    altitude is worth to the teacher itself, its null held at every height."""
    swarm = swarm.replace(action_mode="formation")

    def make_teacher() -> EndfireDemonstrator:
        teacher = EndfireDemonstrator(swarm, altitude="ceiling")
        teacher.high[2] = top_m
        return teacher

    slots, altitude = fly_controller(swarm, make_teacher, episodes, seed_base)
    leak = slots["rate_bs"] - slots["secrecy_rate"]
    return {
        "top_m": top_m,
        "reward": round(float(slots["team_reward"].sum(axis=0).mean()), 2),
        "altitude_m": round(float(np.mean(altitude[FORMING_SLOTS:])), 2),
        "rate_bs": round(float(np.mean(slots["rate_bs"][FORMING_SLOTS:])), 4),
        "leak_after_forming": round(float(np.mean(leak[FORMING_SLOTS:])), 4),
        "leak_forming": round(float(np.mean(leak[:FORMING_SLOTS])), 4),
    }


def altitude_trace(run: Path, episodes: int, seed_base: int, slots=(0, 1, 2, 4, 9, 19, 49, 99)) -> dict[str, list]:
    """The swarm centre's mean altitude (m) over ``episodes`` episodes after each of ``slots``, the run deployed
    refined as trained and with candidates only: does the refinement move the swarm's height?"""
    cfg = load_run_config(run)
    trace = {}
    for refine in (True, False):
        c = cfg if refine else dataclasses.replace(cfg, agent={**cfg.agent, "plan_eval_refine_steps": 0})
        _slots, altitude, _swarm = fly_run(run, episodes, seed_base, c)
        trace["refined" if refine else "candidates only"] = np.round(altitude[list(slots)].mean(axis=1), 2).tolist()
    return trace


def critic_climb_value(run: Path, climb_mps: float = 0.5, rows: int = 2048) -> dict[str, float]:
    """What a ctde run's critic says a climb is worth: the mean change of Q1 when every UAV's vertical vote in its
    policy's action rises by ``climb_mps`` m/s, over ``rows`` states of its replay buffer, and its mean Q there.
    Measured against the value a climb has: ``climb_mps`` metres cost :func:`studies.gap_to_causal.climb_cost`
    each once and pay :data:`ALTITUDE_GAIN_PER_M` a slot from then on, ``/ (1 - gamma)``."""
    cfg = load_run_config(run)
    _env, agent, _ = load_trained(run, cfg)
    if not hasattr(agent, "critic") or len(agent.buffer) == 0:
        raise SystemExit(f"{run}: no critic with a saved replay buffer")
    swarm = cfg.swarm_config()
    state, obs = agent._unpack(agent.buffer.sample(rows)["obs"])
    k, a_dim = agent.num_agents, agent.act_dim
    step = climb_mps / swarm.max_speed_vertical
    with torch.no_grad():
        pi = agent.actors(obs)
        q0 = agent.critic.q1(state, pi.reshape(len(state), k * a_dim))
        up = pi.clone()
        up[..., 2] = (up[..., 2] + step).clamp(-1.0, 1.0)
        q1 = agent.critic.q1(state, up.reshape(len(state), k * a_dim))
    gamma = agent.cfg.gamma
    worth = climb_mps * (ALTITUDE_GAIN_PER_M / (1.0 - gamma) - climb_cost(swarm))
    return {"q_mean": float(q0.mean()), "critic_dq": float((q1 - q0).mean()), "worth": worth, "gamma": gamma}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", default="results/main", help="a finished make run folder (its mission and base)")
    p.add_argument("--out", default="runs/altitude")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--band", type=float, default=2.0, help="m: the covered base's start band")
    p.add_argument(
        "--teacher-altitude",
        choices=("hold", "level"),
        default="hold",
        help="the covered base's teacher: EndfireDemonstrator(altitude=...); 'level' never lowers the line",
    )
    p.add_argument(
        "--keep-altitude",
        action="store_true",
        help="the planner's refinement never moves the vertical vote (agent.plan_refine_vertical=false), every stage",
    )
    p.add_argument("--stages", nargs="+", choices=STAGES, default=list(STAGES), help="the stages to train")
    p.add_argument("--base-episodes", type=int, default=40)
    p.add_argument(
        "--vertical-label-weight",
        type=float,
        default=1.0,
        help="the covered base's DAgger weight on the vertical vote's squared error (agent.label_weights; 1: none)",
    )
    p.add_argument("--episodes", type=int, default=40, help="the GDMTD3 levers' episodes")
    p.add_argument("--control-episodes", type=int, default=20)
    p.add_argument("--gamma", type=float, default=0.97)
    p.add_argument("--n-step", type=int, default=20, help="the climb_nstep lever's n-step target")
    p.add_argument("--evaluate", nargs="+", help="evaluate these runs only (names as in the table)")
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--seed-base", type=int, default=VALIDATION_SEED_BASE)
    p.add_argument("--unrefined", action="store_true", help="also evaluate every run with candidates only")
    p.add_argument("--csv", default="altitude.csv", help="the table's name in --out")
    p.add_argument(
        "--forced-climb",
        nargs="+",
        metavar="RUN",
        help="fly these runs with their centre made to climb to --target at --rate (and each as it flies) and stop",
    )
    p.add_argument("--teacher-heights", nargs="+", type=float, metavar="TOP", help="the teacher under these tops, m")
    p.add_argument("--trace", nargs="+", metavar="RUN", help="these runs' altitude by slot, refined and not, and stop")
    p.add_argument("--target", type=float, default=110.0, help="m: --forced-climb's altitude")
    p.add_argument("--rate", type=float, default=0.5, help="m a slot: --forced-climb's climb")
    args = p.parse_args()
    if args.teacher_heights or args.trace:
        swarm = load_run_config(Path(args.run) / "clone_ctde_refined").evaluation_swarm_config()
        for top in args.teacher_heights or ():
            print({"teacher": "ceiling", **teacher_at_height(swarm, top, args.eval_episodes, args.seed_base)})
        torch.set_num_threads(1)
        for folder in args.trace or ():
            print({"run": folder, **altitude_trace(Path(folder), args.eval_episodes, args.seed_base)}, flush=True)
        return
    if args.forced_climb:
        torch.set_num_threads(1)
        for folder in args.forced_climb:
            for target in (0.0, args.target):
                row = forced_climb(Path(folder), target, args.rate, args.eval_episodes, args.seed_base)
                print({"run": folder, "target_m": target or "as flown", **row}, flush=True)
        # the teacher itself at its own height and at the ceiling (its option altitude='ceiling')
        swarm = load_run_config(Path(args.forced_climb[0])).evaluation_swarm_config()
        for altitude in ("hold", "ceiling"):
            teacher = EndfireDemonstrator(swarm, altitude=altitude)
            s = summarise(evaluate_controller(swarm, teacher, args.eval_episodes, args.seed_base, "formation"))
            print({"teacher": altitude, **{k: round(v["mean"], 3) for k, v in s.items()}}, flush=True)
        return
    run, out = Path(args.run), Path(args.out)
    start = run / "clone_ctde_refined"
    if not (start / "config.json").exists():
        p.error(f"--run {args.run}: no finished mission base (clone_ctde_refined); run make run first")
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)

    covered = refined_base_config(str(start), args.base_episodes, args.seed, lockstep=MISSION_BASE_LOCKSTEP)
    teacher = dict(covered.demonstrator)  # 'hold' is the teacher's default: the config stays the one measured
    if args.teacher_altitude != "hold":
        teacher["altitude"] = args.teacher_altitude
    covered = dataclasses.replace(covered, env={**covered.env, "start_altitude_band": args.band}, demonstrator=teacher)
    kept = {"plan_refine_vertical": False} if args.keep_altitude else {}
    covered = dataclasses.replace(covered, agent={**covered.agent, **kept})
    if args.vertical_label_weight != 1.0:
        weights = [1.0] * len(FORMATION_CHANNEL_SCALE)
        weights[2] = args.vertical_label_weight
        covered = dataclasses.replace(covered, agent={**covered.agent, "label_weights": weights})
    walls = {"covered": train("covered", covered, out)}
    climb = {"residual_scale": CLIMB_SCALE, "residual_shift": CLIMB_SHIFT, "noise_scale": CLIMB_SCALE}
    climb["gamma"] = args.gamma
    climb.update(kept)
    free = {"gamma": args.gamma, "n_step": args.n_step, **kept}
    clipped = {**free, "plan_clip_vertical": True}  # the plan kept inside the altitude range
    levers = {  # the GDMTD3 levers on covered: their agent options over the mission's lever
        "hold": kept,
        "climb": climb,
        "climb_floored": {**climb, "return_floor": True},
        "climb_nstep": {**climb, "n_step": args.n_step},
        "climb_free": {**FREE_CLIMB, **free},
        "climb_free_paper": {**FREE_CLIMB, "n_step": args.n_step, **kept},
        "climb_free_clipped": {**FREE_CLIMB, **clipped},
        "climb_gentle": {**GENTLE_CLIMB, **clipped},
    }

    def stage_config(name: str):
        if name == "more":  # the band's own control: the same 40 refined episodes from the paper's start
            return refined_base_config(str(start), args.base_episodes, args.seed, lockstep=MISSION_BASE_LOCKSTEP)
        if name.startswith("control"):
            control = refined_base_config(str(out / "covered"), args.control_episodes, args.seed)
            clip = {"plan_clip_vertical": True} if name == "control_clipped" else {}
            return dataclasses.replace(control, agent={**control.agent, **clip})
        return mission_config(str(out / "covered"), args.episodes, args.seed, agent=levers[name])

    for name in STAGES[1:]:
        if name in args.stages and (not name.startswith("control") or args.control_episodes > 0):
            walls[name] = train(name, stage_config(name), out)

    for name in [n for n in STAGES if n.startswith(("hold", "climb"))]:
        if name in walls:
            print({"critic": name, **critic_climb_value(out / name)}, flush=True)
    runs = {"main job's base": start, "main job's mission": run / "mission"}
    runs.update({name: out / name for name in walls})
    for name in STAGES:  # a stage finished by an earlier call is evaluated too, with its own wall time
        if name not in walls and (out / name / "progress.csv").exists() and args.evaluate and name in args.evaluate:
            runs[name] = out / name
            walls[name] = train_wall_time(out / name)
    runs = {name: folder for name, folder in runs.items() if args.evaluate is None or name in args.evaluate}
    rows = []
    for refine in (True, False) if args.unrefined else (True,):
        for name, folder in runs.items():
            t0 = time.time()
            row = {"policy": name, "refined": refine, **evaluate(folder, args.eval_episodes, args.seed_base, refine)}
            rows.append({**row, "train_s": round(walls.get(name, float("nan")), 1)})
            print({**rows[-1], "eval_s": round(time.time() - t0, 1)}, flush=True)
            atomic_write_rows(out / args.csv, rows)


if __name__ == "__main__":
    main()
