"""Where a trained swarm loses to the causal controller: its reward gap split by the terms of eq. (20).

``python studies/gap_to_causal.py --run results/main/mission [--episodes 10] [--seed-base 2500000000] [--csv F]``

Flies the run's deployed policy (its planner and refinement, in lockstep as every evaluation does:
:func:`train.loop.evaluate_agent`) and :class:`swarm_env.controllers.causal.CausalController` on the same episodes
(validation seeds by default) and splits the gap in team reward per slot into

- **the BS link** (``rate_bs``, bps/Hz): where the array is (path loss and line of sight: altitude, corner) and its
  gain towards the BS;
- **the leak** (``rate_bs - secrecy_rate``): what the eavesdropper decodes, the null's quality, and the part of it
  paid in the first :data:`swarm_env.evaluation.FORMING_SLOTS` slots, while the swarm forms (``leak_forming``);
- **flight energy** (``-energy_weight E / E_scale``) and **penalties** (collisions, out of area);

and reports the swarm centre's mean altitude after the forming slots.  A third row flies the causal controller
under a ceiling lowered to the run's own altitude (the same margin below it as the causal swarm keeps), so the
worth of the altitude is measured, not assumed, and from it the least discount at which climbing pays: one metre of
climb costs ``W / P_hover`` reward once (:func:`swarm_env.physics` eq. (16)'s ``W v_z``, over the energy unit) and
pays ``g`` a slot from then on, worth ``g / (1 - gamma)`` to a learner that discounts, so climbing pays for
``gamma > 1 - g P_hover / W``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from swarm_env.controllers.causal import CausalController
from swarm_env.evaluation import FORMING_SLOTS, VALIDATION_SEED_BASE
from swarm_env.flat import FlatSwarmEnv
from swarm_env.vector import SwarmArrayVectorEnv, SwarmVectorEnv
from train.logs import atomic_write_rows
from train.loop import evaluation_policy, load_run_config, load_trained

KEYS = ("secrecy_rate", "rate_bs", "energy_j", "penalty", "team_reward", "collisions", "out_of_area")


def climb_cost(config) -> float:
    """Reward paid once for one metre of climb: eq. (16)'s ``W v_z`` over one slot of the energy unit, per UAV of
    ``K`` alike, so ``energy_weight W / P_hover`` whatever K (0.1182 with Table II)."""
    return config.energy_weight * config.uav_weight / config.hover_power


def climb_pays_above(gain_per_m: float, config) -> float:
    """The least discount at which a metre of climb pays: it costs :func:`climb_cost` once and pays ``gain_per_m``
    reward a slot from that slot on, ``gain_per_m / (1 - gamma)`` discounted, so it pays for ``gamma`` above
    ``1 - gain_per_m / cost``."""
    return 1.0 - gain_per_m / climb_cost(config)


def _row(name: str, slots: dict[str, np.ndarray], altitude: np.ndarray, energy_scale: float, w2: float) -> dict:
    """Per-slot means (over every slot of every episode) of the terms of eq. (20), and the mean altitude after
    the forming slots; ``slots[key]`` is ``(slots, episodes)``."""
    mean = {k: float(np.mean(v)) for k, v in slots.items()}
    return {
        "policy": name,
        "reward_per_slot": round(mean["team_reward"], 4),
        "secrecy_rate": round(mean["secrecy_rate"], 4),
        "rate_bs": round(mean["rate_bs"], 4),
        "leak": round(mean["rate_bs"] - mean["secrecy_rate"], 4),
        # the forming slots' share of it, over every slot: the swarm forms its null in the first few
        "leak_forming": round(
            float(np.sum(slots["rate_bs"][:FORMING_SLOTS] - slots["secrecy_rate"][:FORMING_SLOTS]))
            / slots["rate_bs"].size,
            4,
        ),
        "energy_term": round(-w2 * mean["energy_j"] / energy_scale, 4),
        "penalty": round(-mean["penalty"], 4),
        "altitude_m": round(float(np.mean(altitude[FORMING_SLOTS:])), 2),
    }


def fly_run(run: Path, episodes: int, seed_base: int, cfg=None, steer=None):
    """The run's deployed policy on ``episodes`` episodes at once (``cfg``: the run's saved config, or one that
    changes only its deployment): ``(slots, centre altitude (T, N) m after each slot, swarm)``, ``slots[key]`` the
    per-slot infos ``(T, N)`` of :data:`KEYS`.  ``steer(action (N, K, A), positions (N, K, 3), swarm) -> action``
    changes the policy's joint action before the env flies it (``studies/altitude.py``'s forced climb)."""
    cfg = cfg if cfg is not None else load_run_config(run)
    _env, agent, _checkpoint = load_trained(run, cfg)
    getattr(agent, "seed_evaluation", lambda: None)()
    policy = evaluation_policy(agent, cfg)
    swarm = cfg.evaluation_swarm_config()
    vector = SwarmVectorEnv(swarm, episodes) if cfg.setting == "flat" else SwarmArrayVectorEnv(swarm, episodes)
    obs, _ = vector.reset(seed=[seed_base + i for i in range(episodes)])
    slots: dict[str, list] = {k: [] for k in KEYS}
    altitude = []
    while True:
        action = policy(obs)
        if steer is not None:
            action = steer(np.array(action).reshape(episodes, swarm.num_uavs, -1), vector.sim.positions, swarm)
        obs, reward, terminated, truncated, info = vector.step(action)
        for key in KEYS:
            slots[key].append(np.asarray(info.get(key, reward), dtype=float))
        altitude.append(vector.sim.positions[..., 2].mean(axis=-1))
        if np.logical_or(terminated, truncated).all():
            break
    return {k: np.array(v) for k, v in slots.items()}, np.array(altitude), swarm


def fly_causal(swarm, episodes: int, seed_base: int):
    """The causal controller (velocity mode) on the same episodes, one at a time: ``(slots dict, altitude (T, N))``."""
    swarm = swarm.replace(action_mode="velocity")
    return fly_controller(swarm, lambda: CausalController(swarm), episodes, seed_base)


def fly_controller(swarm, make_controller, episodes: int, seed_base: int):
    """A controller ``act(positions (K, 3), eve (3,)) -> (K, A)`` in ``swarm``'s action mode, a fresh
    ``make_controller()`` each episode, on episodes seeded ``seed_base + i``, one at a time: ``(slots dict of
    per-slot infos (T, N), the centre's altitude after each slot (T, N) m)``."""
    env = FlatSwarmEnv(swarm)
    slots: dict[str, list] = {k: [] for k in KEYS}
    altitude = []
    for i in range(episodes):
        env.reset(seed=seed_base + i)
        controller = make_controller()
        per = {k: [] for k in KEYS}
        heights, done = [], False
        while not done:
            positions, _weights, eve = env.joint_state()
            _, reward, terminated, truncated, info = env.step(controller.act(positions, eve).reshape(-1))
            done = terminated or truncated
            for key in KEYS:
                per[key].append(float(info.get(key, reward)))
            heights.append(float(env.joint_state()[0][:, 2].mean()))
        for key in KEYS:
            slots[key].append(per[key])
        altitude.append(heights)
    return {k: np.array(v).T for k, v in slots.items()}, np.array(altitude).T


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", default="results/main/mission", help="a trained run folder")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed-base", type=int, default=VALIDATION_SEED_BASE)
    p.add_argument("--csv", help="also write the rows here (atomically)")
    args = p.parse_args()
    if args.episodes < 1:
        p.error(f"--episodes must be >= 1, got {args.episodes}")
    torch.set_num_threads(1)
    run_slots, run_alt, swarm = fly_run(Path(args.run), args.episodes, args.seed_base)
    scale, w2 = swarm.energy_scale, swarm.energy_weight
    rows = [_row(f"run {args.run}", run_slots, run_alt, scale, w2)]
    causal_slots, causal_alt = fly_causal(swarm, args.episodes, args.seed_base)
    rows.append(_row("causal controller", causal_slots, causal_alt, scale, w2))
    # the same controller kept as far below a ceiling at the run's altitude as it keeps below the real one
    below = swarm.altitude[1] - rows[1]["altitude_m"]
    ceiling = rows[0]["altitude_m"] + below
    if ceiling <= swarm.altitude[0] + 2.0 * below:
        raise SystemExit(f"the run flies at {rows[0]['altitude_m']} m, too near the floor for a lowered ceiling")
    capped_slots, capped_alt = fly_causal(
        swarm.replace(altitude=(swarm.altitude[0], ceiling)), args.episodes, args.seed_base
    )
    rows.append(_row(f"causal controller, ceiling {ceiling:.1f} m", capped_slots, capped_alt, scale, w2))
    rows.append(
        {"policy": "gap: causal - run", **{k: round(rows[1][k] - rows[0][k], 4) for k in rows[0] if k != "policy"}}
    )
    climbed = rows[1]["altitude_m"] - rows[2]["altitude_m"]
    gain = (rows[1]["secrecy_rate"] - rows[2]["secrecy_rate"]) * swarm.secrecy_weight / climbed
    cost = climb_cost(swarm)
    print("| " + " | ".join(rows[0]) + " |\n|" + "---|" * len(rows[0]))
    for row in rows:
        print("| " + " | ".join(str(row.get(k, "")) for k in rows[0]) + " |")
    print(
        f"\naltitude: the secrecy rate pays {gain:.4f} a slot per metre ({climbed:.1f} m measured); a metre of "
        f"climb costs {cost:.4f} once, so climbing pays for gamma > {climb_pays_above(gain, swarm):.3f} "
        f"(the paper's gamma 0.9: {gain / 0.1:.4f} against {cost:.4f})"
    )
    if args.csv:
        atomic_write_rows(Path(args.csv), rows)


if __name__ == "__main__":
    main()
