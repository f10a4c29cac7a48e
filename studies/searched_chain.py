"""From no demonstrator to GDMTD3 with a centralised critic: the mission's chain on a teacher found by search.

The main job's mission chain (:mod:`train.main_job`: a ctde DAgger clone, it continued through the slot planner,
that on refined flights, then GDMTD3 with a centralised critic as a bounded residual on that base) starts from the
end-fire demonstrator, a design.  This study starts the same chain, stage for stage and option for option, from a
parameter set that ``studies/template_search.py`` found from the team reward alone (``--search DIR``: its
``theta.json``; ``TrainConfig.teacher='template'``, :class:`swarm_env.controllers.template.TemplateController`), so
nothing in it was designed beyond the policy class: the cross-entropy method over a line in the eavesdropper's
frame, then imitation, planning and GDMTD3 on the paper's reward.

Stages, each trained in its own run folder under ``--out`` (a finished one is reused):

- ``clone``: :func:`train.main_job.clone_config` with the template as its teacher, ``--clone-episodes``;
- ``planned``: ``dagger: slot planner`` from it, ``--planned-episodes`` (:func:`train.finetune.lever_config`);
- ``refined``: :func:`train.finetune.refined_base_config` from that, ``--base-episodes``;
- ``mission``: :func:`train.finetune.mission_config` from that, ``--episodes`` (its demonstrations the template's);
  ``--mission-set KEY=VALUE --mission-dir NAME`` trains a variant of it into its own folder instead;
- ``control`` (with ``--control-episodes N``): the issue's control for the mission, the refined base continued as
  DAgger on refined flights (:func:`train.finetune.refined_base_config` from ``refined``) for ``N`` episodes, about
  the mission's wall time.

Every stage is evaluated on ``--eval-episodes`` episodes from ``--eval-seed-base`` (validation by default) beside
the template flown as a controller, LAA and the end-fire demonstrator (for reference only: it teaches nothing
here), into ``OUT/searched_chain.csv`` (``--csv``; rewritten atomically after each row).

Run: ``python studies/template_search.py --policy her_line --iterations 200 --seed N --out runs/ts_sN`` first, then
``python studies/searched_chain.py --search runs/ts_sN --seed N --out runs/searched_sN``; unseen episodes of the
trained chain: add ``--eval-episodes 12 --eval-seed-base 4000000000 --csv searched_chain_unseen.csv``; the curves:
``--plot runs/searched_s0 runs/searched_s1 runs/searched_s2 --out curves.png``; how much of a mission's residual sits
on the diffusion chain's clamp: ``--saturation runs/searched_s0/mission ...``; mission variants against each other:
``--plot runs/searched_s0 ... --plot-missions mission mission_tanh --out missions.png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import torch

from swarm_env.controllers.demonstrator import EndfireDemonstrator
from swarm_env.controllers.template import POLICIES, TemplateController
from swarm_env.evaluation import VALIDATION_SEED_BASE, evaluate_controller
from train.evaluate import evaluate_deployment, summarise
from train.finetune import lever_config, mission_config, refined_base_config
from train.logs import atomic_write_rows
from train.loop import evaluate_trained, load_trained
from train.main_job import clone_config
from train.plots import figure, read_progress, smooth, train_wall_time
from train.runner import RunSpec, is_finished, run_one

FIELDS = ("secrecy_rate", "energy_j", "reward", "collisions", "out_of_area")
STAGES = ("clone", "planned", "refined", "mission")


def stage_config(stage: str, base_dir: Path | None, args, theta: list[float]):
    """The ``TrainConfig`` of ``stage`` (:data:`STAGES`), built once its base (the stage before) has trained."""
    if stage == "clone":
        cfg = clone_config(args.clone_episodes, args.seed)
        demonstrator = {"theta": theta, "policy": args.policy, "shuttle": args.shuttle}
        return dataclasses.replace(cfg, teacher="template", demonstrator=demonstrator, eval_every=0, eval_episodes=0)
    if stage == "planned":
        cfg = lever_config("dagger: slot planner", str(base_dir), args.planned_episodes, args.seed)
    elif stage == "refined":
        cfg = refined_base_config(str(base_dir), args.base_episodes, args.seed)
    else:
        cfg = mission_config(str(base_dir), args.episodes, args.seed, agent=dict(args.mission_set))
    return dataclasses.replace(cfg, eval_episodes=0)  # this study evaluates every stage itself


def train_stage(name: str, cfg, run_dir: Path) -> float:
    """Train ``cfg`` into ``run_dir`` unless a finished run of that config is there (:func:`train.runner.is_finished`);
    prints and returns the run's training wall time in seconds (its ``progress.csv``)."""
    spec = RunSpec(name, cfg.to_dict(), str(run_dir))
    if not is_finished(spec):
        result = run_one(*dataclasses.astuple(spec), 1)
        if result.status != "done":
            raise SystemExit(f"{name} failed: {result.error}")
    wall = train_wall_time(run_dir)
    print(f"{name}: trained ({wall:.0f} s)", flush=True)
    return wall


def _row(name: str, s: dict, laa: float, wall: float | str = "") -> dict:
    """A table row from a :func:`train.evaluate.summarise` summary ``s``."""
    row = {"policy": name, **{k: round(s[k]["mean"], 4) for k in FIELDS}}
    row["secrecy_std"] = round(s["secrecy_rate"]["std"], 4)
    return {**row, "x_laa": round(row["secrecy_rate"] / laa, 3), "train_s": wall}


def plot(outs: list[str], png: str, stages: tuple[str, ...] = STAGES) -> None:
    """Each chain's training curves, its ``stages`` (folders under each of ``outs``) end to end: the env's team reward
    per slot of every training episode (smoothed over 10) and, in the mission, the critic's per-slot return of its own
    action (``q_policy`` times 1 - gamma), so a gain the model sees and the env does not shows up."""
    from train.loop import load_run_config

    fig = figure(8.0, 4.0)
    ax = fig.add_subplot(1, 1, 1)
    for i, out in enumerate(outs):
        start = 0
        for stage in stages:
            progress, cfg = read_progress(Path(out) / stage), load_run_config(Path(out) / stage)
            episodes = start + np.asarray(progress["episode"], dtype=float)
            env_reward = np.asarray(progress["reward"], dtype=float) / cfg.swarm_config().episode_length
            ax.plot(
                episodes,
                smooth(env_reward, 10),
                color=f"C{i}",
                lw=1.0,
                label=f"{out} (env)" if stage == stages[0] else None,
            )
            q = np.asarray(progress.get("q_policy", []), dtype=float)
            if q.size and np.isfinite(q).any():
                gamma = cfg.agent.get("gamma", 0.99)
                ax.plot(episodes, q * (1.0 - gamma), color=f"C{i}", ls="--", lw=0.8, label=f"{out} (critic)")
            if i == 0:
                ax.axvline(start, color="0.7", lw=0.6)
                ax.text(start + 2, 0.94, stage, transform=ax.get_xaxis_transform(), fontsize=7, color="0.4")
            start = episodes[-1]
    ax.set_xlabel("training episode (the chain's stages end to end)")
    ax.set_ylabel("team reward per slot")
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(png, dpi=110)


def plot_missions(outs: list[str], missions: list[str], png: str) -> None:
    """The mission's variants side by side, a panel each (its folder in every chain of ``outs``, a line per chain):
    the env's team reward per slot of every training episode (smoothed over 5, solid) against the critic's per-slot
    return of its own action (dashed), the figure the issue asks of a lever against its control."""
    from train.loop import load_run_config

    fig = figure(3.6 * len(missions), 3.4)
    axes = [fig.add_subplot(1, len(missions), j + 1) for j in range(len(missions))]
    for ax, mission in zip(axes, missions):
        for i, out in enumerate(outs):
            run = Path(out) / mission
            progress, cfg = read_progress(run), load_run_config(run)
            episodes = np.asarray(progress["episode"], dtype=float)
            env_reward = np.asarray(progress["reward"], dtype=float) / cfg.swarm_config().episode_length
            ax.plot(episodes, smooth(env_reward, 5), color=f"C{i}", lw=1.0, label=f"{Path(out).name} (env)")
            q = np.asarray(progress.get("q_policy", []), dtype=float)
            if q.size and np.isfinite(q).any():
                ax.plot(episodes, q * (1.0 - cfg.agent.get("gamma", 0.99)), color=f"C{i}", ls="--", lw=0.8)
        ax.set_title(mission, fontsize=8)
        ax.set_xlabel("training episode")
        ax.set_ylim(2.0, 8.0)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("team reward per slot (env solid, critic dashed)")
    axes[0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(png, dpi=110)


def residual_saturation(run_dir: Path, slots: int = 30, seed: int = VALIDATION_SEED_BASE) -> dict[str, float]:
    """How much of a residual GDMTD3 actor sits on its clamp: over the UAVs' observations of ``slots`` slots of one
    episode (seed ``seed``) flown by the run's deployed policy, the fraction of the residual's output channels with
    reach (``scale`` > 0), read inside that policy's own pass, at the diffusion chain's bound (|r| > 0.999), where
    its gradient (Q's and the cloning term's alike) is zero (:class:`agents.diffusion.DiffusionActor`), the fraction
    within 1 % of it (|r| > 0.99: a tanh output, ``diffusion_output="tanh"``, at its x0 bound is 0.995) and the mean
    |r|."""
    env, agent, _ = load_trained(run_dir)
    nets = [net for net in agent.actors.nets if hasattr(net, "residual")]
    if not nets:
        raise SystemExit(f"{run_dir}: not a residual actor")
    outputs: list[torch.Tensor] = []
    # the residual's own output, read where the actor computes it (its input layout is the actor's business)
    hooks = [
        net.residual.register_forward_hook(lambda _m, _i, out, net=net: outputs.append(out[:, net.scale > 0]))
        for net in nets
    ]
    obs, _ = env.reset(seed=seed)
    try:
        for _ in range(slots):
            action = agent.act(obs, explore=False)  # the deployed policy's own pass (the hooks record it)
            obs, *_ = env.step(action)
    finally:
        for hook in hooks:
            hook.remove()
    r = torch.cat(outputs)
    return {
        "saturated": float((r.abs() > 0.999).float().mean()),
        "near_bound": float((r.abs() > 0.99).float().mean()),
        "mean_abs": float(r.abs().mean()),
    }


def agent_override(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` (a JSON value) as ``(key, value)``: an agent option of a mission variant on the command line."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"an agent option takes KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"agent option {key}: {value!r} is not a JSON value ({exc})") from None


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--plot", nargs="+", help="draw these finished chains' curves into --out (a .png) and stop")
    p.add_argument(
        "--plot-missions",
        nargs="+",
        metavar="FOLDER",
        help="with --plot: these mission folders of the chains side by side (env against critic) instead",
    )
    p.add_argument("--saturation", nargs="+", help="print these residual GDMTD3 runs' clamp saturation and stop")
    p.add_argument("--search", help="a finished studies/template_search.py --out folder")
    p.add_argument("--policy", choices=POLICIES, default="her_line", help="the class it searched")
    p.add_argument("--shuttle", action="store_true", help="it searched with --shuttle")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--clone-episodes", type=int, default=200)
    p.add_argument("--planned-episodes", type=int, default=200)
    p.add_argument("--base-episodes", type=int, default=40)
    p.add_argument("--episodes", type=int, default=40, help="the mission's (GDMTD3's) episodes")
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--eval-seed-base", type=int, default=VALIDATION_SEED_BASE)
    p.add_argument("--out", default="runs/searched_chain")
    p.add_argument("--csv", default="searched_chain.csv", help="the table's name in --out")
    p.add_argument(
        "--mission-set",
        type=agent_override,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help='an agent option of the mission (JSON value), e.g. actor_objective="min"; repeatable',
    )
    p.add_argument("--mission-dir", default="mission", help="the mission's folder in --out (a variant's own)")
    p.add_argument(
        "--control-episodes",
        type=int,
        default=0,
        help="> 0: also train and evaluate the control, the refined base continued this many episodes as DAgger",
    )
    args = p.parse_args()
    if args.plot:
        if args.plot_missions:
            plot_missions(args.plot, args.plot_missions, args.out)
        else:
            plot(args.plot, args.out)
        return
    if args.saturation:
        for run in args.saturation:
            print({"run": run, **residual_saturation(Path(run))}, flush=True)
        return
    if args.search is None:
        p.error("--search DIR is required (a finished studies/template_search.py --out folder)")
    theta_path = Path(args.search) / "theta.json"
    if not theta_path.exists():
        p.error(f"--search {args.search}: no theta.json (run studies/template_search.py --out {args.search} first)")
    theta = [float(x) for x in json.loads(theta_path.read_text())]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)

    walls: dict[str, float] = {}
    base = None
    for stage in STAGES:
        run_dir = out / (args.mission_dir if stage == "mission" else stage)
        cfg = stage_config(stage, base, args, theta)
        walls[stage] = train_stage(stage, cfg, run_dir)
        if stage == "refined":
            refined = run_dir
        base = run_dir
    stages = [(stage, args.mission_dir if stage == "mission" else stage) for stage in STAGES]
    if args.control_episodes > 0:
        cfg = dataclasses.replace(refined_base_config(str(refined), args.control_episodes, args.seed), eval_episodes=0)
        walls["control"] = train_stage("control", cfg, out / "control")
        stages.append(("control", "control"))

    swarm = cfg.swarm_config()
    n, seeds = args.eval_episodes, args.eval_seed_base
    laa_summary = evaluate_deployment("laa", swarm, n, seed_base=seeds)
    laa = laa_summary["secrecy_rate"]["mean"]
    rows = [
        _row("LAA", laa_summary, laa),
        _row(
            "the searched template (teacher)",
            summarise(
                evaluate_controller(
                    swarm, TemplateController(swarm, theta, args.policy, args.shuttle), n, seeds, "formation"
                )
            ),
            laa,
        ),
        _row(
            "end-fire demonstrator (reference; teaches nothing here)",
            summarise(evaluate_controller(swarm, EndfireDemonstrator(swarm), n, seeds, "formation")),
            laa,
        ),
    ]
    for stage, folder in stages:
        start = time.time()
        rows.append(_row(folder, summarise(evaluate_trained(out / folder, n, seeds)), laa, round(walls[stage], 1)))
        print({**rows[-1], "eval_s": round(time.time() - start, 1)}, flush=True)
        atomic_write_rows(out / args.csv, rows)


if __name__ == "__main__":
    main()
