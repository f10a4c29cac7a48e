"""What makes a seeded training run differ bit for bit: threads, CPU kernel sets, BLAS, numpy SIMD.

Run (from the repository root; the children inherit the niceness)::

    nice -n 10 .venv/bin/python studies/reproducibility.py            # td3 + gdmtd3, every condition
    nice -n 10 .venv/bin/python studies/reproducibility.py --algos td3 --conditions baseline,threads2
    # a commit, while the working tree changes:   git archive HEAD | tar -x -C /tmp/head, then --tree /tmp/head
    # another numpy:   pip install --no-deps --target /tmp/np23 numpy==2.3.5, then --numpy-dir /tmp/np23

Every condition runs in fresh subprocesses (the environment variables below are read when torch,
MKL, oneDNN, OpenBLAS and numpy load, so they cannot be switched inside one process):

* a physics check: 200 steps of ``FlatSwarmEnv`` (K = 8) with seeded random actions; compares the
  observations and the float64 reward, secrecy, energy and rates with the baseline's bit for bit, and
  what a learner stores (observations and reward as float32, the replay buffer's dtype);
* per algorithm a short seeded ``swarmcb train`` (flat, K = 8, ``--episodes 8``,
  ``agent.learning_starts=300``: 501 updates, final evaluation on 2 episodes), then the sha256 of the
  checkpoint's actor parameters, the largest |difference| from the baseline's actor, the first episode
  whose ``progress.csv`` row differs from the baseline's (1-3 are random-action episodes, so a
  difference there comes from the env physics; 4-8 from the updates) and the evaluated secrecy rate.

Conditions (each simulates one way two machines can differ): the torch intra-op thread count, torch's
ATen kernel set (``ATEN_CPU_CAPABILITY``), MKL's kernel set and its conditional numerical
reproducibility modes (``MKL_ENABLE_INSTRUCTIONS``, ``MKL_CBWR``: torch's fp32 ``Linear`` runs MKL
SGEMM), oneDNN (disabled, and ``DNNL_MAX_CPU_ISA``; no training op calls it), numpy's SIMD dispatch
(``NPY_DISABLE_CPU_FEATURES``, numpy >= 2.4 group names) and numpy's OpenBLAS kernel
(``OPENBLAS_CORETYPE``), and the "AVX2 machine" ones together.  The baseline is the first row; each
row says whether it is identical to it.

Duration on the 2-core development machine (nice 10, other jobs beside it): 3-8 s per td3 run, 6-19 s
per gdmtd3 run, 2-3 s per physics check; the full matrix (23 conditions x 2 algorithms) took 404 s
(and 513 s for 18 conditions under a load average of 7), every subprocess well under a minute.
Not part of the test suite.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

NUMPY_AVX2 = "X86_V4 AVX512_ICL AVX512_SPR"  # numpy >= 2.4 dispatch groups above AVX2 (x86-64-v3)
NUMPY_BASELINE = "X86_V3 " + NUMPY_AVX2  # down to numpy's baseline, x86-64-v2 (SSE4.2)
NO_MKLDNN = "SWARMCB_REPRO_NO_MKLDNN"  # private: the child sets torch.backends.mkldnn.enabled = False
PREPEND = "SWARMCB_REPRO_PATH"  # private: put this folder first on the child's PYTHONPATH

# OpenMP threads that sleep instead of spinning while they wait: numerics unchanged (checked by the
# "omp passive" row), but 2 threads on a busy 2-core machine no longer collapse (a short gdmtd3 run
# measured 138 s spinning, 22 s passive, load average 7), so the 2-thread rows finish in time.
PASSIVE = {"OMP_WAIT_POLICY": "PASSIVE"}
AVX2_MACHINE = {
    "ATEN_CPU_CAPABILITY": "avx2",
    "MKL_ENABLE_INSTRUCTIONS": "AVX2",
    "NPY_DISABLE_CPU_FEATURES": NUMPY_AVX2,
    "OPENBLAS_CORETYPE": "Haswell",
}

# name -> (environment variables, torch threads)
CONDITIONS: dict[str, tuple[dict[str, str], int]] = {
    "baseline": ({}, 1),
    "baseline (again)": ({}, 1),
    "omp passive": (PASSIVE, 1),
    "threads2": (PASSIVE, 2),
    "aten=avx512": ({"ATEN_CPU_CAPABILITY": "avx512"}, 1),
    "aten=avx2": ({"ATEN_CPU_CAPABILITY": "avx2"}, 1),
    "aten=default": ({"ATEN_CPU_CAPABILITY": "default"}, 1),
    "mkl=AVX2": ({"MKL_ENABLE_INSTRUCTIONS": "AVX2"}, 1),
    "mkl_cbwr=AVX2": ({"MKL_CBWR": "AVX2"}, 1),
    "mkl_cbwr=COMPATIBLE": ({"MKL_CBWR": "COMPATIBLE"}, 1),  # SGEMM ~8x slower
    "mkl=AVX2 + threads2": ({"MKL_ENABLE_INSTRUCTIONS": "AVX2", **PASSIVE}, 2),
    "aten=avx2 + threads2": ({"ATEN_CPU_CAPABILITY": "avx2", **PASSIVE}, 2),
    "mkl_cbwr=AVX2 + threads2": ({"MKL_CBWR": "AVX2", **PASSIVE}, 2),
    "mkl_cbwr=AVX2 STRICT": ({"MKL_CBWR": "AVX2,STRICT"}, 1),
    "mkl_cbwr=AVX2 STRICT + threads2": ({"MKL_CBWR": "AVX2,STRICT", **PASSIVE}, 2),
    "mkldnn off + dnnl isa=AVX2": ({NO_MKLDNN: "1", "DNNL_MAX_CPU_ISA": "AVX2"}, 1),
    "numpy=AVX2": ({"NPY_DISABLE_CPU_FEATURES": NUMPY_AVX2}, 1),
    "numpy=baseline(SSE4.2)": ({"NPY_DISABLE_CPU_FEATURES": NUMPY_BASELINE}, 1),
    "openblas=Haswell": ({"OPENBLAS_CORETYPE": "Haswell"}, 1),
    "torch AVX2 (aten+mkl)": ({"ATEN_CPU_CAPABILITY": "avx2", "MKL_ENABLE_INSTRUCTIONS": "AVX2"}, 1),
    "AVX2 machine (all four)": (AVX2_MACHINE, 1),
    "AVX2 machine (again)": (AVX2_MACHINE, 1),
    "AVX2 machine + threads2": ({**AVX2_MACHINE, **PASSIVE}, 2),
}

assert not any("," in name for name in CONDITIONS), "--conditions splits on commas"


# ------------------------------------------------------------------------------ children
def child_physics(steps: int, out: Path) -> dict:
    """``physics_hash``: observations (float32) and reward, secrecy rate, energy as the env returns them
    (float64).  ``learner_hash``: what a learner stores, observations and the reward as float32 (the replay
    buffer's dtype)."""
    import numpy as np

    import swarm_env
    from swarm_env import FlatSwarmEnv, SwarmConfig
    from train.logs import numpy_simd

    env = FlatSwarmEnv(SwarmConfig(num_uavs=8))
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    observations, values = [obs], []
    for t in range(steps):
        action = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        obs, reward, term, trunc, info = env.step(action)
        observations.append(obs)
        values.append([reward, info["secrecy_rate"], info["energy_j"], info["rate_bs"], info["rate_eve"]])
        if term or trunc:
            obs, _ = env.reset(seed=t + 1)
            observations.append(obs)
    observations, values = np.asarray(observations, np.float32), np.asarray(values, np.float64)
    np.savez(out, observations=observations, values=values)
    full = hashlib.sha256(observations.tobytes() + values.tobytes()).hexdigest()
    learner = hashlib.sha256(observations.tobytes() + values[:, 0].astype(np.float32).tobytes()).hexdigest()
    return {
        "physics_hash": full,
        "learner_hash": learner,
        "numpy_simd": numpy_simd(),
        "numpy": np.__version__,
        "swarm_env": str(Path(swarm_env.__file__).parent),
    }


def child_train(algo: str, out: Path, episodes: int, learning_starts: int, threads: int) -> dict:
    import numpy as np
    import torch

    if os.environ.get(NO_MKLDNN):
        torch.backends.mkldnn.enabled = False
    from train.cli import main
    from train.logs import numpy_simd

    start = time.perf_counter()
    rc = main(
        [
            "train",
            "--algo",
            algo,
            "--episodes",
            str(episodes),
            "--set",
            f"agent.learning_starts={learning_starts}",
            "--eval-every",
            "0",
            "--eval-episodes",
            "2",
            "--torch-threads",
            str(threads),
            "--seed",
            "0",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    wall = time.perf_counter() - start
    if rc:
        raise SystemExit(rc)
    ck = torch.load(out / "checkpoint.pt", map_location="cpu", weights_only=False)
    actor = ck["agent"]["learner"]["actor"]
    h = hashlib.sha256()
    for k in sorted(actor):
        h.update(k.encode())
        h.update(actor[k].detach().contiguous().numpy().tobytes())
    np.save(out / "actor.npy", np.concatenate([actor[k].detach().reshape(-1).numpy() for k in sorted(actor)]))
    with open(out / "eval.csv") as f:
        last = list(csv.DictReader(f))[-1]
    return {
        "actor_hash": h.hexdigest(),
        "updates": int(ck["agent"]["learner"]["num_updates"]),
        "secrecy": float(last["secrecy_rate"]),
        "reward": float(last["reward"]),
        "wall_s": wall,
        "torch_capability": torch.backends.cpu.get_cpu_capability(),
        "threads": torch.get_num_threads(),
        "mkldnn": torch.backends.mkldnn.enabled,
        "numpy_simd": numpy_simd(),
    }


# ------------------------------------------------------------------------------ parent
class ChildFailed(RuntimeError):
    """A child exited non-zero; the message is its last line of stderr."""


def run_child(args: list[str], env_vars: dict[str, str], timeout: float, tree: Path) -> dict:
    env_vars = dict(env_vars)
    front = [env_vars.pop(PREPEND)] if PREPEND in env_vars else []
    env = {
        **os.environ,
        **env_vars,
        "PYTHONPATH": os.pathsep.join([*front, str(tree), os.environ.get("PYTHONPATH", "")]),
    }
    for key in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.pop(key, None)  # torch.set_num_threads decides
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), *args],
        env=env,
        cwd=tree,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    if proc.returncode:
        raise ChildFailed(proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else f"exit {proc.returncode}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def progress_rows(run: Path) -> list[dict]:
    with open(run / "progress.csv") as f:
        return [
            {k: v for k, v in row.items() if k not in ("wall_time_s", "updates_per_s")} for row in csv.DictReader(f)
        ]


def first_difference(a: list[dict], b: list[dict]) -> str:
    for ra, rb in zip(a, b):
        if ra != rb:
            return ra["episode"]
    return "-" if len(a) == len(b) else "len"


def versions() -> str:
    import numpy as np
    import torch

    from train.logs import cpu_model, numpy_simd

    cfg = torch.__config__.show()
    blas = "MKL" if "USE_MKL=ON" in cfg else "?"
    dnnl = next((ln.strip() for ln in cfg.splitlines() if "MKL-DNN" in ln or "oneDNN" in ln), "")
    import platform

    return (
        f"python {platform.python_version()}, torch {torch.__version__} (capability {torch.backends.cpu.get_cpu_capability()},"
        f" BLAS {blas}, {dnnl}), numpy {np.__version__} (SIMD {numpy_simd()}), CPU {cpu_model()}, {os.cpu_count()} cores"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--algos", default="td3,gdmtd3")
    p.add_argument("--conditions", help="comma-separated names (default: all; baseline always runs)")
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--learning-starts", type=int, default=300)
    p.add_argument("--physics-steps", type=int, default=200)
    p.add_argument("--timeout", type=float, default=120.0, help="seconds per subprocess")
    p.add_argument("--json", type=Path, help="also write the rows here")
    p.add_argument(
        "--tree",
        type=Path,
        default=ROOT,
        help="source tree the children import swarm_env/agents/train from (default: this repository; "
        "e.g. a `git archive HEAD` copy to measure a commit while the working tree changes)",
    )
    p.add_argument(
        "--numpy-dir",
        type=Path,
        action="append",
        default=[],
        help="a folder holding another numpy (pip install --target DIR numpy==X): adds the condition "
        "'numpy from DIR' (repeatable)",
    )
    p.add_argument("--child", choices=("physics", "train"), help=argparse.SUPPRESS)
    p.add_argument("--algo", help=argparse.SUPPRESS)
    p.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    p.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)
    args = p.parse_args()

    if args.child:
        if sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
            sys.path.pop(0)  # studies/ itself must not shadow top-level modules
    if args.child == "physics":
        print(json.dumps(child_physics(args.physics_steps, args.out)))
        return
    if args.child == "train":
        result = child_train(args.algo, args.out, args.episodes, args.learning_starts, args.threads)
        print(json.dumps(result))
        return

    import numpy as np

    names = (
        list(CONDITIONS) if args.conditions is None else [n.strip() for n in args.conditions.split(",") if n.strip()]
    )
    for folder in args.numpy_dir:
        CONDITIONS[f"numpy from {folder}"] = ({PREPEND: str(folder.resolve())}, 1)
        names.append(f"numpy from {folder}")
    unknown = [n for n in names if n not in CONDITIONS]
    if unknown:
        p.error(f"unknown conditions {unknown}; choose from {list(CONDITIONS)}")
    if "baseline" not in names:
        names.insert(0, "baseline")
    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    print(versions())
    print(
        f"short run: flat K = 8, --episodes {args.episodes}, learning_starts {args.learning_starts} "
        f"({(args.episodes * 100 - args.learning_starts) + 1} updates), eval on 2 episodes, seed 0\n",
        flush=True,
    )

    rows = []
    base: dict = {}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="swarmcb-repro-") as tmp:
        for i, name in enumerate(names):
            env_vars, threads = CONDITIONS[name]
            phys_file = Path(tmp) / f"{i}-physics.npz"
            phys = run_child(
                ["--child", "physics", "--physics-steps", str(args.physics_steps), "--out", str(phys_file)],
                env_vars,
                args.timeout,
                args.tree,
            )
            with np.load(phys_file) as z:
                arrays = {k: z[k] for k in z.files}
            ref_phys = base.setdefault("physics", {**phys, **arrays})
            if i == 0:
                print(f"code from: {phys['swarm_env']}", flush=True)
            differ = arrays["values"] != ref_phys["values"]
            rel = np.abs(arrays["values"] - ref_phys["values"]) / np.maximum(np.abs(ref_phys["values"]), 1e-300)
            phys_cols = {
                "numpy_simd": f"{phys['numpy']}/{phys['numpy_simd']}",
                "physics_hash": phys["physics_hash"][:12],
                "physics_same": phys["physics_hash"] == ref_phys["physics_hash"],
                "learner_same": phys["learner_hash"] == ref_phys["learner_hash"],
                "obs_same": bool(np.array_equal(arrays["observations"], ref_phys["observations"])),
                "f64_values_differ": f"{int(differ.sum())}/{differ.size}",
                "max_rel_diff": float(rel.max()),
            }
            for algo in algos:
                out = Path(tmp) / f"{i}-{algo}"
                try:
                    res = run_child(
                        [
                            "--child",
                            "train",
                            "--algo",
                            algo,
                            "--out",
                            str(out),
                            "--threads",
                            str(threads),
                            "--episodes",
                            str(args.episodes),
                            "--learning-starts",
                            str(args.learning_starts),
                        ],
                        env_vars,
                        args.timeout,
                        args.tree,
                    )
                except (subprocess.TimeoutExpired, ChildFailed) as exc:
                    why = (
                        f"timed out after {args.timeout:.0f} s"
                        if isinstance(exc, subprocess.TimeoutExpired)
                        else f"failed: {exc}"
                    )
                    print(f"  {name:28s} {algo:7s} {why}", flush=True)
                    rows.append({"condition": name, "algo": algo, "failed": why, "threads": threads, **phys_cols})
                    continue
                actor = np.load(out / "actor.npy")
                prog = progress_rows(out)
                ref = base.setdefault(algo, {"hash": res["actor_hash"], "actor": actor, "progress": prog})
                row = {
                    "condition": name,
                    "algo": algo,
                    "env": env_vars,
                    "threads": res["threads"],
                    "torch_capability": res["torch_capability"],
                    **phys_cols,
                    "actor_hash": res["actor_hash"][:12],
                    "identical": res["actor_hash"] == ref["hash"],
                    "max_abs_diff": float(np.max(np.abs(actor - ref["actor"]))),
                    "first_diff_episode": first_difference(prog, ref["progress"]),
                    "secrecy": res["secrecy"],
                    "reward": res["reward"],
                    "updates": res["updates"],
                    "wall_s": res["wall_s"],
                }
                rows.append(row)
                print(f"  {name:28s} {algo:7s} done in {res['wall_s']:5.1f} s", flush=True)

    print(f"\nall runs: {time.perf_counter() - t0:.0f} s\n")
    print("physics: 200 random-action steps of FlatSwarmEnv. f64 same: observations and the float64 reward,")
    print("secrecy, energy, rates bit-identical to the baseline's; f32 same: what the learner stores (observations,")
    print("reward as float32); differ: float64 values that differ / all, max relative difference.")
    print("training: actor sha256 after the short run; 1st diff ep: first progress.csv row that differs (1-3: random")
    print("actions, so the physics; 4-8: updates).  Evaluated on 2 episodes, deterministic policy.\n")
    head = (
        "condition",
        "algo",
        "thr",
        "aten",
        "numpy",
        "physics f64 same",
        "f32 same",
        "f64 differ (max rel)",
        "actor sha256",
        "identical",
        "max abs d actor",
        "1st diff ep",
        "eval secrecy",
        "eval reward",
    )
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    yes = {True: "yes", False: "NO"}
    for r in rows:
        phys_txt = (
            f"{r['numpy_simd']} | {yes[r['physics_same']]} | {yes[r['learner_same']]} | "
            f"{r['f64_values_differ']} ({r['max_rel_diff']:.0e})"
        )
        if r.get("failed"):
            print(f"| {r['condition']} | {r['algo']} | {r['threads']} | | {phys_txt} | {r['failed'][:90]} | | | | | |")
            continue
        print(
            f"| {r['condition']} | {r['algo']} | {r['threads']} | {r['torch_capability']} | {phys_txt} | "
            f"{r['actor_hash']} | {yes[r['identical']]} | {r['max_abs_diff']:.1e} | {r['first_diff_episode']} | "
            f"{r['secrecy']:.6f} | {r['reward']:.3f} |"
        )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
