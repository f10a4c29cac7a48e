"""GDMTD3 with no demonstrator in the formation mode: what each change is worth against plain GDMTD3.

Trains, for each ``--seeds`` seed, every ``--variants`` variant of :data:`VARIANTS` (the paper's GDMTD3, flat, on
the formation mode and the phase observation, ``--episodes`` episodes after 1,000 random warm-up steps), two
runs at a time, and evaluates each deterministically on ``--eval-episodes`` validation episodes (seeds
:data:`VALIDATION_SEED_BASE` + i: neither training nor evaluation episodes) beside LAA on the same episodes.

Run: ``python studies/from_scratch.py [--seeds 0] [--episodes 200] [--variants plain "per-channel noise"]
[--out runs/from_scratch]``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from swarm_env.evaluation import VALIDATION_SEED_BASE
from train.config import TrainConfig
from train.evaluate import evaluate, evaluate_deployment, summarise
from train.loop import load_trained
from train.runner import RunSpec, run_all

#: One UAV's formation-mode channels: translation x, y, z; coarse offsets (x 40 m); fine offsets (x 0.5 m); phase
#: (x pi); weight.  Exploration of 0.1 x these: 1 m/s of translation, 10 cm of coarse offset, 5 mm of fine offset,
#: 0.3 rad of phase, 0.1 of weight (the plain noise, 0.1 on every channel, moves a coarse offset by 4 m).
SCRATCH_NOISE = (0.5, 0.5, 0.1, 0.025, 0.025, 0.025, 0.1, 0.1, 0.1, 1.0, 1.0)
#: The same exploration in the relative offset channels (x 2 m per slot): 10 cm of offset change per slot.
RELATIVE_NOISE = (0.5, 0.5, 0.1, 0.5, 0.5, 0.5, 0.1, 0.1, 0.1, 1.0, 1.0)
#: The env of the formation mode whose zero action holds the formation (``formation_offsets='relative'``).
HOLD = {"formation_offsets": "relative"}
#: Training pays the out-of-area penalty in proportion to the excursion (evaluation pays the paper's count).
SHAPED = {"out_of_area_shape": "excursion"}
#: variant -> (agent overrides, env overrides).
VARIANTS: dict[str, tuple[dict, dict]] = {
    "plain": ({}, {}),
    "per-channel noise": ({"noise_scale": list(SCRATCH_NOISE)}, {}),
    "per-channel noise, LayerNorm critic": ({"noise_scale": list(SCRATCH_NOISE), "critic_layer_norm": True}, {}),
    "hold: relative offsets": ({}, HOLD),
    "hold: relative offsets, per-channel noise": ({"noise_scale": list(RELATIVE_NOISE)}, HOLD),
    "excursion penalty": ({}, SHAPED),
    "hold, excursion penalty": ({}, {**HOLD, **SHAPED}),
    "hold, excursion penalty, per-channel noise": ({"noise_scale": list(RELATIVE_NOISE)}, {**HOLD, **SHAPED}),
}


def config(variant: str, episodes: int, seed: int) -> TrainConfig:
    """The variant's run: GDMTD3, flat, formation mode, phase observation, no demonstrations."""
    agent, env = VARIANTS[variant]
    return TrainConfig(
        algo="gdmtd3",
        episodes=episodes,
        seed=seed,
        eval_every=0,
        eval_episodes=5,
        checkpoint_every=25,
        env={"action_mode": "formation", "observation": "phase", **env},
        agent={"learning_starts": 1000, **agent},
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default="runs/from_scratch")
    args = p.parse_args()
    torch.set_num_threads(1)
    folders = {
        (v, s): Path(args.out) / f"{v.replace(' ', '_').replace(',', '').replace(':', '')}_s{s}"
        for v in args.variants
        for s in args.seeds
    }
    specs = [RunSpec(f"{v} s{s}", config(v, args.episodes, s).to_dict(), str(f)) for (v, s), f in folders.items()]
    run_all(specs, jobs=args.jobs, progress=True)
    swarm = config("plain", 1, 0).swarm_config()
    laa = evaluate_deployment("laa", swarm, args.eval_episodes, seed_base=VALIDATION_SEED_BASE)
    laa_secrecy = laa["secrecy_rate"]["mean"]
    print(
        "| variant | seed | secrecy (bps/Hz) | x LAA | energy (J) | reward / episode | collisions | out of area | wall (s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    print(
        f"| LAA | | {laa_secrecy:.3f} | 1.00 | {laa['energy_j']['mean']:.0f} | {laa['reward']['mean']:.1f} | "
        f"{laa['collisions']['mean']:.2f} | {laa['out_of_area']['mean']:.1f} | |"
    )
    for (v, s), folder in folders.items():
        env, agent, _ = load_trained(folder)
        agent.seed_evaluation()
        r = summarise(evaluate(env, lambda o: agent.act(o, explore=False), args.eval_episodes, VALIDATION_SEED_BASE))
        wall = (folder / "progress.csv").read_text().splitlines()[-1].split(",")[9]
        print(
            f"| {v} | {s} | {r['secrecy_rate']['mean']:.3f} | {r['secrecy_rate']['mean'] / laa_secrecy:.2f} | "
            f"{r['energy_j']['mean']:.0f} | {r['reward']['mean']:.1f} | {r['collisions']['mean']:.2f} | "
            f"{r['out_of_area']['mean']:.1f} | {float(wall):.0f} |"
        )


if __name__ == "__main__":
    main()
