"""The real training loop against its parts: ``python -m benchmarks.loop [--quick]``.

- ``bench_loop``: ``train.loop.train`` (flat, K = 8, num_envs = 1) for a few episodes
  after a short warm-up; its ``progress.csv`` ``updates_per_s`` on the fully warm
  episodes against the learner's isolated update rate (``learner.update`` on a
  replay batch), both with the loop's torch thread count, in the same process.
- ``bench_collection``: the loop's env-steps/s and updates/s at num_envs = 1, 8, 32
  with one update per env step and with an update-to-data ratio of 1/8.

Units: updates/s and env-steps/s (one env-step = one slot of one episode).
"""

from __future__ import annotations

import csv
import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.timing import best_time

K = 8
EPISODE = 100  # slots, the default scenario's episode length
# A --quick (smoke) run: episodes of 20 slots and batches of 16 rows, so it updates from its third episode at
# a fraction of the cost; its rates are not the real loop's.
QUICK_EPISODE, QUICK_BATCH = 20, 16


def _scale(quick: bool) -> tuple[int, dict]:
    """``(slots per episode, agent overrides)`` of a full or a --quick run."""
    return (QUICK_EPISODE, {"batch_size": QUICK_BATCH}) if quick else (EPISODE, {})


def _progress(run_dir: Path) -> list[dict[str, float]]:
    with open(run_dir / "progress.csv", newline="") as fh:
        return [{k: float(v) for k, v in row.items() if v not in ("", None)} for row in csv.DictReader(fh)]


def _train(algo: str, episodes: int, num_envs: int, agent: dict, out: Path, episode_length: int = EPISODE):
    from train.config import TrainConfig
    from train.loop import train

    cfg = TrainConfig(
        algo=algo,
        setting="flat",
        episodes=episodes,
        eval_every=0,
        eval_episodes=1,
        checkpoint_every=10_000,
        num_envs=num_envs,
        env={"num_uavs": K, "episode_length": episode_length},
        agent=agent,
    )
    train(cfg, out, progress=False)
    return cfg, _progress(out)


def isolated_update_rate(algo: str, threads: int, updates: int = 200) -> float:
    """Updates/s of ``learner.update`` on 128-row batches from a 5,000-row buffer (best of 3 blocks of
    ``updates / 3``)."""
    import torch

    from agents import ReplayBuffer, make_gdmtd3, make_td3

    torch.set_num_threads(threads)
    obs_dim, act_dim = 3 * K + 2, 4 * K
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(obs_dim, act_dim, 10_000, seed=0)
    buf.add(
        rng.uniform(-1, 1, (5000, obs_dim)),
        rng.uniform(-1, 1, (5000, act_dim)),
        rng.normal(size=5000),
        rng.uniform(-1, 1, (5000, obs_dim)),
        np.zeros(5000),
    )
    learner = {"gdmtd3": make_gdmtd3, "td3": make_td3}[algo](obs_dim, act_dim, seed=0)
    return 1.0 / best_time(lambda: learner.update(buf.sample(128)), updates, 3)


def bench_loop(quick: bool) -> dict:
    from train.config import TrainConfig

    threads = TrainConfig().torch_threads
    warm = 2  # episodes of random warm-up (learning_starts = 2 episodes)
    episode, small = _scale(quick)
    out = {"torch_threads": threads}
    for algo in ("gdmtd3", "td3"):
        isolated = isolated_update_rate(algo, threads, 30 if quick else 200)
        with tempfile.TemporaryDirectory() as tmp:
            _, rows = _train(
                algo,
                warm + (2 if quick else 5),
                1,
                {"learning_starts": warm * episode, **small},
                Path(tmp) / "run",
                episode,
            )
        learning = [r for r in rows[warm + 1 :]]  # the first learning episode includes the threshold
        loop = float(np.mean([r["updates_per_s"] for r in learning]))
        out[f"{algo}_isolated_updates_per_s"] = isolated
        out[f"{algo}_loop_updates_per_s"] = loop
        out[f"{algo}_loop_fraction"] = loop / isolated
    return out


def bench_collection(quick: bool) -> dict:
    out = {}
    episode, small = _scale(quick)
    for num_envs in (1, 8) if quick else (1, 8, 32):  # B = 32 at UTD 1 is 6,400 updates: not a smoke run
        for ratio in (1.0, 0.125):
            # quick: the warm-up batch and one timed batch (a smoke run, not a figure to report)
            episodes = 2 * num_envs if quick else num_envs * (2 if num_envs == 1 else 1) + num_envs
            with tempfile.TemporaryDirectory() as tmp:
                _, rows = _train(
                    "td3",
                    episodes,
                    num_envs,
                    {"learning_starts": num_envs * episode, "updates_per_step": ratio, **small},
                    Path(tmp) / "run",
                    episode,
                )
            # Rows of one batch share their wall time; the batches after the warm-up one are timed.
            last = rows[-1]
            first = rows[num_envs - 1]
            seconds = last["wall_time_s"] - first["wall_time_s"]
            out[f"num_envs={num_envs}_utd={ratio:g}_env_steps_per_s"] = (
                last["env_steps"] - first["env_steps"]
            ) / seconds
            out[f"num_envs={num_envs}_utd={ratio:g}_updates_per_s"] = (last["updates"] - first["updates"]) / seconds
    return out


if __name__ == "__main__":
    import json

    quick = "--quick" in sys.argv
    for name, fn in (("loop", bench_loop), ("collection", bench_collection)):
        print(name, json.dumps(fn(quick), indent=1))
