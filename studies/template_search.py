"""From scratch without a critic: the cross-entropy method over formation templates, from the team reward alone.

Issue 25's from-scratch learners (``studies/from_scratch.py``) end at a third of LAA, the level of holding the
random start; their stage that fails is the critic and the actor's step on it.  This study asks what a search
that reads only the env's returns finds in three small policy classes of the formation mode, with no demonstrator:

- ``constant``: one action for every slot, ``clip(theta)`` (K x 11 numbers: a vote for the swarm's velocity, the
  coarse offsets from the centre, the phases at the eavesdropper, the weights; the fine channel zero);
- ``her_frame``: the swarm flies to an anchor (3 numbers, inside the area) and holds a template of K offsets
  (3K numbers, m) in the eavesdropper's frame: along the unit direction from the centre to her, across it
  horizontally, and the third axis, so the template turns with her; each UAV's phase at her (K numbers) and its
  weight (K numbers) are constants.  The action is the formation mode's encoding of that move
  (:func:`swarm_env.slot.formation_actions`), then the constant phases and weights;
- ``her_line``: ``her_frame`` with the template a line along the first axis (K - 1 numbers: the gaps between
  neighbours, each at least D_min + :data:`LINE_CLEARANCE_M`; UAV k at place k): the array theory's end-fire
  prior, without its spacings, order, phases or weights.

``--shuttle`` adds a stride (3 numbers, m): the centre flies to whichever end of the track from the anchor to the
anchor plus the stride is farther from it (a shuttle: the rotor's level-flight power is least near 10 m/s, 125 W
against 166 W hovering, so cruising can pay on both objectives).  Every formation is kept :data:`WALL_MARGIN_M`
inside the area.

``--learner gdmtd3`` searches the same class with the paper's learner instead: a one-step problem whose action is
the parameter set (``THETA_SCALE`` times a GDMTD3 action in [-1, 1], the state a constant), whose reward is the
episode's team reward per slot, with the same number of episodes per iteration and iterations as the CEM
(``--population`` actions of ``--episodes-per-sample`` episodes each, every action an exploring one; uniform random
actions for the first ``--warm-up`` rows; one update per row); the deterministic action is evaluated.
``--self-imitation N`` adds TD3+BC's cloning term (weight ``--bc-weight``) whose demonstrations are the N best rows
the learner has flown so far (self-imitation, Oh et al. 2018), replaced every iteration
(:meth:`agents.base.OffPolicyAgent.replace_demonstrations`); ``--no-q`` keeps the cloning term alone (the Q term's
worth, by its absence).  ``--warm-up-std S`` draws the warm-up's rows from the CEM's first population (``N(0, S^2)``
in parameter units) instead of uniformly over the box; ``--diffusion-output`` is the chain's bound
(:data:`agents.diffusion.OUTPUTS`).

The method (Rubinstein; Szita and Lorincz 2006): a Gaussian over the parameters, ``--population`` samples per
iteration, each flown on the same ``--episodes-per-sample`` training episodes (common random numbers, fresh seeds
every iteration from ``TRAIN_SEED_BASE``), the best ``--elite`` fraction refits the mean and the standard deviation
(plus ``--extra-std`` decaying to 0, against early collapse).  The mean is evaluated on ``--eval-episodes``
validation episodes every ``--eval-every`` iterations, atomically rewritten to ``OUT/template_search.csv``;
``OUT/theta.json`` holds the last mean.

Run: ``python studies/template_search.py --policy her_line [--shuttle] --iterations 200 --seed 0 --out
runs/template_search``; the paper's learner with self-imitation: ``--learner gdmtd3 --self-imitation 64``
(with ``--iterations 0`` it evaluates the finished run's mean: ``--eval-seed-base 4000000000`` for unseen episodes;
``--plan C [--refine N --refine-lr LR]`` also flies it through :class:`agents.planner.SlotPlanner`, C translations
on the slot's reward model and N Adam steps of refinement, the episodes in lockstep: a swarm from the reward alone
and the paper's model, with no demonstrator).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from agents.diffusion import OUTPUTS
from agents.planner import PlannedPolicy, SlotPlanner, SlotPlannerConfig
from swarm_env.config import SwarmConfig
from swarm_env.controllers.template import POLICIES, TemplateController, parameter_count, template_actions
from swarm_env.evaluation import VALIDATION_SEED_BASE, evaluate_batched, evaluate_controller
from swarm_env.vector import SwarmVectorEnv
from train.evaluate import evaluate_deployment
from train.logs import atomic_write_rows, atomic_write_text
from train.main_job import recipe_config

TRAIN_SEED_BASE = 900_000_000  # none of the loop's, the other studies', the evaluation or the validation seeds
#: a GDMTD3 action in [-1, 1] maps to the parameters ``THETA_SCALE * a`` (tanh and softplus saturate beyond 3).
THETA_SCALE = 3.0
EVAL_KEYS = ("secrecy_rate", "energy_j", "reward", "collisions", "out_of_area")


def fly(policy: str, thetas: np.ndarray, seeds: list[int], cfg: SwarmConfig, shuttle: bool = False) -> np.ndarray:
    """The team reward of every parameter set (rows of ``thetas (N, P)``) summed over one episode each on
    ``seeds`` (one per row)."""
    env = SwarmVectorEnv(cfg, num_envs=len(seeds))
    env.reset(seed=seeds)
    total = np.zeros(len(seeds))
    for _ in range(cfg.episode_length):
        sim = env.sim
        a = template_actions(policy, thetas, sim.positions, sim.eve_positions(), cfg, shuttle)
        _, r, _, _, _ = env.step(a.reshape(len(seeds), -1).astype(np.float32))
        total += r
    return total


def evaluate_theta(
    policy: str, theta: np.ndarray, cfg: SwarmConfig, episodes: int, seed_base: int, shuttle: bool = False
) -> dict:
    results = evaluate_controller(
        cfg, TemplateController(cfg, theta, policy, shuttle), episodes, seed_base, "formation"
    )
    return {key: float(np.mean([r[key] for r in results])) for key in EVAL_KEYS}


def evaluate_planned(
    policy: str,
    theta: np.ndarray,
    cfg: SwarmConfig,
    episodes: int,
    seed_base: int,
    planner: SlotPlannerConfig,
    shuttle: bool = False,
) -> dict:
    """:func:`evaluate_theta` with the template's action planned by ``planner`` on the reward model (the
    episodes in lockstep: one planner call a slot)."""
    template = TemplateController(cfg, theta, policy, shuttle)
    planned = PlannedPolicy(template.act_on_states, SlotPlanner(cfg, planner))
    results = evaluate_batched(SwarmVectorEnv(cfg, num_envs=episodes), planned, seed_base)
    return {key: float(np.mean([r[key] for r in results])) for key in EVAL_KEYS}


def plot(runs: list[str], out_png: str) -> None:
    """Each run's validation secrecy rate (its parameters, every ``--eval-every`` iterations) against the
    iteration, beside LAA's on the same validation episodes; where the runs are GDMTD3's, a second panel puts the
    critic's Q of the policy's action (the model's return, per slot) beside the team reward per slot that the same
    action earned on the validation episodes (the env's), so a gain the env does not see shows."""
    import csv

    from train.plots import figure

    tables = {}
    for run in runs:
        with open(Path(run) / "template_search.csv") as f:
            tables[Path(run).name] = list(csv.DictReader(f))
    critics = [n for n, rows in tables.items() if any(r.get("q_policy") not in (None, "", "nan") for r in rows)]
    fig = figure(6.5 if not critics else 11.0, 3.6)
    ax = fig.add_subplot(1, 2 if critics else 1, 1)
    for name, rows in tables.items():
        rows = [r for r in rows if r["secrecy_rate"] != ""]
        ax.plot([int(r["iteration"]) for r in rows], [float(r["secrecy_rate"]) for r in rows], marker=".", label=name)
    laa = evaluate_deployment("laa", recipe_config(1).swarm_config(), 10, seed_base=VALIDATION_SEED_BASE)
    laa = laa["secrecy_rate"]["mean"]
    ax.axhline(laa, color="k", ls="--", lw=0.8, label=f"LAA ({laa:.3f})")
    ax.set_xlabel("iteration (64 training episodes each)")
    ax.set_ylabel("secrecy rate, bps/Hz (validation)")
    ax.legend(fontsize=7)
    if critics:
        ax = fig.add_subplot(1, 2, 2)
        episode_length = recipe_config(1).swarm_config().episode_length
        for i, name in enumerate(critics):
            rows = [r for r in tables[name] if r["q_policy"] not in ("", "nan")]
            ax.plot([int(r["iteration"]) for r in rows], [float(r["q_policy"]) for r in rows], color=f"C{i}", lw=0.8)
            rows = [r for r in rows if r["reward"] != ""]  # the same action flown on the validation episodes
            ax.plot(
                [int(r["iteration"]) for r in rows],
                [float(r["reward"]) / episode_length for r in rows],
                color=f"C{i}",
                ls="",
                marker="o",
                ms=3,
                label=name,
            )
        ax.set_xlabel("iteration (lines: the critic's Q of the action; dots: the env's, validation)")
        ax.set_ylabel("team reward per slot")
        ax.legend(fontsize=6)
    fig.savefig(out_png, dpi=110, bbox_inches="tight")


def _training_seeds(args, it: int) -> list[int]:
    """Iteration ``it``'s common training episodes (fresh each iteration, none the project evaluates on)."""
    m = args.episodes_per_sample
    return [TRAIN_SEED_BASE + args.seed * 1_000_000 + it * m + j for j in range(m)]


def _log_iteration(args, cfg: SwarmConfig, out: Path, rows: list[dict], row: dict, theta: np.ndarray) -> None:
    """Evaluate ``theta`` on the validation episodes when due, then rewrite the CSV and ``theta.json`` atomically."""
    it = row["iteration"]
    evaluated = it % args.eval_every == 0 or it == args.iterations
    row.update(
        evaluate_theta(args.policy, theta, cfg, args.eval_episodes, args.eval_seed_base, args.shuttle)
        if evaluated
        else dict.fromkeys(EVAL_KEYS, "")
    )
    rows.append(row)
    print({key: round(float(v), 3) for key, v in row.items() if v != ""}, flush=True)
    atomic_write_rows(out / "template_search.csv", rows)
    atomic_write_text(out / "theta.json", json.dumps(theta.tolist()))


def search_gdmtd3(args, cfg: SwarmConfig, dim: int, out: Path) -> None:
    """``--learner gdmtd3``: the paper's learner on the one-step problem of the module docstring."""
    import torch

    from agents.registry import make_agent

    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    overrides = {"learning_starts": args.warm_up, "batch_size": 128, "gamma": 0.0}
    overrides["diffusion_output"] = args.diffusion_output
    if args.self_imitation:
        overrides["bc_weight"] = args.bc_weight
        if args.no_q:  # the cloning term alone moves the actor: the Q term's own worth, by its absence
            overrides["critic_warmup"] = 10**9
    agent = make_agent("gdmtd3", 1, dim, seed=args.seed, overrides=overrides)
    state = np.zeros((args.population, 1), dtype=np.float32)
    rows, start, m = [], time.time(), args.episodes_per_sample
    prior = np.random.default_rng(args.seed + 104_729)
    flown_a: list[np.ndarray] = []
    flown_r: list[np.ndarray] = []
    for it in range(1, args.iterations + 1):
        if args.warm_up_std > 0 and agent.warming_up:  # the CEM's first population, in action units
            a = np.clip(args.warm_up_std / THETA_SCALE * prior.standard_normal((args.population, dim)), -1.0, 1.0)
        else:
            a = np.asarray(agent.act(state, explore=True), dtype=np.float64)
        returns = fly(
            args.policy,
            np.repeat(THETA_SCALE * a, m, axis=0),
            _training_seeds(args, it) * args.population,
            cfg,
            args.shuttle,
        )
        per_slot = returns.reshape(args.population, m).mean(axis=1) / cfg.episode_length
        metrics = agent.observe(
            state, a, per_slot, state, np.ones(args.population, bool), np.zeros(args.population, bool)
        )
        if args.self_imitation:
            # the best rows flown so far are the cloning term's demonstrations: an elite of the latest iteration
            # alone would be the untrained actor's own plateau once the warm-up ends, and would keep it there
            flown_a.append(a)
            flown_r.append(per_slot)
            all_a, all_r = np.concatenate(flown_a), np.concatenate(flown_r)
            best = np.argsort(-all_r)[: args.self_imitation]
            same = np.zeros((len(best), 1), dtype=np.float32)  # the one state
            agent.replace_demonstrations(same, all_a[best], all_r[best], same, np.ones(len(best), bool))
        theta = THETA_SCALE * np.asarray(agent.act(state[:1], explore=False), dtype=np.float64)[0]
        row = {
            "iteration": it,
            "wall_time_s": round(time.time() - start, 1),
            "train_return_mean": per_slot.mean() * cfg.episode_length,
            "q_policy": float(metrics.get("q_policy", float("nan"))) if metrics else float("nan"),
        }
        _log_iteration(args, cfg, out, rows, row, theta)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--plot", nargs="+", help="draw these finished runs' validation curves into --out (a .png) and stop")
    p.add_argument("--policy", choices=POLICIES, default="her_line")
    p.add_argument("--shuttle", action="store_true", help="a her-frame policy also learns a stride to shuttle along")
    p.add_argument("--learner", choices=("cem", "gdmtd3"), default="cem")
    p.add_argument("--warm-up", type=int, default=1000, help="gdmtd3: rows of uniform random actions first")
    p.add_argument(
        "--diffusion-output",
        choices=OUTPUTS,
        default=OUTPUTS[0],
        help="gdmtd3: how the actor's chain meets the bounds (agents.diffusion.OUTPUTS; clamp, the paper's)",
    )
    p.add_argument(
        "--warm-up-std",
        type=float,
        default=0.0,
        help="gdmtd3: the warm-up's rows drawn N(0, std^2) in parameter units (the CEM's --init-std) "
        "instead of uniform over the action box (0)",
    )
    p.add_argument(
        "--self-imitation",
        type=int,
        default=0,
        metavar="N",
        help="gdmtd3: the N best rows flown so far are the demonstrations of TD3+BC's cloning term (0: none)",
    )
    p.add_argument("--bc-weight", type=float, default=100.0, help="--self-imitation: the cloning term's weight")
    p.add_argument("--no-q", action="store_true", help="--self-imitation: the cloning term alone (no Q term)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--iterations", type=int, default=60)
    p.add_argument("--population", type=int, default=32)
    p.add_argument("--episodes-per-sample", type=int, default=2)
    p.add_argument("--elite", type=float, default=0.25)
    p.add_argument("--init-std", type=float, default=0.5)
    p.add_argument("--extra-std", type=float, default=0.1, help="added to the std, decaying linearly to 0")
    p.add_argument("--eval-every", type=int, default=10)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--eval-seed-base", type=int, default=VALIDATION_SEED_BASE)
    p.add_argument("--plan", type=int, default=0, help="--iterations 0: also through the slot planner, C candidates")
    p.add_argument("--refine", type=int, default=0, help="--plan: the planner's refinement steps")
    p.add_argument("--refine-lr", type=float, default=1e-2, help="--plan: their step size in action units")
    p.add_argument("--out", default="runs/template_search")
    args = p.parse_args()
    if args.plot:
        plot(args.plot, args.out)
        return
    gdmtd3_only = args.self_imitation or args.warm_up_std or args.no_q or args.diffusion_output != OUTPUTS[0]
    if args.learner != "gdmtd3" and gdmtd3_only:
        p.error("--self-imitation, --warm-up-std, --no-q and --diffusion-output are options of --learner gdmtd3")
    if args.no_q and not args.self_imitation:
        p.error("--no-q leaves the cloning term alone: it needs --self-imitation N")
    if args.self_imitation < 0 or args.warm_up_std < 0:
        p.error(f"--self-imitation and --warm-up-std must be >= 0, got {args.self_imitation}, {args.warm_up_std}")
    if args.population < 4 or not 0.0 < args.elite < 1.0:
        p.error(f"--population must be >= 4 and --elite in (0, 1), got {args.population}, {args.elite}")
    cfg = recipe_config(1).swarm_config()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    k = cfg.num_uavs
    rng = np.random.default_rng(args.seed)
    if args.shuttle and args.policy == "constant":
        p.error("--shuttle needs a her-frame policy (her_frame or her_line)")
    dim = parameter_count(args.policy, k, args.shuttle)
    if args.learner == "gdmtd3" and args.iterations > 0:
        search_gdmtd3(args, cfg, dim, out)
        return
    mean, std = np.zeros(dim), np.full(dim, args.init_std)
    if args.iterations == 0:
        mean = np.asarray(json.loads((out / "theta.json").read_text()), dtype=np.float64)
    rows, start, n_elite = [], time.time(), max(2, int(round(args.elite * args.population)))
    m = args.episodes_per_sample
    for it in range(1, args.iterations + 1):
        samples = mean + (std + args.extra_std * (1.0 - it / args.iterations)) * rng.standard_normal(
            (args.population, dim)
        )
        returns = fly(
            args.policy, np.repeat(samples, m, axis=0), _training_seeds(args, it) * args.population, cfg, args.shuttle
        )
        score = returns.reshape(args.population, m).mean(axis=1)
        elite = samples[np.argsort(-score)[:n_elite]]
        mean, std = elite.mean(axis=0), elite.std(axis=0)
        row = {
            "iteration": it,
            "wall_time_s": round(time.time() - start, 1),
            "train_return_mean": score.mean(),
            "train_return_elite": np.sort(score)[-n_elite:].mean(),
            "std_mean": std.mean(),
        }
        _log_iteration(args, cfg, out, rows, row, mean)
    if args.iterations == 0:
        laa = evaluate_deployment("laa", cfg, args.eval_episodes, seed_base=args.eval_seed_base)["secrecy_rate"]["mean"]
        result = evaluate_theta(args.policy, mean, cfg, args.eval_episodes, args.eval_seed_base, args.shuttle)
        print({**result, "laa_secrecy_rate": laa, "x_laa": result["secrecy_rate"] / laa})
        if args.plan:
            opts = SlotPlannerConfig(args.plan, args.refine, args.refine_lr, seed=args.seed)
            start = time.time()
            result = evaluate_planned(
                args.policy, mean, cfg, args.eval_episodes, args.eval_seed_base, opts, args.shuttle
            )
            print(
                {"planned": args.plan, "refine": args.refine, "refine_lr": args.refine_lr, **result}
                | {"x_laa": result["secrecy_rate"] / laa, "wall_s": round(time.time() - start, 1)}
            )


if __name__ == "__main__":
    main()
