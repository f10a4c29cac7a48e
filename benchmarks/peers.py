"""Optional peer benchmarks: the same random-action stepping loop on two published MARL envs.

What is measured (CPU only, N = 8 agents, continuous actions, actions pre-sampled
before timing, so only ``step`` (and resets) are on the clock):

- ``bench_vmas``: VMAS ``simple_spread`` (torch, batched).  Env-steps/s at
  ``num_envs = B`` for B = 64 and 1024; one batched ``step`` advances B envs, so
  env-steps/s = B / seconds per ``step``.  Infinite horizon (``max_steps=None``:
  VMAS never resets by itself), torch on 1 thread.  Timing: best of 3 blocks
  (``best_time``).
- ``bench_mpe2``: PettingZoo MPE2 ``simple_spread`` parallel env (numpy, one env),
  steps/s, one step = all 8 agents acting once; ``max_cycles = 25`` and the
  ``reset()`` when ``env.agents`` is empty are inside the timed loop, as in
  ``bench_env``.  Timing: best of 3 blocks.

Units: env-steps per second (higher is better).  Both need the ``bench`` extra
(``vmas``, ``mpe2``); without it each returns ``{"skipped": reason}``.
"""

from __future__ import annotations

import itertools
import time
from typing import Any

import numpy as np

from benchmarks.timing import best_time

N_AGENTS = 8


def bench_vmas(quick: bool) -> dict:
    try:
        import torch
        import vmas
    except ImportError as exc:
        return {"skipped": f"vmas not importable ({exc}); pip install -e '.[bench]'"}

    threads = torch.get_num_threads()
    out: dict[str, Any] = {"vmas_version": getattr(vmas, "__version__", "?")}
    try:
        for b, full_steps in ((64, 300), (1024, 60)):
            env = vmas.make_env(
                scenario="simple_spread",
                num_envs=b,
                device="cpu",
                continuous_actions=True,
                max_steps=None,
                seed=0,
                n_agents=N_AGENTS,
            )
            env.reset()
            steps = max(5, full_steps // 10) if quick else full_steps
            actions = [env.get_random_actions() for _ in range(steps)]  # per step: 8 tensors of (B, 2)
            it = itertools.cycle(actions)
            # VMAS's best of 1 and 2 torch threads (1 wins on a busy 2-core machine, 2 on a quiet one).
            rates = {}
            for n_threads in (1, 2):
                torch.set_num_threads(n_threads)
                rates[n_threads] = b / best_time(lambda: env.step(next(it)), steps, 3)
            best = max(rates, key=rates.get)
            out[f"B={b}_env_steps_per_s"] = rates[best]
            out[f"B={b}_torch_threads"] = best
    finally:
        torch.set_num_threads(threads)
    return out


def _mpe2_simple_spread():
    try:
        from mpe2 import simple_spread_v4 as spread  # mpe2 >= 1.2
    except ImportError:
        from mpe2 import simple_spread_v3 as spread  # older mpe2
    return spread


def bench_mpe2(quick: bool) -> dict:
    try:
        import mpe2

        spread = _mpe2_simple_spread()
    except ImportError as exc:
        return {"skipped": f"mpe2 not importable ({exc}); pip install -e '.[bench]'"}

    env = spread.parallel_env(N=N_AGENTS, continuous_actions=True, max_cycles=25)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    n = 300 if quick else 2000
    spaces = [env.action_space(a) for a in env.possible_agents]
    cols = [rng.uniform(s.low, s.high, (n, *s.shape)).astype(s.dtype) for s in spaces]
    actions = [dict(zip(env.possible_agents, row)) for row in zip(*cols)]
    it = itertools.cycle(actions)

    def step() -> None:
        env.step(next(it))
        if not env.agents:
            env.reset()

    per = best_time(step, n, 3)
    return {
        "mpe2_version": getattr(mpe2, "__version__", "?"),
        "env": spread.__name__.rsplit(".", 1)[-1],
        "steps_per_s": 1.0 / per,
    }


if __name__ == "__main__":
    import json
    import sys

    quick = "--quick" in sys.argv
    for name, fn in (("vmas", bench_vmas), ("mpe2", bench_mpe2)):
        t0 = time.perf_counter()
        res = fn(quick)
        print(name, json.dumps(res), f"({time.perf_counter() - t0:.1f} s)")
