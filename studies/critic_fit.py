"""Can a critic learn the null from data?  The from-scratch failure's stage (the critic's fit), probed offline.

The from-scratch learners of ``studies/from_scratch.py`` end at the hold policy they start from, and their critics
rank the null (the phases alternating 0 and pi) above holding no better than a coin.  This probe takes the learning
loop away and asks the critic alone, on the sub-problem where the null is worth most (the phases and the weights
free, the formation held, the eavesdropper at 0.1 m/s, where the null scores 4.9 bps/Hz and holding 1.1):

1. data: ``--train-episodes`` episodes of 100 slots flying the hold action with every UAV's phase drawn uniformly
   (the warm-up of a learner whose reach covers the phase) and its weight uniformly, each slot's team reward;
2. fit: a one-step critic (the reward of the slot, gamma 0: no bootstrapping to blame) of each ``--archs``
   architecture (the paper's MLP on ``(s, a)``; :class:`agents.networks.SetCritic`, pooled over the UAVs, the
   phase as cos and sin), twin towers, ``--steps`` Adam steps of batch 256;
3. judge, on the first slot of every tenth slot of ``--eval-episodes`` validation episodes (the hold policy
   flying): how often it ranks the null above holding, and what an actor's step makes of it: ``--ascent-steps``
   Adam steps on the phases and weights from the hold action up the critic's Q1 (TD3's actor) and, apart, up its
   twin minimum (the pessimistic objective), each result scored by the env's own slot
   (:func:`swarm_env.slot.slot_outcome` on the true state).

Run (`studies/critic_fit.py` imports `studies/from_scratch.py`, so as a module, from the repository root):
``python -m studies.critic_fit [--archs mlp set] [--csv FILE]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from agents.networks import twin_critic
from studies.from_scratch import PHASE_WRAPS, config, with_null, write_csv
from swarm_env import FlatSwarmEnv
from swarm_env.evaluation import VALIDATION_SEED_BASE
from swarm_env.flat import hold_action
from swarm_env.simulator import state_layout
from swarm_env.slot import slot_outcome

#: Training episodes' seeds: neither the validation nor the evaluation range.
TRAIN_SEED_BASE = 10_000
PHASE, WEIGHT = 9, 10


def swarm_config():
    """The sub-problem's env: formation mode, relative offsets, phase observation, the eavesdropper at 0.1 m/s."""
    return config("hold base, excursion penalty", 1, 0).swarm_config().replace(eve_mean_speed=0.1)


def collect(swarm, episodes: int, seed_base: int, rng: np.random.Generator, every: int = 0):
    """``(obs, actions, rewards)`` float32 of ``episodes`` episodes flying the hold action with uniform phases and
    weights; with ``every > 0`` also the states of every ``every``-th slot ``(obs, positions, eve next, eve
    observed, hold action)`` (the hold action flying instead, so the states are the hold policy's)."""
    env, k = FlatSwarmEnv(swarm), swarm.num_uavs
    obs_rows, act_rows, rewards, states = [], [], [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed_base + episode)
        for t in range(swarm.episode_length):
            hold = hold_action(obs, swarm).reshape(k, -1)
            if every and t % every == 0:
                positions, _, eve = env.joint_state()
                states.append((obs.copy(), positions.copy(), env.next_eve_position().copy(), eve.copy(), hold))
            action = hold.copy()
            action[:, PHASE] = rng.uniform(-1.0, 1.0, k)
            action[:, WEIGHT] = rng.uniform(-1.0, 1.0, k)
            flown = hold if every else action
            obs_rows.append(obs.copy())
            act_rows.append(action.reshape(-1))
            obs, reward, *_ = env.step(flown.reshape(-1).astype(np.float32))
            rewards.append(reward)
    arrays = (np.array(x, dtype=np.float32) for x in (obs_rows, act_rows, rewards))
    return (*arrays, states)


def fit(arch: str, swarm, obs, actions, rewards, steps: int, seed: int = 0):
    """A twin one-step critic of ``arch`` fitted to the rewards (MSE, Adam 3e-4, batches of 256)."""
    torch.manual_seed(seed)
    wraps = list(PHASE_WRAPS)
    critic = twin_critic(arch, obs.shape[1], actions.shape[1], (256, 256), True, False, state_layout(swarm), wraps)
    opt = torch.optim.Adam(critic.parameters(), 3e-4)
    o, a, r = (torch.as_tensor(x) for x in (obs, actions, rewards))
    gen = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        i = torch.randint(0, len(o), (256,), generator=gen)
        q1, q2 = critic(o[i], a[i])
        loss = ((q1 - r[i]) ** 2).mean() + ((q2 - r[i]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return critic.requires_grad_(False)


def slot_reward(swarm, positions, eve_next, eve_observed, action) -> float:
    """The env's team reward of one slot flying ``action (K, 11)`` from ``positions``."""
    k = swarm.num_uavs
    outcome = slot_outcome(
        positions[None],
        action.reshape(1, k, -1).astype(np.float64),
        eve_next[None],
        swarm,
        observed_eve=eve_observed[None],
    )[2]
    return float(outcome.team_reward[0])


def ascend(critic, obs, hold, steps: int, lr: float = 0.02, on: str = "q1") -> np.ndarray:
    """An actor's step: Adam on the phases and weights from ``hold`` up Q1 (TD3's actor, ``on='q1'``) or up the twin
    minimum (``on='min'``: the pessimistic objective SAC's actor takes), the phase wrapped, the weight clamped."""
    k = hold.shape[0]
    a = torch.as_tensor(hold.reshape(1, -1).copy()).requires_grad_(True)
    free = torch.zeros(a.shape[1], dtype=torch.bool)
    free[PHASE::11] = free[WEIGHT::11] = True
    opt = torch.optim.Adam([a], lr)
    o = torch.as_tensor(obs[None])
    for _ in range(steps):
        loss = -(critic.q1(o, a) if on == "q1" else torch.minimum(*critic(o, a))).sum()
        opt.zero_grad()
        loss.backward()
        a.grad[:, ~free] = 0.0
        opt.step()
        with torch.no_grad():
            a[:, PHASE::11] = torch.remainder(a[:, PHASE::11] + 1.0, 2.0) - 1.0
            a[:, WEIGHT::11].clamp_(-1.0, 1.0)
    return a.detach().numpy().reshape(k, -1)


def probe(arch: str, swarm, data, states, steps: int, ascent_steps: int) -> dict[str, float]:
    """The probe's figures for one architecture (module docstring)."""
    start = time.perf_counter()
    critic = fit(arch, swarm, *data, steps)
    wall = time.perf_counter() - start
    rows = []
    with torch.no_grad():
        q = lambda obs, action: float(critic.q1(torch.as_tensor(obs[None]), torch.as_tensor(action.reshape(1, -1))))
        for obs, positions, eve_next, eve_observed, hold in states:
            null = with_null(hold)
            with torch.enable_grad():
                ascended = ascend(critic, obs, hold, ascent_steps)
                pessimistic = ascend(critic, obs, hold, ascent_steps, on="min")
            actions = (hold, null, ascended, pessimistic)
            rows.append(
                tuple(q(obs, a) for a in actions)
                + tuple(slot_reward(swarm, positions, eve_next, eve_observed, a) for a in actions)
            )
    r = np.array(rows)
    return {
        "arch": arch,
        "null_above_hold": float((r[:, 1] > r[:, 0]).mean()),
        "q_hold": float(r[:, 0].mean()),
        "q_null": float(r[:, 1].mean()),
        "q_ascended": float(r[:, 2].mean()),
        "q_ascended_min": float(r[:, 3].mean()),
        "reward_hold": float(r[:, 4].mean()),
        "reward_null": float(r[:, 5].mean()),
        "reward_ascended": float(r[:, 6].mean()),
        "reward_ascended_min": float(r[:, 7].mean()),
        "fit_wall_s": wall,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--archs", nargs="+", default=["mlp", "set"], choices=["mlp", "set"])
    p.add_argument("--train-episodes", type=int, default=200)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--ascent-steps", type=int, default=200)
    p.add_argument("--csv", default=None)
    args = p.parse_args()
    torch.set_num_threads(1)
    swarm = swarm_config()
    rng = np.random.default_rng(0)
    *data, _ = collect(swarm, args.train_episodes, TRAIN_SEED_BASE, rng)
    *_, states = collect(swarm, args.eval_episodes, VALIDATION_SEED_BASE, rng, every=10)
    print(
        "| critic | null ranked above holding | Q1 of holding / null / ascended on Q1 / on the twin minimum | "
        "env reward per slot of holding / null / ascended on Q1 / on the twin minimum | fit (s) |"
    )
    print("|---|---|---|---|---|")
    rows = []
    for arch in args.archs:
        r = probe(arch, swarm, data, states, args.steps, args.ascent_steps)
        rows.append(r)
        print(
            f"| {arch} | {100 * r['null_above_hold']:.0f} % | {r['q_hold']:.2f} / {r['q_null']:.2f} / "
            f"{r['q_ascended']:.2f} / {r['q_ascended_min']:.2f} | {r['reward_hold']:.2f} / {r['reward_null']:.2f} / "
            f"{r['reward_ascended']:.2f} / {r['reward_ascended_min']:.2f} | {r['fit_wall_s']:.0f} |",
            flush=True,
        )
    if args.csv:
        write_csv(args.csv, rows)


if __name__ == "__main__":
    main()
