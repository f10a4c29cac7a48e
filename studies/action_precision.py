"""What precision does each action mode keep?  The causal controller's own moves, through what a network does.

Before anything is learned: every slot the causal controller (:class:`swarm_env.controllers.causal.CausalController`)
plans its velocity-mode move from where the swarm actually is; the move is expressed in the action mode under
test (velocity: the controller's action; position: the target positions scaled to the area; formation:
:func:`swarm_env.slot.formation_actions`, the exact inverse of the env's decode), then the chosen action channels
go through what a network's output does to them -- rounded to ``1/levels`` of the channel's range [-1, 1], then
Gaussian noise of ``noise`` times the range added, then clipped -- and the env of that mode flies the result
(closed loop: the controller re-plans from the perturbed swarm).  The figure is the mean secrecy rate per slot
as a fraction of the unperturbed controller's on the same episodes, per channel group and for all channels.

Run: ``python studies/action_precision.py [--uavs 4 8 16] [--episodes 2] [--levels 4096 256]
[--noise 0.001 0.005]`` (each level paired with one noise).  Seeds ``--seed-base + i`` (default 5_100_000,
not evaluation seeds).  About 2 s per episode and run at K = 8 (12 runs per K and level pair).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from swarm_env import FlatSwarmEnv, SwarmConfig
from swarm_env.controllers.causal import CausalController
from swarm_env.slot import formation_actions, velocity_move

# Each mode's channel groups, as slices of one UAV's action.
CHANNELS: dict[str, dict[str, slice]] = {
    "velocity": {"velocity": slice(0, 3), "weight": slice(3, 4)},
    "position": {"position": slice(0, 3), "weight": slice(3, 4)},
    "formation": {
        "translation": slice(0, 3),
        "coarse offset": slice(3, 6),
        "fine offset": slice(6, 9),
        "phase": slice(9, 10),
        "weight": slice(10, 11),
    },
}


def network_output(
    action: np.ndarray, channels: slice | None, levels: int, noise: float, rng: np.random.Generator
) -> np.ndarray:
    """``action (K, A)`` with the ``channels`` of every UAV rounded to ``1/levels`` of the range [-1, 1] and
    Gaussian noise of ``noise`` times the range (2) added, clipped to [-1, 1]; None: untouched."""
    out = np.array(action, dtype=np.float64)
    if channels is None:
        return out
    part = out[:, channels]
    part = np.round((part + 1.0) * 0.5 * levels) / levels * 2.0 - 1.0
    part = part + rng.normal(0.0, 2.0 * noise, part.shape)
    out[:, channels] = np.clip(part, -1.0, 1.0)
    return out


def in_mode(mode: str, positions: np.ndarray, action: np.ndarray, eve: np.ndarray, cfg: SwarmConfig) -> np.ndarray:
    """The controller's velocity-mode ``action (K, 4)`` as the action of ``mode`` that flies the same move."""
    if mode == "velocity":
        return np.asarray(action, dtype=np.float64)
    new, _ = velocity_move(positions, action, cfg)
    weights = (np.asarray(action[:, 3], dtype=np.float64) + 1.0) * 0.5
    if mode == "position":
        low, high = (np.asarray(b) for b in cfg.uav_bounds)
        return np.concatenate([2.0 * (new - low) / (high - low) - 1.0, 2.0 * weights[:, None] - 1.0], axis=-1)
    return formation_actions(positions, new, weights, eve, cfg)


def fly(cfg: SwarmConfig, mode: str, channels: slice | None, levels: int, noise: float, seeds: list[int]) -> float:
    """Mean secrecy rate per slot (bps/Hz) of the causal controller flown in ``mode`` with ``channels`` perturbed."""
    velocity_cfg = cfg.replace(action_mode="velocity")
    env, controller = FlatSwarmEnv(cfg.replace(action_mode=mode)), CausalController(velocity_cfg, seed=0)
    rng = np.random.default_rng(7)
    secrecy = []
    for seed in seeds:
        env.reset(seed=seed)
        controller.reset()
        for _ in range(cfg.episode_length):
            positions, _, eve = env.joint_state()
            action = controller.act(positions, eve)
            expressed = network_output(
                in_mode(mode, positions, action, eve, velocity_cfg), channels, levels, noise, rng
            )
            _, _, _, _, info = env.step(expressed.reshape(-1).astype(np.float32))
            secrecy.append(info["secrecy_rate"])
    return float(np.mean(secrecy))


def precision_table(uavs: list[int], episodes: int, seed_base: int, pairs: list[tuple[int, float]]) -> list[dict]:
    """One row per (K, level pair, mode, channel group): the secrecy rate and its fraction of the controller's."""
    rows = []
    seeds = [seed_base + i for i in range(episodes)]
    for k in uavs:
        cfg = SwarmConfig(num_uavs=k)
        start = time.perf_counter()
        reference = fly(cfg, "velocity", None, 1, 0.0, seeds)
        rows.append(
            dict(
                uavs=k,
                levels="-",
                noise="-",
                mode="velocity",
                channels="none (the controller)",
                secrecy=reference,
                fraction=1.0,
            )
        )
        for levels, noise in pairs:
            for mode, groups in CHANNELS.items():
                options = [("all", slice(0, None))] + list(groups.items())
                if mode != "velocity":
                    options.insert(0, ("none", None))
                for name, channels in options:
                    if name == "none" and (levels, noise) != pairs[0]:
                        continue
                    value = fly(cfg, mode, channels, levels, noise, seeds)
                    rows.append(
                        dict(
                            uavs=k,
                            levels=levels,
                            noise=noise,
                            mode=mode,
                            channels=name,
                            secrecy=value,
                            fraction=value / max(reference, 1e-12),
                        )
                    )
                    r = rows[-1]
                    print(
                        f"| {k} | 1/{levels} + {100 * noise:g} % | {mode} | {name} | {value:.3f} | "
                        f"{100 * r['fraction']:.1f} % |",
                        flush=True,
                    )
        print(f"# K = {k}: controller {reference:.3f} bps/Hz; {time.perf_counter() - start:.0f} s", flush=True)
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--uavs", type=int, nargs="+", default=[4, 8, 16])
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument("--seed-base", type=int, default=5_100_000)
    p.add_argument("--levels", type=int, nargs="+", default=[4096, 256])
    p.add_argument("--noise", type=float, nargs="+", default=[0.001, 0.005])
    args = p.parse_args()
    if len(args.levels) != len(args.noise):
        p.error(f"--levels and --noise pair up: got {len(args.levels)} levels and {len(args.noise)} noises")
    if any(n < 0 for n in args.noise) or any(lv < 1 for lv in args.levels):
        p.error("--levels must be >= 1 and --noise >= 0")
    torch.set_num_threads(1)
    print(
        "| K | rounding + noise | mode | channels perturbed | secrecy (bps/Hz per slot) | of the controller |\n"
        "|---|---|---|---|---|---|"
    )
    precision_table(args.uavs, args.episodes, args.seed_base, list(zip(args.levels, args.noise)))


if __name__ == "__main__":
    main()
