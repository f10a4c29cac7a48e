"""How the cost grows with the swarm: env steps, controllers and learner updates for K in 4 .. 64.

``python benchmarks/scaling.py [--ks 4 8 16 32 64] [--quick] [--out docs/results/scaling]`` (or ``python -m
benchmarks.scaling``) measures, in one run
(one torch thread, one process: read the figures as ratios, with what ran beside them):

- env steps per second of ``FlatSwarmEnv`` (one env) and of ``SwarmVectorEnv`` at B = 1, 64 and 1024, in each
  action mode (random actions drawn beforehand, so the figure is the env's);
- the per-slot cost of the causal controller, the E-null controller (K a power of 2) and the end-fire
  demonstrator;
- one TD3 and one GDMTD3 update (batch 128) on the flat setting's sizes (obs 3K + 2, action 4K);
- the vector env at B = 256 with the numpy pair terms and with ``SwarmConfig(pair_kernel="numba")`` (where numba is
  installed);
- the pair terms alone: the radiation integral at the largest K, B = 256, in numpy (the env's default), with the
  numba kernel (:mod:`swarm_env.pair_kernels`: its own sine) and as a fused C loop with libm's sine and cosine
  (:data:`PAIR_KERNEL_C`, built with the system's C compiler): pair evaluations per second on one core;
- a profile of the vector env's step at K = 64, B = 256 (cProfile, the functions' own time).

Writes ``OUT/scaling.csv``, ``OUT/scaling.md`` (the tables) and ``OUT/scaling.png`` (log-log, with the fitted
exponent of the vector env's cost per env step from K = 8 to the largest K).
"""

from __future__ import annotations

import argparse
import cProfile
import csv
import ctypes
import io
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

if __package__ in (None, ""):  # run as ``python benchmarks/scaling.py``: the repository root holds ``benchmarks``
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from benchmarks.timing import best_time  # noqa: E402
from swarm_env import FlatSwarmEnv, SwarmConfig
from swarm_env import physics as P
from swarm_env.vector import SwarmVectorEnv

MODES = ("velocity", "position", "formation")


def _vector_rate(cfg: SwarmConfig, b: int, steps: int) -> float:
    """Env steps (one env, one slot) per second of ``SwarmVectorEnv(cfg, b)``."""
    env = SwarmVectorEnv(cfg, num_envs=b)
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-1, 1, (steps,) + env.action_space.shape).astype(np.float32)
    it = iter(range(10**9))

    def step() -> None:
        env.step(acts[next(it) % steps])

    return b / best_time(step, max(steps // 3, 1))


def _flat_rate(cfg: SwarmConfig, steps: int) -> float:
    from benchmarks.env_steps import steps_per_second

    env = FlatSwarmEnv(cfg)
    acts = np.random.default_rng(0).uniform(-1, 1, (steps,) + env.action_space.shape).astype(np.float32)
    return steps_per_second(env, acts, flat=True)


def _controller_cost(cfg: SwarmConfig, make, slots: int, action_mode: str = "velocity") -> float:
    """Seconds per slot of a controller ``act(positions, eve)`` flying ``slots`` slots of one episode."""
    env = FlatSwarmEnv(cfg.replace(action_mode=action_mode))
    env.reset(seed=0)
    controller = make(env.config)
    spent = 0.0
    for _ in range(slots):
        positions, _, eve = env.joint_state()
        t0 = time.perf_counter()
        action = controller.act(positions, eve)
        spent += time.perf_counter() - t0
        env.step(np.asarray(action).reshape(-1))
    return spent / slots


def _update_cost(k: int, make, updates: int) -> float:
    from benchmarks.profile_update import random_buffer

    obs_dim, act_dim, batch = 3 * k + 2, 4 * k, 128
    buf = random_buffer(obs_dim, act_dim, 2048, 4096)
    agent = make(obs_dim, act_dim)
    batches = [buf.sample(batch) for _ in range(16)]
    it = iter(range(10**9))
    # Even blocks: with policy_delay 2 each mixes critic-only and critic + actor updates equally.
    return best_time(lambda: agent.update(batches[next(it) % 16]), max(2 * (updates // 2), 2))


# ----------------------------------------------------------------------------------- pair terms
PAIR_KERNEL_C = r"""
#include <math.h>
/* quad[b] = sum_k w_k^2 + 2 sum_{k<l} sinc(c d_kl) w_k w_l cos(psi_k - psi_l): the radiation integral's
   double sum (without 4 pi), fused: one distance, one sine and one cosine per pair. */
void pair_quad(const double *pos, const double *w, const double *psi, double c, long B, long K, double *quad) {
    for (long b = 0; b < B; ++b) {
        const double *p = pos + 3 * K * b, *wb = w + K * b, *sb = psi + K * b;
        double s = 0.0;
        for (long k = 0; k < K; ++k) {
            s += wb[k] * wb[k];
            for (long l = k + 1; l < K; ++l) {
                double dx = p[3 * k] - p[3 * l], dy = p[3 * k + 1] - p[3 * l + 1], dz = p[3 * k + 2] - p[3 * l + 2];
                double x = c * sqrt(dx * dx + dy * dy + dz * dz);
                double sinc = x == 0.0 ? 1.0 : sin(x) / x;
                s += 2.0 * sinc * wb[k] * wb[l] * cos(sb[k] - sb[l]);
            }
        }
        quad[b] = s;
    }
}
"""


def _compiled_pair_kernel():
    """The fused loop above compiled with ``cc -O3`` (None when no compiler is found)."""
    folder = Path(tempfile.mkdtemp(prefix="swarmcb_pairs_"))
    src, lib = folder / "pair_kernel.c", folder / "pair_kernel.so"
    src.write_text(PAIR_KERNEL_C)
    try:
        subprocess.run(["cc", "-O3", "-shared", "-fPIC", str(src), "-o", str(lib), "-lm"], check=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    fn = ctypes.CDLL(str(lib)).pair_quad
    dp = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
    fn.argtypes = [dp, dp, dp, ctypes.c_double, ctypes.c_long, ctypes.c_long, dp]
    return fn


def pair_terms(k: int, b: int, repeats: int) -> dict[str, float]:
    """Pair evaluations per second of the env's numpy radiation integral + distances and of the fused loop,
    at ``k`` UAVs and ``b`` swarms; and the two results' largest relative difference."""
    cfg = SwarmConfig(num_uavs=k)
    rng = np.random.default_rng(0)
    pos = rng.uniform([0, 0, 100], [40, 40, 120], (b, k, 3))
    w = rng.uniform(0, 1, (b, k))
    steer = P.unit_vector(np.array(cfg.bs_position) - P.array_centre(pos))
    pairs = b * k * (k - 1) / 2
    numpy_s = best_time(lambda: P.radiation_integral(pos, w, steer, cfg), repeats)
    out = {"numpy_pairs_per_s": pairs / numpy_s}
    from swarm_env import pair_kernels

    if pair_kernels.available():
        fast = cfg.replace(pair_kernel="numba")
        P.radiation_integral(pos, w, steer, fast)  # compiled before it is timed
        numba_s = best_time(lambda: P.radiation_integral(pos, w, steer, fast), repeats)
        out["numba_pairs_per_s"] = pairs / numba_s
    fn = _compiled_pair_kernel()
    if fn is not None:
        psi = -cfg.phase_constant * np.einsum("bkd,bd->bk", pos - pos.mean(axis=1, keepdims=True), steer)
        quad = np.empty(b)
        args = (np.ascontiguousarray(pos), np.ascontiguousarray(w), np.ascontiguousarray(psi))
        fused_s = best_time(lambda: fn(*args, cfg.phase_constant, b, k, quad), repeats)
        ref = P.radiation_integral(pos, w, steer, cfg)
        out.update(
            fused_pairs_per_s=pairs / fused_s,
            fused_max_rel_diff=float(np.max(np.abs(4 * np.pi * quad - ref) / np.abs(ref))),
        )
    return out


def profile_step(k: int, b: int, steps: int, top: int = 12) -> list[tuple[str, float]]:
    """``(function, share of the step's time)`` of the vector env's step, its own time (cProfile tottime)."""
    env = SwarmVectorEnv(SwarmConfig(num_uavs=k), num_envs=b)
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-1, 1, (steps,) + env.action_space.shape).astype(np.float32)
    prof = cProfile.Profile()
    prof.enable()
    for a in acts:
        env.step(a)
    prof.disable()
    stats = pstats.Stats(prof)
    total = sum(v[2] for v in stats.stats.values())
    rows = sorted(
        ((f"{fn[0].split('/')[-1]}:{fn[2]}", v[2] / total) for fn, v in stats.stats.items()), key=lambda r: -r[1]
    )
    return rows[:top]


# --------------------------------------------------------------------------------------- main
def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ks", type=int, nargs="+", default=[4, 8, 16, 32, 64])
    p.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024])
    p.add_argument("--quick", action="store_true", help="a smoke run: few steps, small K")
    p.add_argument("--out", default="docs/results/scaling")
    p.add_argument("--plot-only", action="store_true", help="redraw OUT/scaling.png from OUT/scaling.csv")
    args = p.parse_args()
    if args.plot_only:
        with open(Path(args.out) / "scaling.csv") as f:
            _plot(list(csv.DictReader(f)), args.ks, Path(args.out) / "scaling.png")
        return
    if any(k < 2 for k in args.ks):
        p.error(f"every --ks value must be >= 2 UAVs, got {args.ks}")
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    q = args.quick
    rows: list[dict] = []

    def add(kind: str, setting: str, k: int, value: float, unit: str) -> None:
        rows.append(dict(kind=kind, setting=setting, K=k, value=value, unit=unit))
        print(f"{kind:<12} {setting:<28} K={k:<3} {value:12.4g} {unit}", flush=True)

    from agents import make_gdmtd3, make_td3
    from swarm_env import pair_kernels
    from swarm_env.controllers.causal import CausalController
    from swarm_env.controllers.demonstrator import EndfireDemonstrator
    from swarm_env.controllers.multinull import MultiNullController

    for k in args.ks:
        for mode in MODES:
            cfg = SwarmConfig(num_uavs=k, action_mode=mode, observation="phase" if mode == "formation" else "paper")
            add("env", f"{mode}, FlatSwarmEnv", k, _flat_rate(cfg, 60 if q else 600), "env steps/s")
            for b in args.batches:
                steps = max(3, (12 if q else 120) // max(1, int(np.log2(b)) + 1))
                add("env", f"{mode}, vector B={b}", k, _vector_rate(cfg, b, steps), "env steps/s")
            if pair_kernels.available() and mode != "position":
                steps = 4 if q else 24
                for kernel in ("numpy", "numba"):
                    rate = _vector_rate(cfg.replace(pair_kernel=kernel), 256, steps)
                    add("env", f"{mode}, vector B=256, {kernel}", k, rate, "env steps/s")
        slots = 2 if q else (6 if k <= 16 else 3 if k <= 32 else 1)
        cfg = SwarmConfig(num_uavs=k)
        controllers = [
            ("causal", CausalController, "velocity"),
            ("end-fire demonstrator", EndfireDemonstrator, "formation"),
        ]
        if k & (k - 1) == 0:
            controllers.insert(1, ("E-null", MultiNullController, "velocity"))
        for name, make, mode in controllers:
            try:
                add("controller", name, k, _controller_cost(cfg, make, slots, action_mode=mode), "s/slot")
            except ValueError as exc:  # a design that does not fit the area at this K: reported, not timed
                print(f"controller   {name:<28} K={k:<3} not measured: {exc}", flush=True)
        for name, make in (("TD3", make_td3), ("GDMTD3", make_gdmtd3)):
            add("update", name, k, _update_cost(k, make, 10 if q else 60), "s/update")
    kmax = max(args.ks)
    pairs = pair_terms(kmax, 16 if q else 256, 3 if q else 20)
    for key, value in pairs.items():
        add("pair terms", key, kmax, value, "pairs/s" if key.endswith("per_s") else "")
    profile = profile_step(kmax, 16 if q else 256, 5 if q else 40)

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    (out / "scaling.csv").write_text(buf.getvalue())
    exponents = _plot(rows, args.ks, out / "scaling.png")
    (out / "scaling.md").write_text(_markdown(rows, args.ks, exponents, profile))
    print((out / "scaling.md").read_text())


def _fit(ks: list[int], costs: list[float]) -> float:
    """The slope of log(cost) against log(K) from K = 8 on (least squares)."""
    pts = [(np.log(k), np.log(c)) for k, c in zip(ks, costs) if k >= 8]
    if len(pts) < 2:
        return float("nan")
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def _plot(rows: list[dict], ks: list[int], path: Path) -> dict[str, float]:
    from train.plots import figure

    fig = figure(7.5, 5.6)
    ax = fig.add_subplot(1, 1, 1)
    exponents = {}
    styles = {"velocity": "-", "position": ":", "formation": "--"}
    settings = sorted({r["setting"] for r in rows if r["kind"] == "env" and "vector" in r["setting"]})
    colours = {tail: f"C{i}" for i, tail in enumerate(dict.fromkeys(s.split(", ", 1)[1] for s in settings))}
    for setting in settings:
        mode, tail = setting.split(", ", 1)
        rates = [next(float(r["value"]) for r in rows if r["setting"] == setting and int(r["K"]) == k) for k in ks]
        cost = [1.0 / v for v in rates]
        exponents[setting] = _fit(ks, cost)
        ax.loglog(
            ks,
            cost,
            styles[mode],
            color=colours[tail],
            marker="o",
            ms=3,
            label=f"{setting} (K^{exponents[setting]:.2f})",
        )
    from matplotlib.ticker import NullFormatter

    ax.set_xticks(ks, [str(k) for k in ks])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("K (UAVs)")
    ax.set_ylabel("seconds per env step (one env, one slot)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=6, ncol=2, loc="upper left", bbox_to_anchor=(0.0, -0.14))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return exponents


def _markdown(rows: list[dict], ks: list[int], exponents: dict[str, float], profile) -> str:
    lines = ["| kind | setting | unit | " + " | ".join(f"K = {k}" for k in ks) + " | exponent |"]
    lines.append("|---|---|---|" + "---|" * (len(ks) + 1))
    for kind, setting in dict.fromkeys((r["kind"], r["setting"]) for r in rows if r["kind"] != "pair terms"):
        cells = {r["K"]: r for r in rows if r["kind"] == kind and r["setting"] == setting}
        unit = next(iter(cells.values()))["unit"]
        values = " | ".join(f"{cells[k]['value']:.4g}" if k in cells else "" for k in ks)
        exp = exponents.get(setting)
        lines.append(f"| {kind} | {setting} | {unit} | {values} | {'' if exp is None else f'{exp:.2f}'} |")
    lines += ["", "Pair terms at the largest K:", ""]
    lines += [f"- {r['setting']}: {r['value']:.4g} {r['unit']}" for r in rows if r["kind"] == "pair terms"]
    lines += ["", "Profile of the vector env's step at the largest K (own time, share of the step):", ""]
    lines += [f"- `{name}`: {100 * share:.1f} %" for name, share in profile]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
