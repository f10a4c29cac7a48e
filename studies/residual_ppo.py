"""PPO on a bounded residual of the frozen DAgger clone, from the env's own returns (DPPO's lesson, Ren et al.
2025: on-policy fine-tuning of a pretrained policy, where off-policy critics wash it out).

The policy flies ``clip(base(s) + scale * tanh(r(s)) + scale * sigma * eps, -1, 1)``: ``base`` the frozen flat
clone (:class:`agents.residual.FrozenPolicy`), ``r`` a small MLP whose last layer starts at zero (the fine-tune
starts as the clone exactly), ``scale`` each channel's reach (:data:`train.finetune.FORMATION_CHANNEL_SCALE`),
``sigma`` a learned per-channel exploration std in units of that reach.  The value network sees the state and
the slot index (the episode has a fixed length).  Rollouts are whole episodes of ``--envs`` parallel envs
(:class:`swarm_env.vector.SwarmVectorEnv`), so no critic ever extrapolates: the gradient is the env's.

Evaluates the deterministic policy (``eps = 0``) on validation episodes (seeds 2.5e9 + i) before, during and
after, and rewrites ``OUT/residual_ppo.csv`` (one row per evaluation, atomically) after each evaluation.

Run: ``python studies/residual_ppo.py --clone runs/offline_online/clone_flat_s0 [--iterations 60]``;
``python studies/residual_ppo.py --plot RUN_DIR... --out FIG.png`` draws the runs' validation reward
against the iteration.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from agents.ppo import compute_gae
from agents.residual import FrozenPolicy
from swarm_env.evaluation import VALIDATION_SEED_BASE
from swarm_env.vector import SwarmVectorEnv
from train.finetune import FORMATION_CHANNEL_SCALE
from train.logs import atomic_write_rows
from train.loop import load_run_config, load_trained
from train.plots import plot_validation_runs

TRAIN_SEED_BASE = 700_000_000  # neither the loop's training seeds nor evaluation or validation ones


def _mlp(in_dim: int, out_dim: int, hidden: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(in_dim, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, out_dim)
    )


class ResidualGaussian(nn.Module):
    def __init__(self, base: FrozenPolicy, scale: np.ndarray, hidden: int, sigma0: float) -> None:
        super().__init__()
        self.base = base
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))
        self.residual = _mlp(base.obs_mean.numel(), scale.size, hidden)
        nn.init.zeros_(self.residual[-1].weight)
        nn.init.zeros_(self.residual[-1].bias)
        self.log_sigma = nn.Parameter(torch.full((scale.size,), float(np.log(sigma0))))
        self.live = self.scale > 0

    def mean(self, s: torch.Tensor) -> torch.Tensor:
        x = (s - self.base.obs_mean) / self.base.obs_std
        return self.base(s) + self.scale * torch.tanh(self.residual(x))

    def dist(self, s: torch.Tensor) -> torch.distributions.Normal:
        std = (self.scale * self.log_sigma.exp()).clamp_min(1e-8)
        return torch.distributions.Normal(self.mean(s), std)

    def log_prob(self, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return self.dist(s).log_prob(a)[:, self.live].sum(-1)


def evaluate(policy: ResidualGaussian, cfg, episodes: int) -> dict[str, float]:
    env = SwarmVectorEnv(cfg, num_envs=episodes)
    s, _ = env.reset(seed=VALIDATION_SEED_BASE)
    total = {"reward": 0.0, "secrecy_rate": 0.0, "energy_j": 0.0, "collisions": 0.0, "out_of_area": 0.0}
    for _ in range(cfg.episode_length):
        with torch.no_grad():
            a = policy.mean(torch.as_tensor(s)).clamp(-1, 1).numpy()
        s, r, term, trunc, info = env.step(a)
        total["reward"] += float(np.mean(r))
        total["secrecy_rate"] += float(np.mean(info["secrecy_rate"])) / cfg.episode_length
        total["energy_j"] += float(np.mean(info["energy_j"])) / cfg.episode_length
        total["collisions"] += float(np.mean(info["collisions"]))
        total["out_of_area"] += float(np.mean(info["out_of_area"]))
    return total


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--plot", nargs="+", help="draw these finished runs' curves into --out (a .png) and stop")
    p.add_argument("--clone")
    p.add_argument("--iterations", type=int, default=60)
    p.add_argument("--envs", type=int, default=64)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sigma", type=float, default=0.3, help="initial exploration std, in units of each channel's reach")
    p.add_argument("--reach", type=float, default=1.0, help="multiplies FORMATION_CHANNEL_SCALE")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--epochs", type=int, default=5)
    p.add_argument("--minibatch", type=int, default=1600)
    p.add_argument("--clip", type=float, default=0.2)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--lam", type=float, default=0.95)
    p.add_argument("--hidden", type=int, default=256)
    p.add_argument("--critic-warmup", type=int, default=3, help="iterations that fit the value before the actor moves")
    p.add_argument("--eval-every", type=int, default=10)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--out", default="runs/residual_ppo")
    args = p.parse_args()
    if args.plot:
        plot_validation_runs(args.plot, "residual_ppo.csv", "PPO iteration (64 episodes of 100 slots each)", args.out)
        return
    if args.clone is None:
        p.error("--clone RUN_DIR (a flat --algo dagger run) is required unless --plot is given")

    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = load_run_config(args.clone).swarm_config()
    _, clone, _ = load_trained(args.clone)
    base = FrozenPolicy.from_dagger_state(clone.state_dict(), clone.cfg.hidden)
    k, T, n = cfg.num_uavs, cfg.episode_length, args.envs
    scale = np.tile(np.asarray(FORMATION_CHANNEL_SCALE, dtype=np.float32), k) * args.reach
    policy = ResidualGaussian(base, scale, args.hidden, args.sigma)
    value = _mlp(base.obs_mean.numel() + 1, 1, args.hidden)
    opt_pi = torch.optim.Adam([p for p in policy.parameters() if p.requires_grad], lr=args.lr)
    opt_v = torch.optim.Adam(value.parameters(), lr=1e-3)
    env = SwarmVectorEnv(cfg, num_envs=n)
    rows = []
    start = time.perf_counter()

    def log(it: int) -> None:
        e = evaluate(policy, cfg, args.eval_episodes)
        e.update(iteration=it, wall_s=time.perf_counter() - start, sigma=float(policy.log_sigma.detach().exp().mean()))
        rows.append(e)
        atomic_write_rows(out / "residual_ppo.csv", rows)
        print({k2: round(v, 3) for k2, v in e.items()}, flush=True)

    log(0)
    for it in range(1, args.iterations + 1):
        s, _ = env.reset(seed=TRAIN_SEED_BASE + (args.seed * 10_000 + it) * n)
        S = np.zeros((T, n, s.shape[1]), np.float32)
        A = np.zeros((T, n, scale.size), np.float32)
        R = np.zeros((T, n), np.float32)
        with torch.no_grad():
            for t in range(T):
                S[t] = s
                A[t] = policy.dist(torch.as_tensor(s)).sample().numpy()
                s, r, term, trunc, _ = env.step(np.clip(A[t], -1, 1))
                R[t] = r
            st = torch.as_tensor(S.reshape(T * n, -1))
            at = torch.as_tensor(A.reshape(T * n, -1))
            tt = torch.as_tensor(np.repeat(np.arange(T, dtype=np.float32) / T, n)[:, None])
            vin = torch.cat([(st - base.obs_mean) / base.obs_std, tt], -1)
            V = value(vin).reshape(T, n).numpy()
            old_logp = policy.log_prob(st, at)
        rew = R / 10.0  # returns of about 50: the value net's scale
        # The episode's last slot ends it (the value sees the slot index): no bootstrap past it.
        next_v = np.concatenate([V[1:], np.zeros((1, n), np.float32)])
        ended = np.zeros((T, n), bool)
        ended[-1] = True
        adv, returns = compute_gae(rew, V, next_v, ended, ended, args.gamma, args.lam)
        ret = torch.as_tensor(returns.reshape(-1))
        advt = torch.as_tensor(adv.reshape(-1))
        for _ in range(args.epochs):
            perm = torch.randperm(T * n)
            for lo in range(0, T * n, args.minibatch):
                idx = perm[lo : lo + args.minibatch]
                v_loss = ((value(vin[idx]).squeeze(-1) - ret[idx]) ** 2).mean()
                opt_v.zero_grad()
                v_loss.backward()
                opt_v.step()
                if it <= args.critic_warmup:
                    continue
                a_n = (advt[idx] - advt[idx].mean()) / (advt[idx].std() + 1e-8)
                ratio = (policy.log_prob(st[idx], at[idx]) - old_logp[idx]).exp()
                pg = -torch.min(ratio * a_n, ratio.clamp(1 - args.clip, 1 + args.clip) * a_n).mean()
                opt_pi.zero_grad()
                pg.backward()
                nn.utils.clip_grad_norm_(policy.parameters(), 0.5)
                opt_pi.step()
        print(f"it {it}: train reward/episode {R.sum(0).mean():.1f} v_loss {float(v_loss):.3f}", flush=True)
        if it % args.eval_every == 0 or it == args.iterations:
            log(it)


if __name__ == "__main__":
    main()
