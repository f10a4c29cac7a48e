"""The causal controller against the analytic bound, and the oracle per-step optimiser beside it.

For each K: ``--episodes`` seeded episodes (seeds ``--seed-base + i``, default the evaluation seeds
:data:`train.evaluate.EVAL_SEED_BASE` + i) of ``--slots`` slots flown by
:class:`swarm_env.controllers.causal.CausalController` (default arguments, one torch thread).  Reports the
secrecy rate per slot (mean ± std over all slots), the mean analytic bound
``log2(1 + P_U g_bs K / sigma^2)`` at the positions flown, their ratio, the energy per slot (and its ratio
to the swarm's floor ``K delta_t P_min``, the least level-flight power), the fraction of slots at zero
secrecy, the fallback share (slots where the sample-average optimiser ran), the gathering share and the
milliseconds per slot.  Then, on the first ``--oracle-episodes`` of the same episodes, the oracle
:class:`swarm_env.controllers.optimizer.PerStepOptimizer` (it reads ``next_eve_position()``) and the causal
controller on those same episodes.

Run: ``python studies/causal.py [--ks 4 8 16] [--episodes 10] [--slots 100] [--oracle-episodes 2]``
(about 1-3 s per causal episode at K = 16, 0.1-0.2 s per oracle slot).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch

from swarm_env import FlatSwarmEnv, SwarmConfig
from swarm_env import physics as P
from swarm_env.controllers.causal import CausalController, min_power_speed
from swarm_env.controllers.optimizer import PerStepOptimizer
from train.evaluate import EVAL_SEED_BASE


def fly(cfg: SwarmConfig, seeds: list[int], make_policy) -> dict[str, np.ndarray]:
    """Per-slot arrays over ``seeds``' episodes: secrecy (bps/Hz), bound (bps/Hz), energy (J), seconds,
    and the controller's mode ('' for the oracle).  ``make_policy(env) -> (reset(), act() -> (action, mode))``."""
    env = FlatSwarmEnv(cfg)
    reset, act = make_policy(env)
    rows = {"secrecy": [], "bound": [], "energy": [], "seconds": [], "mode": []}
    for seed in seeds:
        env.reset(seed=seed)
        reset()
        done = False
        while not done:
            start = time.perf_counter()
            action, mode = act()
            rows["seconds"].append(time.perf_counter() - start)
            _, _, terminated, truncated, info = env.step(action.reshape(-1))
            done = terminated or truncated
            positions, weights, _ = env.joint_state()
            rows["secrecy"].append(info["secrecy_rate"])
            rows["bound"].append(float(P.secrecy_rate_upper_bound(positions, weights, cfg)))
            rows["energy"].append(info["energy_j"])
            rows["mode"].append(mode)
            if info["collisions"] or info["out_of_area"]:
                rows.setdefault("violations", []).append((seed, info["collisions"], info["out_of_area"]))
    return {k: np.array(v, dtype=object if k in ("mode", "violations") else float) for k, v in rows.items()}


def causal_policy(cfg: SwarmConfig):
    def make(env):
        controller = CausalController(cfg)

        def act():
            positions, _weights, eve_now = env.joint_state()
            return controller.act(positions, eve_now), controller.last_mode

        return controller.reset, act

    return make


def oracle_policy(cfg: SwarmConfig):
    def make(env):
        optimizer = PerStepOptimizer(cfg)

        def act():
            positions, _weights, _eve_now = env.joint_state()
            return optimizer.act(positions, env.next_eve_position()), ""

        return (lambda: None), act

    return make


def summary(rows: dict[str, np.ndarray], cfg: SwarmConfig) -> dict[str, float]:
    floor = (
        cfg.num_uavs * cfg.slot_duration * float(P.flight_power(np.array([[min_power_speed(cfg), 0.0, 0.0]]), cfg)[0])
    )
    modes = rows["mode"]
    return {
        "secrecy": float(np.mean(rows["secrecy"])),
        "secrecy_std": float(np.std(rows["secrecy"])),
        "bound": float(np.mean(rows["bound"])),
        "fraction": float(np.mean(rows["secrecy"]) / np.mean(rows["bound"])),
        "energy": float(np.mean(rows["energy"])),
        "energy_floor": float(np.mean(rows["energy"]) / floor),
        "zero": float(np.mean(rows["secrecy"] <= 1e-12)),
        "fallback": float(np.mean([m in ("partial", "gather") for m in modes])) if modes[0] else float("nan"),
        "gather": float(np.mean([m == "gather" for m in modes])) if modes[0] else float("nan"),
        "ms": 1000.0 * float(np.mean(rows["seconds"])),
        "violations": len(rows.get("violations", [])),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ks", type=int, nargs="+", default=[4, 8, 16])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--slots", type=int, default=100)
    parser.add_argument("--oracle-episodes", type=int, default=2)
    parser.add_argument("--seed-base", type=int, default=EVAL_SEED_BASE)
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.slots < 1 or args.oracle_episodes < 0:
        parser.error("--episodes and --slots must be >= 1, --oracle-episodes >= 0")
    torch.set_num_threads(1)
    seeds = [args.seed_base + i for i in range(args.episodes)]
    oracle_seeds = seeds[: args.oracle_episodes]
    print(
        f"causal controller, {args.episodes} episodes x {args.slots} slots per K (seeds {seeds[0]}...); "
        f"oracle on the first {len(oracle_seeds)}"
    )
    print(
        "| K | secrecy (bps/Hz per slot) | bound where it flies | secrecy / bound | energy (J per slot) "
        "| energy / floor | zero-secrecy slots | fallback share | gathering | ms per slot | collisions or out-of-area slots |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    oracle_lines = []
    for k in args.ks:
        cfg = SwarmConfig(num_uavs=k, episode_length=args.slots)
        rows = fly(cfg, seeds, causal_policy(cfg))
        s = summary(rows, cfg)
        print(
            f"| {k} | {s['secrecy']:.3f} ± {s['secrecy_std']:.3f} | {s['bound']:.3f} | {s['fraction']:.4f} | "
            f"{s['energy']:.1f} | {s['energy_floor']:.4f} | {s['zero']:.4f} | {s['fallback']:.4f} | "
            f"{s['gather']:.4f} | {s['ms']:.1f} | {s['violations']} |",
            flush=True,
        )
        if oracle_seeds:
            per_episode = args.slots
            same = {key: v[: per_episode * len(oracle_seeds)] for key, v in rows.items() if key != "violations"}
            c = summary(same, cfg)
            o = summary(fly(cfg, oracle_seeds, oracle_policy(cfg)), cfg)
            oracle_lines.append(
                f"| {k} | {o['secrecy']:.3f} ± {o['secrecy_std']:.3f} | {o['bound']:.3f} | {o['fraction']:.4f} | "
                f"{o['energy']:.1f} | {o['ms']:.0f} | {c['secrecy']:.3f} | {c['bound']:.3f} | {c['energy']:.1f} |"
            )
    if oracle_lines:
        print(
            f"\noracle per-step optimiser (reads next_eve_position()) on the first {len(oracle_seeds)} episodes, "
            "and the causal controller on the same episodes"
        )
        print(
            "| K | oracle secrecy | oracle bound | oracle secrecy / bound | oracle energy (J) | oracle ms per slot "
            "| causal secrecy | causal bound | causal energy (J) |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        print("\n".join(oracle_lines))


if __name__ == "__main__":
    main(sys.argv[1:])
