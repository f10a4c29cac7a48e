"""The main job (``make run`` / ``swarmcb run``): GDMTD3 on the default scenario vs the deployments.

Trains GDMTD3 on the default :class:`SwarmConfig` (K = 8, the paper's
networks and hyper-parameters) for a budget that fits in 10 minutes on two CPU
cores, evaluates it and the four deployment strategies on the same seeded
episodes, with the per-step optimiser (the oracle ceiling, :mod:`swarm_env.controllers.optimizer`)
on the first ``optimizer_episodes`` of them, and writes into ``out``: ``results.md`` and ``results.csv`` (the
table), ``results.json``, ``curves.png`` (training curves) and
``comparison.png`` (secrecy rate and energy per step).  A second call resumes
the finished run instead of training again.
"""

from __future__ import annotations

import csv
import io
import time
from pathlib import Path

import torch

from train.config import TrainConfig
from train.evaluate import evaluate, evaluate_baselines, evaluate_optimizer, format_table, summarise
from train.logs import atomic_write_text, write_json
from train.loop import load_trained, train
from train.plots import figure, plot_comparison, read_progress, smooth

MAIN_JOB_EPISODES = 400
"""Training episodes of the main job: chosen so that the whole job stays under
10 minutes on the 2-core CI machine (see the README for the measured time)."""


def main_job_config(episodes: int = MAIN_JOB_EPISODES, seed: int = 0, torch_threads: int | None = None) -> TrainConfig:
    """``torch_threads``: None keeps :class:`TrainConfig`'s default (a machine setting, not part of the run)."""
    threads = {} if torch_threads is None else {"torch_threads": torch_threads}
    return TrainConfig(
        algo="gdmtd3", episodes=episodes, seed=seed, eval_every=50, eval_episodes=5, checkpoint_every=25,
        agent={"learning_starts": 1000}, **threads,
    )


def run_main_job(out: Path, episodes: int | None = None, seed: int = 0, eval_episodes: int = 20,
                 progress: bool = True, optimizer_episodes: int = 2, optimizer_args: dict | None = None,
                 torch_threads: int | None = None) -> Path:
    """Train (or resume), evaluate, write the files listed in the module docstring; returns ``out``.

    optimizer_episodes: evaluation episodes of the per-step optimiser (about 10 s each at K = 8);
    every policy's secrecy rate is also given as a fraction of the optimiser's on those episodes.
    """
    if not 0 <= optimizer_episodes <= eval_episodes:
        raise ValueError(f"optimizer_episodes must be in [0, eval_episodes={eval_episodes}], got {optimizer_episodes}")
    start = time.perf_counter()
    cfg = main_job_config(episodes or MAIN_JOB_EPISODES, seed, torch_threads)
    run_dir = out / "gdmtd3"
    resume = (run_dir / "config.json").exists()
    print(f"training GDMTD3 for {cfg.episodes} episodes into {run_dir}" + (" (resuming)" if resume else ""))
    train(cfg, run_dir, resume=resume, progress=progress)
    train_time = time.perf_counter() - start

    torch.set_num_threads(cfg.torch_threads)
    env, agent, _ = load_trained(run_dir)
    gdmtd3_episodes = evaluate(env, lambda o: agent.act(o, explore=False), eval_episodes)
    summaries = {"GDMTD3": summarise(gdmtd3_episodes)}
    baselines = evaluate_baselines(cfg.swarm_config(), eval_episodes, seed=seed)
    summaries.update({name.upper() if name != "random" else "random": s for name, s in baselines.items()})
    fractions = ""
    if optimizer_episodes:
        swarm = cfg.swarm_config()
        # Evaluation episode i has seed EVAL_SEED_BASE + i for every policy, so the first episodes
        # of the full evaluation are the optimiser's episodes.
        on_subset = {"GDMTD3": summarise(gdmtd3_episodes[:optimizer_episodes])}
        on_subset.update({name.upper() if name != "random" else "random": s for name, s in
                          evaluate_baselines(swarm, optimizer_episodes, seed=seed).items()})
        torch.set_num_threads(1)  # one swarm per call: one thread is fastest
        summaries["optimiser (oracle)"] = on_subset["optimiser (oracle)"] = summarise(
            evaluate_optimizer(swarm, optimizer_episodes, **(optimizer_args or {})))
        ceiling = on_subset["optimiser (oracle)"]["secrecy_rate"]["mean"]
        fractions = (f"Secrecy rate as a fraction of the per-step optimiser's (the oracle ceiling), on the first "
                     f"{optimizer_episodes} of those episodes: " + ", ".join(
                         f"{name} {s['secrecy_rate']['mean'] / ceiling:.1%}" for name, s in on_subset.items()) + ".\n\n")

    table = format_table(summaries)
    total_time = time.perf_counter() - start
    md = (
        f"# Main job: GDMTD3 vs deployment strategies\n\n"
        f"Default scenario (K = {cfg.swarm_config().num_uavs}, N = {env.config.episode_length} slots), GDMTD3 trained "
        f"for {cfg.episodes} episodes (seed {seed}); every policy evaluated on the same {eval_episodes} "
        f"seeded episodes (the optimiser on the first {optimizer_episodes}). Mean ± std over episodes.\n\n"
        f"{table}\n\n{fractions}"
        f"Training took {train_time:.0f} s, the whole job {total_time:.0f} s.\n"
    )
    atomic_write_text(out / "results.md", md)
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(["policy", "metric", "mean", "std"])
    for name, s in summaries.items():
        for metric, v in s.items():
            writer.writerow([name, metric, f"{v['mean']:.6g}", f"{v['std']:.6g}"])
    atomic_write_text(out / "results.csv", buf.getvalue())
    write_json(out / "results.json", {"config": cfg.to_dict(), "eval_episodes": eval_episodes,
                                      "train_time_s": train_time, "metrics": summaries})
    _plot_training(run_dir, out / "curves.png")
    plot_comparison(summaries, out / "comparison.png")
    print(table)
    if fractions:
        print("\n" + fractions.strip())
    print(f"\nresults in {out}/: results.md, results.csv, results.json, curves.png, comparison.png "
          f"(run folder {run_dir}); total {total_time:.0f} s")
    return out


def _plot_training(run_dir: Path, out_png: Path) -> None:
    data = read_progress(run_dir)
    fig = figure(11.0, 3.4)
    for i, (key, label) in enumerate([("reward", "reward per episode"),
                                      ("secrecy_rate", "secrecy rate per step (bps/Hz)"),
                                      ("energy_j", "energy per step (J)")]):
        ax = fig.add_subplot(1, 3, i + 1)
        ax.plot(data["episode"], data[key], color="tab:blue", alpha=0.25, lw=0.8)
        ax.plot(data["episode"], smooth(data[key], 20), color="tab:blue", lw=1.5)
        ax.set_xlabel("episode")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_png)


__all__ = ["MAIN_JOB_EPISODES", "main_job_config", "run_main_job"]
