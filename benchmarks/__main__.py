"""SwarmCB benchmark suite: ``python -m benchmarks [--quick]``.

Prints a table and writes ``benchmarks/results.json``.  Every figure is measured
in this run, next to its comparison; timings are the best of a few repeats
(the least disturbed estimate on a shared machine).  Not part of the test suite.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.timing import best_time


def random_swarms(rng, n: int, k: int, span: float = 40.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pos = rng.uniform([0, 0, 100], [span, span, 100 + span / 2], (n, k, 3))
    return pos, rng.uniform(0, 1, (n, k)), np.concatenate([rng.uniform(-200, 240, (n, 2)), np.zeros((n, 1))], -1)


def bench_gain(quick: bool) -> dict:
    from swarm_env import SwarmConfig
    from swarm_env import physics as P

    cfg = SwarmConfig()
    rng = np.random.default_rng(0)
    pos, w, _ = random_swarms(rng, 1024, 8)
    steer = P.unit_vector(np.array(cfg.bs_position) - P.array_centre(pos))
    single = best_time(lambda: P.radiation_integral(pos[0], w[0], steer[0], cfg), 200 if quick else 2000)
    batched = best_time(lambda: P.radiation_integral(pos, w, steer, cfg), 5 if quick else 50) / 1024
    grid = best_time(lambda: P.radiation_integral_quadrature(pos[0], w[0], steer[0], cfg, 180, 360), 2, 2)
    closed = P.radiation_integral(pos[:8], w[:8], steer[:8], cfg)
    coarse = P.radiation_integral_quadrature(pos[:8], w[:8], steer[:8], cfg, 180, 360)
    small_pos = rng.uniform([0, 0, 100], [2, 2, 102], (8, 8, 3))
    small = np.max(
        np.abs(
            P.radiation_integral_quadrature(small_pos, w[:8], steer[:8], cfg, 180, 360)
            / P.radiation_integral(small_pos, w[:8], steer[:8], cfg)
            - 1
        )
    )
    return {
        "closed_form_single_us": single * 1e6,
        "closed_form_batched_us_per_swarm": batched * 1e6,
        "grid_180x360_us": grid * 1e6,
        "speedup_single": grid / single,
        "grid_rel_error_40m_swarm": float(np.max(np.abs(coarse / closed - 1))),
        "grid_rel_error_2m_swarm": float(small),
    }


def bench_env(quick: bool) -> dict:
    """Single envs, K = 8, random actions drawn beforehand: the parallel env with the team reward (with the
    numpy physics and, where numba is installed, ``pair_kernel='numba'``: the slot after the move in one compiled
    loop, :mod:`swarm_env.fused_slot`), and the flat env; resets inside the timed loop (every 100 slots)."""
    from swarm_env import FlatSwarmEnv, SharedRewardWrapper, SwarmConfig, parallel_env
    from swarm_env.pair_kernels import available

    cfg = SwarmConfig(num_uavs=8)
    n = 500 if quick else 5000
    actions = np.random.default_rng(0).uniform(-1, 1, (n, 8, 4)).astype(np.float32)

    def parallel_rate(config: SwarmConfig) -> float:
        env = SharedRewardWrapper(parallel_env(config=config))
        names = env.possible_agents
        env.reset(seed=0)
        env.step(dict(zip(names, actions[0])))  # compiles the numba loops outside the clock
        env.reset(seed=0)
        t0 = time.perf_counter()
        for a in actions:
            env.step(dict(zip(names, a)))
            if not env.agents:
                env.reset()
        return n / (time.perf_counter() - t0)

    out = {"steps_per_s": parallel_rate(cfg)}
    if available():
        out["numba_steps_per_s"] = parallel_rate(cfg.replace(pair_kernel="numba"))
    flat = FlatSwarmEnv(cfg)
    flat.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions.reshape(n, 32):
        if flat.step(a)[3]:
            flat.reset()
    out["flat_steps_per_s"] = n / (time.perf_counter() - t0)
    return out


def bench_vec(quick: bool) -> dict:
    """SwarmVectorEnv env-steps/s at B = 1, 64, 1024 (steady stepping, one batched reset per
    100 slots excluded), and the optional peers VMAS simple_spread and MPE2 simple_spread (N = 8)."""
    from benchmarks.peers import bench_mpe2, bench_vmas
    from swarm_env import SwarmConfig
    from swarm_env.vector import SwarmVectorEnv

    out: dict[str, Any] = {}
    for b in (1, 64, 1024):
        venv = SwarmVectorEnv(SwarmConfig(num_uavs=8), num_envs=b)
        venv.reset(seed=0)
        actions = np.random.default_rng(0).uniform(-1, 1, (b, 32))
        steps = max(5, (200 if quick else 2000) // b)
        per = best_time(lambda: venv.step(actions), steps, 3)
        out[f"B={b}_env_steps_per_s"] = b / per
    out["vmas"] = bench_vmas(quick)
    out["mpe2"] = bench_mpe2(quick)
    return out


def bench_models(quick: bool) -> dict:
    """SwarmVectorEnv (K = 8) step cost of the model options against the paper's far-field model, all in
    one run: spherical propagation, position + phase errors, E = 3 eavesdroppers (B = 1 and 1024)."""
    from swarm_env import SwarmConfig
    from swarm_env.vector import SwarmVectorEnv

    models = {
        "far_field": {},
        "spherical": {"propagation": "spherical"},
        "errors": {"position_error_std_m": 0.01, "phase_error_std_rad": 0.1},
        "E=3": {"num_eavesdroppers": 3},
    }
    out: dict[str, Any] = {}
    for b in (1, 1024):
        actions = np.random.default_rng(0).uniform(-1, 1, (b, 32))
        for name, changes in models.items():
            venv = SwarmVectorEnv(SwarmConfig(num_uavs=8, **changes), num_envs=b)
            venv.reset(seed=0)
            out[f"B={b}_{name}_us_per_env_step"] = (
                best_time(lambda: venv.step(actions), max(5, (200 if quick else 2000) // b), 3) / b * 1e6
            )
    return out


def bench_scale(quick: bool) -> dict:
    from swarm_env import SharedRewardWrapper, SwarmConfig, parallel_env

    ks, costs = [4, 8, 16, 32, 64], []
    for k in ks:
        env = SharedRewardWrapper(parallel_env(config=SwarmConfig(num_uavs=k)))
        env.reset(seed=0)
        actions = dict(zip(env.possible_agents, np.zeros((k, 4), np.float32)))
        costs.append(best_time(lambda: env.step(actions) if env.agents else env.reset(), 50 if quick else 300, 2))
    slope = float(np.polyfit(np.log(ks), np.log(costs), 1)[0])
    return {**{f"K={k}_us_per_step": c * 1e6 for k, c in zip(ks, costs)}, "fitted_exponent": slope}


def bench_update(quick: bool) -> dict:
    import torch

    from agents import ReplayBuffer, make_gdmtd3, make_td3

    torch.set_num_threads(2)
    k = 8
    obs_dim, act_dim = 3 * k + 2, 4 * k
    buf = ReplayBuffer(obs_dim, act_dim, 10_000, seed=0)
    rng = np.random.default_rng(0)
    buf.add(
        rng.uniform(-1, 1, (5000, obs_dim)),
        rng.uniform(-1, 1, (5000, act_dim)),
        rng.normal(size=5000),
        rng.uniform(-1, 1, (5000, obs_dim)),
        np.zeros(5000),
    )
    out = {}
    for name, make in (("gdmtd3", make_gdmtd3), ("td3", make_td3)):
        learner = make(obs_dim, act_dim, seed=0)
        per = best_time(lambda: learner.update(buf.sample(128)), 20 if quick else 200, 3)
        out[f"{name}_updates_per_s"] = 1.0 / per
        one = rng.uniform(-1, 1, obs_dim).astype(np.float32)
        batch = rng.uniform(-1, 1, (64, obs_dim)).astype(np.float32)
        out[f"{name}_act_one_ms"] = best_time(lambda: learner.act(one, explore=False), 50 if quick else 500) * 1e3
        out[f"{name}_act_batch64_ms"] = best_time(lambda: learner.act(batch, explore=False), 20 if quick else 200) * 1e3
    return out


def _rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def bench_memory(quick: bool) -> dict:
    from agents import ReplayBuffer

    k = 8
    obs_dim, act_dim = 3 * k + 2, 4 * k
    capacity = 100_000 if quick else 2_000_000
    before = _rss_bytes()
    buf = ReplayBuffer(obs_dim, act_dim, capacity, seed=0)
    chunk = 50_000
    rows = np.ones((chunk, obs_dim), np.float32)
    acts = np.ones((chunk, act_dim), np.float32)
    for _ in range(capacity // chunk):  # fill it: untouched pages are not resident
        buf.add(rows, acts, np.ones(chunk), rows, np.zeros(chunk))
    resident = _rss_bytes() - before
    raw = capacity * (2 * obs_dim + act_dim + 2) * 4
    return {"capacity": capacity, "raw_float32_bytes": raw, "resident_bytes": resident, "ratio": resident / raw}


def bench_loop_speed(quick: bool) -> dict:
    from benchmarks.loop import bench_collection, bench_loop

    return {**bench_loop(quick), **bench_collection(quick)}


BENCHES = [
    ("gain", bench_gain),
    ("env", bench_env),
    ("vec", bench_vec),
    ("models", bench_models),
    ("scale", bench_scale),
    ("update", bench_update),
    ("loop", bench_loop_speed),
    ("memory", bench_memory),
]


def _peer(result: dict, key: str) -> str:
    return "skipped (no `bench` extra)" if "skipped" in result else f"{result[key]:,.0f}"


def table(results: dict) -> str:
    g, e, v, s, u, lp, m = (results[k] for k in ("gain", "env", "vec", "scale", "update", "loop", "memory"))
    vmas = v["vmas"]
    vmas_1024 = None if "skipped" in vmas else vmas["B=1024_env_steps_per_s"]
    ours_1024 = v["B=1024_env_steps_per_s"]
    mpe2 = None if "skipped" in v["mpe2"] else v["mpe2"]["steps_per_s"]
    collection = "; ".join(
        f"B={n}: {lp[f'num_envs={n}_utd=1_env_steps_per_s']:,.0f} env-steps/s & "
        f"{lp[f'num_envs={n}_utd=1_updates_per_s']:,.0f} upd/s (UTD 1), "
        f"{lp[f'num_envs={n}_utd=0.125_env_steps_per_s']:,.0f} & {lp[f'num_envs={n}_utd=0.125_updates_per_s']:,.0f} (UTD 1/8)"
        for n in (1, 8, 32)
        if f"num_envs={n}_utd=1_env_steps_per_s" in lp
    )
    rows = [
        (
            "gain",
            f"closed form {g['closed_form_single_us']:.1f} us single, {g['closed_form_batched_us_per_swarm']:.2f} "
            f"us/swarm batched (1024); 180x360 grid {g['grid_180x360_us'] / 1e3:.1f} ms ({g['speedup_single']:.0f}x); "
            f"grid error {g['grid_rel_error_40m_swarm']:.1e} (40 m swarm), {g['grid_rel_error_2m_swarm']:.0e} (2 m)",
            ">= 1000x faster than the grid; batched <= 10 us/swarm",
        ),
        (
            "env: parallel + SharedRewardWrapper, K = 8",
            f"{e['steps_per_s']:,.0f} steps/s"
            + ("" if mpe2 is None else f" ({e['steps_per_s'] / mpe2:.2f}x MPE2)")
            + (
                ""
                if "numba_steps_per_s" not in e
                else f"; `pair_kernel='numba'` {e['numba_steps_per_s']:,.0f}"
                + ("" if mpe2 is None else f" ({e['numba_steps_per_s'] / mpe2:.2f}x MPE2)")
            ),
            ">= 5,000 steps/s; 6x MPE2",
        ),
        ("env: FlatSwarmEnv, K = 8", f"{e['flat_steps_per_s']:,.0f} steps/s", ">= 8,000 steps/s"),
        (
            "vec: SwarmVectorEnv, K = 8",
            ", ".join(f"{key.split('_')[0]}: {val:,.0f}" for key, val in v.items() if key.startswith("B="))
            + " env-steps/s",
            ">= VMAS simple_spread at B = 1024",
        ),
        (
            "peer: VMAS simple_spread, N = 8",
            f"B=1024: {_peer(vmas, 'B=1024_env_steps_per_s')} env-steps/s"
            + ("" if vmas_1024 is None else f" (ours / VMAS = {ours_1024 / vmas_1024:.2f})"),
            "reference",
        ),
        ("peer: MPE2 simple_spread, N = 8 (parallel env)", f"{_peer(v['mpe2'], 'steps_per_s')} steps/s", "reference"),
        (
            "models: SwarmVectorEnv step, K = 8",
            "; ".join(
                f"B={b}: "
                + ", ".join(
                    f"{name} {results['models'][f'B={b}_{name}_us_per_env_step']:.1f} us "
                    f"({results['models'][f'B={b}_{name}_us_per_env_step'] / results['models'][f'B={b}_far_field_us_per_env_step']:.2f}x)"
                    for name in ("far_field", "spherical", "errors", "E=3")
                )
                for b in (1, 1024)
            ),
            "reported (per env-step; x: against far field, same run)",
        ),
        (
            "scale",
            ", ".join(f"{key.split('_')[0]}: {val:.0f} us" for key, val in s.items() if key.startswith("K="))
            + f"; cost ~ K^{s['fitted_exponent']:.2f}",
            "reported",
        ),
        (
            "update (isolated, 2 threads)",
            f"GDMTD3 {u['gdmtd3_updates_per_s']:.0f}/s, TD3 {u['td3_updates_per_s']:.0f}/s",
            "GDMTD3 >= 150/s, TD3 >= 350/s",
        ),
        (
            f"loop: swarmcb train flat K = 8 (torch_threads = {lp['torch_threads']})",
            f"GDMTD3 {lp['gdmtd3_loop_updates_per_s']:.0f}/s = {lp['gdmtd3_loop_fraction']:.0%} of isolated "
            f"{lp['gdmtd3_isolated_updates_per_s']:.0f}/s; TD3 {lp['td3_loop_updates_per_s']:.0f}/s = "
            f"{lp['td3_loop_fraction']:.0%} of {lp['td3_isolated_updates_per_s']:.0f}/s",
            ">= 90 % of isolated",
        ),
        ("loop: num_envs (TD3, flat)", collection, "reported"),
        (
            "act",
            f"GDMTD3 {u['gdmtd3_act_one_ms']:.2f} ms (1 state), {u['gdmtd3_act_batch64_ms']:.2f} ms (64); "
            f"TD3 {u['td3_act_one_ms']:.3f} ms",
            "<= 0.5 ms for one state",
        ),
        (
            "memory",
            f"{m['resident_bytes'] / 1e6:.0f} MB resident for {m['capacity']:,} transitions "
            f"(raw {m['raw_float32_bytes'] / 1e6:.0f} MB, ratio {m['ratio']:.3f})",
            "within 10% of raw float32",
        ),
    ]
    lines = ["| benchmark | measured | target |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="small counts (a smoke run, not for reporting)")
    parser.add_argument("--out", default=str(Path(__file__).with_name("results.json")))
    args = parser.parse_args(argv)
    results: dict[str, Any] = {}
    for name, fn in BENCHES:
        t0 = time.perf_counter()
        results[name] = fn(args.quick)
        print(f"{name}: done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    results["machine"] = {
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "quick": args.quick,
        "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3,
    }
    from train.logs import write_json

    write_json(args.out, results)
    print(table(results))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
