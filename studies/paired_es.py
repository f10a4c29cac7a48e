"""Paired evolution strategies on the frozen clone's output layer: fine-tuning from the env's own returns with
common random numbers (Salimans et al. 2017; ARS, Mania et al. 2018).

The policy flies ``clamp(base(s) + reach * (phi(s) dW^T + db), -1, 1)``: ``base`` the frozen flat DAgger clone
(:class:`agents.residual.FrozenPolicy`), ``phi`` its last hidden layer's features, ``(dW, db)`` a correction of
its output layer in units of each channel's reach (:data:`train.finetune.FORMATION_CHANNEL_SCALE`), zero at the
start (the fine-tune starts as the clone exactly).  Each iteration draws ``n`` directions ``eps_i`` and flies
``theta + sigma eps_i`` and ``theta - sigma eps_i`` on the same episode (one seed for both: the same start and
the same eavesdropper walk), so ``F+ - F-`` measures the direction's effect without the spread between episodes
(1.3-1.5 bps/Hz per slot, which drowned residual PPO's gradient, ``studies/residual_ppo.py``).  The estimate
``g = sum_i (F+_i - F-_i) eps_i / (2 n sigma)`` takes an Adam step.  There is no critic to exploit and no
exploration noise on the null: the two members of a pair are deterministic policies.

Evaluates the deterministic policy on validation episodes (seeds 2.5e9 + i) every ``--eval-every`` iterations
and rewrites ``OUT/paired_es.csv`` atomically after each; ``OUT/head.pt`` holds the last correction.

Run: ``python studies/paired_es.py --clone runs/offline_online/clone_flat_s0 --seed 0``;
``python studies/paired_es.py --plot RUN_DIR... --out FIG.png`` draws the runs' validation reward.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from agents.checkpoint import atomic_save
from agents.residual import FrozenPolicy
from swarm_env.evaluation import VALIDATION_SEED_BASE
from swarm_env.vector import SwarmVectorEnv
from train.finetune import FORMATION_CHANNEL_SCALE
from train.logs import atomic_write_rows
from train.loop import load_base_policy, load_run_config, make_shield
from train.plots import plot_validation_runs

TRAIN_SEED_BASE = 800_000_000  # neither the loop's training seeds, nor residual PPO's, evaluation or validation ones


class HeadCorrected(torch.nn.Module):
    """The frozen clone with a correction ``(dW (P, A, H), db (P, A))`` of its output layer per parameter set:
    ``forward(s (P, obs_dim), dW, db) -> (P, A)``, row p flown with set p."""

    def __init__(self, base: FrozenPolicy, reach: np.ndarray) -> None:
        super().__init__()
        self.base = base
        self.trunk = base.net[:-1]
        self.register_buffer("reach", torch.as_tensor(reach, dtype=torch.float32))
        self.hidden = base.net[-1].in_features

    def forward(self, s: torch.Tensor, dw: torch.Tensor, db: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            phi = self.trunk((s - self.base.obs_mean) / self.base.obs_std)
            y = self.base.net[-1](phi) * self.base.label_std + self.base.label_mean
            correction = torch.einsum("ph,pah->pa", phi, dw) + db
            return (y + self.reach * correction).clamp(-1.0, 1.0)


def fly(
    policy: HeadCorrected, cfg, dw: torch.Tensor, db: torch.Tensor, seeds: list[int], shield=None
) -> dict[str, np.ndarray]:
    """One episode per parameter set (row p of ``dw``/``db`` on ``seeds[p]``): per-env totals of the team reward
    (also over the first 1 and 10 slots), collisions and out-of-area events and per-slot means of the secrecy rate
    and the energy.  ``shield``: the clone's run's collision shield (:func:`train.loop.make_shield`) after the
    policy, as the run's own evaluations fly it."""
    env = SwarmVectorEnv(cfg, num_envs=len(seeds))
    s, _ = env.reset(seed=seeds)
    n, T = len(seeds), cfg.episode_length
    total = {key: np.zeros(n) for key in ("reward", "secrecy_rate", "energy_j", "collisions", "out_of_area")}
    for t in range(T):
        a = policy(torch.as_tensor(s, dtype=torch.float32), dw, db).numpy()
        if shield is not None:
            a = shield.filter_observation(s, a)
        s, r, _, _, info = env.step(a)
        total["reward"] += r
        if t + 1 in (1, 10):  # the return over the first slot(s): how the difference grows with the horizon
            total[f"reward_first_{t + 1}"] = total["reward"].copy()
        for key in ("secrecy_rate", "energy_j"):
            total[key] += np.asarray(info[key], dtype=np.float64) / T
        for key in ("collisions", "out_of_area"):
            total[key] += np.asarray(info[key], dtype=np.float64)
    return total


def _pairs(dw, db, eps_w, eps_b, h: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The ``2 n`` parameter sets of ``n`` directions: set ``2i`` is ``theta + h eps_i``, set ``2i + 1``
    ``theta - h eps_i`` (``theta = (dw, db)``)."""
    sign = torch.tensor([1.0, -1.0]).repeat(eps_b.shape[0])
    return (
        dw[None] + h * sign[:, None, None] * eps_w.repeat_interleave(2, 0),
        db[None] + h * sign[:, None] * eps_b.repeat_interleave(2, 0),
    )


def probe_smoothness(policy, cfg, n, live, hidden, bias_only, gen, out: Path) -> None:
    """Is an episode's return a smooth function of the policy?  For ``n`` random directions, each flown at ``+h``
    and ``-h`` on one seed: a smooth return gives ``|F+ - F-|`` proportional to ``h`` (down to float noise), a
    discontinuous one a floor that does not shrink.  Writes ``OUT/smoothness.csv``."""
    act_dim = live.numel()
    eps_w = torch.randn(n, act_dim, hidden, generator=gen) * live[None, :, None] * (not bias_only)
    eps_b = torch.randn(n, act_dim, generator=gen) * live[None, :]
    seeds = [TRAIN_SEED_BASE - 1 - i for i in range(n) for _ in (0, 1)]
    rows = []
    for h in (1e-6, 1e-5, 1e-4, 1e-3, 1e-2):
        flown = fly(
            policy, cfg, *_pairs(torch.zeros_like(eps_w[0]), torch.zeros_like(eps_b[0]), eps_w, eps_b, h), seeds
        )
        row = {"h": h}
        for horizon, key in ((1, "reward_first_1"), (10, "reward_first_10"), (cfg.episode_length, "reward")):
            f = flown[key].reshape(n, 2)
            d = np.abs(f[:, 0] - f[:, 1])
            row[f"median_abs_diff_{horizon}_slots"] = float(np.median(d))
            row[f"mean_abs_diff_{horizon}_slots"] = float(d.mean())
        rows.append(row)
        print(rows[-1], flush=True)
    atomic_write_rows(out / "smoothness.csv", rows)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--plot", nargs="+", help="draw these finished runs' curves into --out (a .png) and stop")
    p.add_argument("--clone", help="a flat --algo dagger run")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--iterations", type=int, default=200)
    p.add_argument("--pairs", type=int, default=32, help="directions per iteration, each flown +- on one seed")
    p.add_argument("--sigma", type=float, default=0.02, help="perturbation std of (dW, db), reach units per feature")
    p.add_argument("--lr", type=float, default=0.003, help="Adam step on (dW, db)")
    p.add_argument(
        "--bias-only",
        action="store_true",
        help="correct the output layer's bias alone (one offset per action channel: K x 8 live directions, not K x 8 x H)",
    )
    p.add_argument(
        "--probe-smoothness",
        action="store_true",
        help="train nothing: mean |F(theta + h eps) - F(theta - h eps)| on common seeds for h from 1e-6 to 1e-2",
    )
    p.add_argument("--eval-every", type=int, default=25)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--out", default="runs/paired_es")
    args = p.parse_args()
    if args.plot:
        plot_validation_runs(args.plot, "paired_es.csv", "iteration (pairs of episodes on common seeds)", args.out)
        return
    if args.clone is None:
        p.error("--clone RUN_DIR is required unless --plot is given")
    if args.pairs < 1 or args.sigma <= 0 or args.lr <= 0:
        p.error(f"--pairs must be >= 1 and --sigma, --lr > 0, got {args.pairs}, {args.sigma}, {args.lr}")

    torch.set_num_threads(1)
    gen = torch.Generator().manual_seed(args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    clone_cfg = load_run_config(args.clone)
    cfg = clone_cfg.swarm_config()
    base = load_base_policy(args.clone, clone_cfg)
    reach = np.tile(np.asarray(FORMATION_CHANNEL_SCALE, dtype=np.float32), cfg.num_uavs)
    policy = HeadCorrected(base, reach)
    shield = make_shield(clone_cfg)  # None unless the clone's run flies behind one
    act_dim, hidden = reach.size, policy.hidden
    dw = torch.zeros(act_dim, hidden, requires_grad=True)
    db = torch.zeros(act_dim, requires_grad=True)
    opt = torch.optim.Adam([db] if args.bias_only else [dw, db], lr=args.lr)
    live = torch.as_tensor(reach > 0, dtype=torch.float32)  # channels with no reach take no direction
    rows: list[dict[str, float]] = []
    start = time.perf_counter()

    def log(it: int, train_gain: float) -> None:
        n = args.eval_episodes
        seeds = [VALIDATION_SEED_BASE + i for i in range(n)]
        e = fly(policy, cfg, dw.detach().expand(n, -1, -1), db.detach().expand(n, -1), seeds, shield)
        row = {key: float(np.mean(v)) for key, v in e.items()}
        row.update(iteration=it, wall_s=time.perf_counter() - start, train_pair_gain=train_gain)
        rows.append(row)
        atomic_write_rows(out / "paired_es.csv", rows)
        atomic_save(
            {"dW": dw.detach().clone(), "db": db.detach().clone(), "iteration": it, "args": vars(args)}, out / "head.pt"
        )
        print({k: round(v, 3) for k, v in row.items()}, flush=True)

    n, sigma = args.pairs, args.sigma
    if args.probe_smoothness:
        probe_smoothness(policy, cfg, n, live, hidden, args.bias_only, gen, out)
        return
    log(0, 0.0)
    for it in range(1, args.iterations + 1):
        eps_w = torch.randn(n, act_dim, hidden, generator=gen) * live[None, :, None] * (not args.bias_only)
        eps_b = torch.randn(n, act_dim, generator=gen) * live[None, :]
        seeds = [TRAIN_SEED_BASE + (args.seed * 100_000 + it) * n + i for i in range(n) for _ in (0, 1)]
        f = fly(policy, cfg, *_pairs(dw.detach(), db.detach(), eps_w, eps_b, sigma), seeds, shield)["reward"]
        f = f.reshape(n, 2)
        diff = torch.as_tensor(f[:, 0] - f[:, 1], dtype=torch.float32)
        opt.zero_grad()
        dw.grad = -(diff[:, None, None] * eps_w).sum(0) / (2 * n * sigma)
        db.grad = -(diff[:, None] * eps_b).sum(0) / (2 * n * sigma)
        opt.step()
        gain = float(np.abs(f[:, 0] - f[:, 1]).mean())
        print(f"it {it}: train reward/episode {f.mean():.1f}, mean |F+ - F-| {gain:.2f}", flush=True)
        if it % args.eval_every == 0 or it == args.iterations:
            log(it, gain)


if __name__ == "__main__":
    main()
