"""``swarmcb``: train, evaluate, run baselines, plot, and the main job.

    swarmcb train --algo gdmtd3 --uavs 8 --episodes 8000 --seed 0 --out runs/gdm8
    swarmcb train --config my.toml --resume runs/gdm8
    swarmcb eval runs/gdm8 --episodes 50
    swarmcb baselines --uavs 8 --episodes 50 --out runs/base
    swarmcb plot runs/gdm8 runs/td3_8 --metric secrecy_rate
    swarmcb compare --settings flat,ctde,independent --algos gdmtd3,td3 --uavs 8 --seeds 0,1 --out runs/cmp
    swarmcb experiment deployments --preset quick # one of the paper's experiments
    swarmcb run                                   # the main job (make run)

Bad input (an unknown algorithm or config key, a negative count, a checkpoint
from another swarm size) prints one line naming the problem and exits 2.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any, Sequence

from agents.algorithms import ALGORITHMS
from train.compare import add_compare_parser
from train.config import (
    REWARD_MODES,
    SETTINGS,
    TRAIN_FIELDS,
    ConfigError,
    TrainConfig,
    apply_overrides,
    from_mapping,
    load_toml,
)
from train.experiments import add_experiment_parser
from train.logs import write_json

_FLAG_FIELDS = [name for name in TRAIN_FIELDS if name not in ("env", "agent", "demonstrator")]


def _count(minimum: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    return parse


def _ratio(text: str) -> float:
    """A finite number > 0 (an update-to-data ratio such as 2 or 0.25)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def _add_config_flags(p: argparse.ArgumentParser, names: Sequence[str] = tuple(_FLAG_FIELDS)) -> None:
    p.add_argument("--config", help="TOML file with TrainConfig fields and [env] / [agent] tables")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override any field: episodes=100, env.num_uavs=4, agent.batch_size=64 (repeatable)",
    )
    p.add_argument("--uavs", type=_count(1), help="shorthand for --set env.num_uavs=N")
    if "episodes" in names:
        p.add_argument(
            "--updates-per-step",
            type=_ratio,
            metavar="RATIO",
            help="updates per env transition, e.g. 2 or 0.25 (one update per 4 transitions); "
            "shorthand for --set agent.updates_per_step=RATIO",
        )
    for name in names:
        default = TRAIN_FIELDS[name].default
        flag = "--" + name.replace("_", "-")
        if isinstance(default, bool) and default:
            p.add_argument(
                "--no-" + name.replace("_", "-"),
                dest=name,
                action="store_const",
                const="false",
                default=None,
                help=f"set TrainConfig.{name} to false (default {default})",
            )
        elif isinstance(default, bool):
            p.add_argument(
                flag,
                dest=name,
                action="store_const",
                const="true",
                default=None,
                help=f"TrainConfig.{name} (default {default})",
            )
        elif isinstance(default, int):
            minimum = 1 if name in ("episodes", "torch_threads", "checkpoint_every", "num_envs") else 0
            p.add_argument(
                flag, dest=name, type=_count(minimum), default=None, help=f"TrainConfig.{name} (default {default})"
            )
        else:
            choices = _CHOICES.get(name)
            listed = f": one of {', '.join(choices)}" if choices else ""
            p.add_argument(
                flag,
                dest=name,
                default=None,
                metavar=name.upper(),
                help=f"TrainConfig.{name}{listed} (default {default})",
            )


def _assignments(args: argparse.Namespace) -> list[str]:
    out = []
    for name in _FLAG_FIELDS:
        if args.command == "baselines" and name == "episodes":
            continue  # there --episodes counts evaluation episodes
        value = getattr(args, name, None)
        if value is not None:
            out.append(f"{name}={value}")
    if args.uavs is not None:
        out.append(f"env.num_uavs={args.uavs}")
    if getattr(args, "updates_per_step", None) is not None:
        out.append(f"agent.updates_per_step={args.updates_per_step}")
    return out + list(args.overrides)


def config_from_args(args: argparse.Namespace, base: dict[str, Any] | None = None) -> TrainConfig:
    """Defaults (or ``base``) <- TOML file <- flags <- ``--set``, validated."""
    values: dict[str, Any] = dict(base or {})
    if args.config:
        toml = load_toml(args.config)
        for table in ("env", "agent"):
            if table in toml and isinstance(toml[table], dict):
                toml[table] = {**values.get(table, {}), **toml[table]}
        values.update(toml)
    flags = _assignments(args)
    # The algorithm decides which agent keys exist, so apply it before the agent.* overrides.
    algo = [a for a in flags if a.startswith("algo=")]
    values = apply_overrides(values, algo)
    values = apply_overrides(values, [a for a in flags if not a.startswith("algo=")])
    return from_mapping(values)


# --------------------------------------------------------------------------- commands
def cmd_train(args: argparse.Namespace) -> int:
    from train.loop import load_run_config, train

    if args.resume:
        saved = load_run_config(args.resume).to_dict()
        cfg = config_from_args(args, base=saved)
        out = Path(args.resume)
        if args.out and Path(args.out) != out:
            raise ConfigError("--out and --resume name different folders; --resume continues in place")
    else:
        if not args.out:
            raise ConfigError("train needs --out RUN_DIR (or --resume RUN_DIR)")
        cfg = config_from_args(args)
        out = Path(args.out)
    train(cfg, out, resume=bool(args.resume), progress=not args.no_progress)
    print(f"run folder: {out}")
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    import torch

    from train.evaluate import evaluate, format_table, summarise
    from train.loop import evaluation_policy, load_run_config, load_trained

    run = Path(args.run)
    cfg = load_run_config(run)
    if args.uavs is not None:
        cfg = cfg.at_size(args.uavs)
    torch.set_num_threads(cfg.torch_threads)
    env, agent, ck = load_trained(run, cfg)
    summary = summarise(evaluate(env, evaluation_policy(agent, cfg), args.episodes))
    name = f"{cfg.setting}/{cfg.algo} (episode {ck['episode']})"
    print(format_table({name: summary}))
    write_json(
        run / "eval.json",
        {
            "algo": cfg.algo,
            "setting": cfg.setting,
            "trained_episodes": ck["episode"],
            "eval_episodes": args.episodes,
            "metrics": summary,
        },
    )
    print(f"wrote {run / 'eval.json'}")
    return 0


def cmd_baselines(args: argparse.Namespace) -> int:
    from swarm_env.evaluation import evaluate_causal
    from train.evaluate import POLICY_LABELS, evaluate_baselines, format_table, summarise

    cfg = config_from_args(args)
    out = Path(args.out)
    swarm = cfg.evaluation_swarm_config()
    results = evaluate_baselines(swarm, args.episodes, seed=cfg.seed)
    results["causal"] = summarise(evaluate_causal(swarm, args.episodes))
    labels = {**POLICY_LABELS, "causal": "causal controller (ceiling)"}
    print(format_table({labels[k]: v for k, v in results.items()}, ceiling=results["causal"]["secrecy_rate"]["mean"]))
    write_json(
        out / "baselines.json",
        {"eval_episodes": args.episodes, "env": swarm.to_dict(), "metrics": results},
    )
    print(f"wrote {out / 'baselines.json'}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from train.plots import plot_curves

    out = Path(args.out) if args.out else Path(args.runs[0]) / f"curve_{args.metric}.png"
    try:
        path = plot_curves(args.runs, args.metric, out, window=args.window)
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    print(f"wrote {path}")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from train.main_job import run_main_job

    run_main_job(
        Path(args.out),
        episodes=args.episodes,
        seed=args.seed,
        eval_episodes=args.eval_episodes,
        progress=not args.no_progress,
        torch_threads=args.torch_threads,
        jobs=args.jobs,
        num_uavs=args.uavs,
        mission_episodes=args.mission_episodes,
    )
    return 0


# ------------------------------------------------------------------------------ parser
class _OneLineErrors(argparse.ArgumentParser):
    """argparse whose usage errors are one line (``swarmcb train: error: ...``, exit 2), like every other
    error of the CLI; ``--help`` still prints the full usage."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


_CHOICES = {"algo": ALGORITHMS, "setting": SETTINGS, "reward": REWARD_MODES}


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineErrors(prog="swarmcb", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_OneLineErrors)

    p = sub.add_parser("train", help="train an agent into a run folder")
    _add_config_flags(p)
    p.add_argument("--out", help="run folder to create")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR from its last checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("eval", help="evaluate a trained run; writes eval.json into it")
    p.add_argument("run", help="run folder")
    p.add_argument("--episodes", type=_count(1), default=50, help="seeded evaluation episodes (default 50)")
    p.add_argument(
        "--uavs",
        type=_count(1),
        help="evaluate on another swarm size (the checkpoint's, unless its policy takes any size: agent.network=set)",
    )
    p.set_defaults(func=cmd_eval)

    p = sub.add_parser(
        "baselines",
        help="evaluate the deployments (random, LAA, PAA, CAA and the null-steering ones) and the causal controller",
    )
    _add_config_flags(p, names=("seed",))
    p.add_argument("--episodes", type=_count(1), default=50, help="evaluation episodes per strategy")
    p.add_argument("--out", required=True, help="folder for baselines.json")
    p.set_defaults(func=cmd_baselines)

    p = sub.add_parser("plot", help="learning curves of one or more runs as PNG")
    p.add_argument("runs", nargs="+", help="run folders")
    p.add_argument(
        "--metric",
        default="secrecy_rate",
        help="any progress.csv column: reward, secrecy_rate, energy_j, penalty, ... or an update "
        "metric such as critic_loss, q_mean, actor_loss, alpha, entropy, kl, clip_fraction",
    )
    p.add_argument("--window", type=_count(1), default=20, help="moving-average window (episodes)")
    p.add_argument("--out", help="PNG path (default: RUN/curve_METRIC.png of the first run)")
    p.set_defaults(func=cmd_plot)

    add_compare_parser(sub)
    add_experiment_parser(sub)

    p = sub.add_parser(
        "run",
        help="the main job: the paper's GDMTD3 and the recipe against every deployment, "
        "the causal ceiling and the oracle",
    )
    p.add_argument("--out", default="results/main", help="folder for the runs and results (default results/main)")
    p.add_argument(
        "--episodes",
        type=_count(1),
        default=None,
        help="training episodes of the paper's GDMTD3 (default: the main-job budget, 100)",
    )
    p.add_argument("--seed", type=_count(0), default=0, help="training seed of both runs (default 0)")
    p.add_argument(
        "--mission-episodes",
        type=_count(1),
        default=None,
        help="fine-tuning episodes of the mission's row, GDMTD3 with a centralised critic (default 40); a finished "
        "job given another number trains that row again and evaluates",
    )
    p.add_argument("--uavs", type=_count(2), default=None, help="the swarm's size K for every policy (default 8)")
    p.add_argument(
        "--eval-episodes", type=_count(1), default=20, help="seeded evaluation episodes of every policy (default 20)"
    )
    p.add_argument(
        "--torch-threads",
        type=_count(1),
        default=None,
        help="intra-op torch threads for training (default: the training config's, 1)",
    )
    p.add_argument(
        "--jobs",
        type=_count(1),
        default=2,
        help="train the two learners at once in this many processes (default 2; 1: one after the other, in this process)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        out = getattr(args, "resume", None) or getattr(args, "out", None)
        how = f"; continue with --resume {out}" if out and args.command in ("train", "run") else ""
        if args.command == "run" and out:
            how = f"; run the same command again to resume {out}"
        print(f"swarmcb: interrupted{how} (the last checkpoint is kept)", file=sys.stderr)
        return 130
    except ConfigError as exc:
        print(f"swarmcb: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # validation errors from SwarmConfig, spaces, checkpoints
        print(f"swarmcb: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
