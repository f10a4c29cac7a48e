"""The swarmcb CLI end to end on tiny configs, including resume and the error cases."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from train.cli import main

TINY = [
    "--uavs",
    "2",
    "--set",
    "env.episode_length=10",
    "--set",
    "agent.learning_starts=20",
    "--set",
    "agent.batch_size=16",
    "--eval-every",
    "2",
    "--eval-episodes",
    "1",
    "--checkpoint-every",
    "1",
    "--no-progress",
]


def rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_train_eval_plot_baselines_in_a_subprocess(tmp_path, capsys):
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "train.cli"]
    out = subprocess.run(
        cmd + ["train", "--algo", "td3", "--episodes", "3", "--out", str(run)] + TINY,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert {"config.json", "progress.csv", "eval.csv", "checkpoint.pt"} <= {p.name for p in run.iterdir()}
    progress = rows(run / "progress.csv")
    assert [int(r["episode"]) for r in progress] == [1, 2, 3]
    assert int(progress[-1]["env_steps"]) == 30 and int(progress[-1]["updates"]) == 30 - 20 + 1
    config = json.loads((run / "config.json").read_text())
    assert config["env"]["num_uavs"] == 2 and config["agent"]["batch_size"] == 16
    assert config["agent"]["gamma"] == 0.9  # resolved: every hyper-parameter, not just the overrides

    assert main(["eval", str(run), "--episodes", "2"]) == 0  # the rest in this process: the entry point is tested
    ev = json.loads((run / "eval.json").read_text())
    assert ev["eval_episodes"] == 2 and set(ev["metrics"]) >= {"secrecy_rate", "energy_j", "reward", "collisions"}
    assert "secrecy rate" in capsys.readouterr().out

    assert main(["plot", str(run), "--metric", "energy_j", "--out", str(tmp_path / "e.png")]) == 0
    assert (tmp_path / "e.png").stat().st_size > 1000
    assert (
        main(
            [
                "baselines",
                "--uavs",
                "2",
                "--set",
                "env.episode_length=5",
                "--episodes",
                "2",
                "--out",
                str(tmp_path / "base"),
            ]
        )
        == 0
    )
    base = json.loads((tmp_path / "base" / "baselines.json").read_text())
    assert set(base["metrics"]) == {
        "random",
        "laa",
        "paa",
        "caa",
        "endfire_binomial",
        "line_opt",
        "grid_opt",
        "cube_opt",
        "causal",
    }


def test_resume_continues_counters_and_appends_to_the_log(tmp_path):
    run = tmp_path / "run"
    assert main(["train", "--algo", "td3", "--episodes", "2", "--save-buffer", "--out", str(run)] + TINY) == 0
    updates_before = int(rows(run / "progress.csv")[-1]["updates"])
    # A crash after the checkpoint: an extra finished row and a torn line that the checkpoint does not cover.
    with open(run / "progress.csv", "a") as fh:
        fh.write("3,30,11,1.0,0.5,1000,0,0,0,9.9,10\n4,40,2")
    assert main(["train", "--resume", str(run), "--episodes", "4", "--no-progress"]) == 0
    progress = rows(run / "progress.csv")
    assert [int(r["episode"]) for r in progress] == [1, 2, 3, 4]
    assert int(progress[2]["updates"]) == updates_before + 10  # one update per new transition
    assert float(progress[2]["wall_time_s"]) != 9.9  # the stale row was replaced


def test_toml_config_and_set_overrides(tmp_path):
    toml = tmp_path / "my.toml"
    toml.write_text(
        'algo = "ddpg"\nepisodes = 1\n[env]\nnum_uavs = 3\nepisode_length = 5\n'
        "[agent]\nlearning_starts = 5\nbatch_size = 8\n"
    )
    run = tmp_path / "run"
    assert main(["train", "--config", str(toml), "--set", "env.num_uavs=2", "--out", str(run), "--no-progress"]) == 0
    config = json.loads((run / "config.json").read_text())
    assert config["algo"] == "ddpg" and config["env"]["num_uavs"] == 2 and config["env"]["episode_length"] == 5


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "--algo", "alphazero", "--out", "{tmp}/a"], "alphazero"),
        (["train", "--set", "env.num_drones=3", "--out", "{tmp}/b"], "num_drones"),
        (["train", "--set", "agent.learning_rate=3", "--out", "{tmp}/c"], "learning_rate"),
        (["train", "--set", "env.max_transmit_power=-1", "--out", "{tmp}/d"], "max_transmit_power"),
        (["train", "--episodes", "-5", "--out", "{tmp}/e"], "episodes"),
        (["train", "--config", "{tmp}/missing.toml", "--out", "{tmp}/f"], "missing.toml"),
        (["eval", "{tmp}/nowhere"], "nowhere"),
    ],
)
def test_bad_input_is_one_line_exit_2_no_traceback(tmp_path, argv, message, capsys):
    # In this process (an interpreter per case costs seconds of torch import); the entry point as a user
    # starts it is the next test's.
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    try:
        code = main(argv)
    except SystemExit as stop:  # argparse's own errors
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and "Traceback" not in err
    assert len([ln for ln in err.splitlines() if "error" in ln]) == 1


def test_bad_input_from_the_command_line_is_one_line_exit_2(tmp_path):
    argv = ["train", "--set", "env.num_drones=3", "--out", str(tmp_path / "b")]
    out = subprocess.run([sys.executable, "-m", "train.cli"] + argv, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert "num_drones" in out.stderr and "Traceback" not in out.stderr
    assert len([ln for ln in out.stderr.splitlines() if "error" in ln]) == 1


def test_checkpoint_from_another_swarm_size_and_existing_run_are_rejected(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--algo", "td3", "--episodes", "1", "--out", str(run)] + TINY) == 0
    capsys.readouterr()
    assert main(["eval", str(run), "--uavs", "3"]) == 2
    assert "num_uavs" in capsys.readouterr().err
    assert main(["train", "--algo", "td3", "--episodes", "1", "--out", str(run)] + TINY) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["train", "--resume", str(run), "--set", "env.num_uavs=3", "--no-progress"]) == 2
    assert "env" in capsys.readouterr().err


def test_num_envs_collects_batches_with_one_update_per_transition(tmp_path):
    run = tmp_path / "vec"
    assert main(["train", "--algo", "td3", "--episodes", "5", "--num-envs", "2", "--out", str(run)] + TINY) == 0
    progress = rows(run / "progress.csv")
    assert [int(r["episode"]) for r in progress] == [1, 2, 3, 4, 5]  # the last batch of 2 logs only episode 5
    # 3 batches x 2 envs x 10 slots = 60 transitions; updates from the 20th on: 60 - 20 + 2 (the crossing batch)
    assert int(progress[-1]["updates"]) == 42
    run2 = tmp_path / "ups"
    assert (
        main(["train", "--algo", "td3", "--episodes", "3", "--updates-per-step", "2", "--out", str(run2)] + TINY) == 0
    )
    assert int(rows(run2 / "progress.csv")[-1]["updates"]) == 2 * (30 - 20 + 1)
    assert (
        main(
            [
                "train",
                "--setting",
                "ctde",
                "--algo",
                "td3",
                "--num-envs",
                "2",
                "--reward",
                "difference",
                "--out",
                str(tmp_path / "bad"),
            ]
            + TINY
        )
        == 2
    )
    for setting in ("ctde", "independent"):
        run3 = tmp_path / setting
        assert (
            main(
                [
                    "train",
                    "--setting",
                    setting,
                    "--algo",
                    "td3",
                    "--episodes",
                    "4",
                    "--num-envs",
                    "2",
                    "--out",
                    str(run3),
                ]
                + TINY
            )
            == 0
        )
        progress = rows(run3 / "progress.csv")
        assert len(progress) == 4 and int(progress[-1]["updates"]) > 0


def test_benchmarks_quick_writes_valid_json(tmp_path):
    out = tmp_path / "bench.json"
    res = subprocess.run(
        [sys.executable, "-m", "benchmarks", "--quick", "--out", str(out)], capture_output=True, text=True, timeout=600
    )
    assert res.returncode == 0, res.stderr
    data = json.loads(out.read_text())
    assert {"gain", "env", "vec", "scale", "update", "memory"} <= set(data)
    assert data["vec"]["B=1024_env_steps_per_s"] > 0 and data["update"]["gdmtd3_updates_per_s"] > 0
    assert "| benchmark | measured | target |" in res.stdout


def test_scaling_benchmark_runs_as_a_script_and_its_kernels_agree(tmp_path):
    res = subprocess.run(
        [
            sys.executable,
            "benchmarks/scaling.py",
            "--quick",
            "--ks",
            "2",
            "4",
            "--batches",
            "1",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=Path(__file__).resolve().parent.parent,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    with open(tmp_path / "scaling.csv") as f:
        table = {(r["kind"], r["setting"], r["K"]): float(r["value"]) for r in csv.DictReader(f)}
    assert table[("env", "velocity, vector B=1", "4")] > 0 and table[("update", "GDMTD3", "4")] > 0
    if ("pair terms", "fused_max_rel_diff", "4") in table:  # a C compiler was found
        assert table[("pair terms", "fused_max_rel_diff", "4")] < 1e-12
    assert (tmp_path / "scaling.png").stat().st_size > 0 and "exponent" in (tmp_path / "scaling.md").read_text()


def test_new_user_errors_are_one_line_and_name_what_differs(tmp_path, capsys):
    import gymnasium

    import swarm_env  # noqa: F401 - registers SwarmCB-Flat-v0
    from swarm_env import FlatSwarmEnv
    from swarm_env.vector import SwarmVectorEnv

    # Unknown constructor keywords are TypeErrors in Python's wording (TorchRL's GymEnv relies on it).
    with pytest.raises(TypeError, match="unexpected keyword argument 'frameskip'"):
        FlatSwarmEnv(frameskip=4)
    with pytest.raises(TypeError, match="unexpected keyword argument 'frameskip'"):
        SwarmVectorEnv(num_envs=2, frameskip=4)
    with pytest.raises(ValueError, match="num_uavs"):
        FlatSwarmEnv(num_uavs=0)
    vec = gymnasium.make_vec("SwarmCB-Flat-v0", num_envs=3, num_uavs=2)
    assert isinstance(vec, SwarmVectorEnv) and not vec.closed
    vec.close()
    assert vec.closed
    # Resuming with another swarm names the field and both values.
    run = tmp_path / "run"
    assert main(["train", "--algo", "td3", "--episodes", "1", "--out", str(run)] + TINY) == 0
    capsys.readouterr()
    assert main(["train", "--uavs", "3", "--resume", str(run), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "env.num_uavs: 3 given, 2 in the run" in err and len(err.strip().splitlines()) == 1
    # Bad flag values: one line, exit 2 (argparse would print its whole usage block).
    for argv in (["train", "--episodes", "-5", "--out", str(tmp_path / "x")], ["train", "--uavs", "0"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        err = capsys.readouterr().err.strip().splitlines()
        assert exc.value.code == 2 and len(err) == 1 and "must be >= 1" in err[0]
    # --help lists the choices; type errors speak English.
    text = build_parser_help()
    assert "one of gdmtd3, td3, ddpg, transformer_td3, sac, ppo" in text and "one of flat, ctde, independent" in text
    assert main(["train", "--set", "episodes=abc", "--out", str(tmp_path / "y")]) == 2
    assert "episodes expects an integer, got 'abc'" in capsys.readouterr().err
    # A budget that ends before learning starts says so.
    assert (
        main(
            [
                "train",
                "--algo",
                "td3",
                "--episodes",
                "1",
                "--uavs",
                "2",
                "--set",
                "env.episode_length=5",
                "--no-progress",
                "--out",
                str(tmp_path / "short"),
            ]
        )
        == 0
    )
    assert "will never update its networks" in capsys.readouterr().out


def build_parser_help() -> str:
    from train.cli import build_parser

    return " ".join(build_parser()._subparsers._group_actions[0].choices["train"].format_help().split())


def test_ctrl_c_prints_one_line_saying_how_to_resume(monkeypatch, tmp_path, capsys):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("train.loop.train", interrupted)
    code = main(["train", "--algo", "td3", "--episodes", "1", "--out", str(tmp_path / "r")] + TINY)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 130 and len(err) == 1 and "--resume" in err[0] and str(tmp_path / "r") in err[0]


def test_help_does_not_import_torch():
    # `swarmcb --help` must be fast: the CLI module and its parser never import torch.
    code = "import sys, train.cli; train.cli.build_parser().format_help(); print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_progress_bar_gives_no_estimate_until_learning_starts(tmp_path, capsys):
    argv = [
        "train",
        "--algo",
        "td3",
        "--episodes",
        "5",
        "--uavs",
        "2",
        "--set",
        "env.episode_length=20",
        "--set",
        "agent.learning_starts=40",
        "--set",
        "agent.batch_size=16",
        "--out",
        str(tmp_path / "r"),
    ]
    assert main(argv) == 0
    frames = capsys.readouterr().err.replace("\r", "\n").splitlines()
    warm = [f for f in frames if "warm-up: no estimate yet" in f]
    learning = [f for f in frames if "/5 [" in f and "warm-up" not in f]
    assert warm and learning  # episodes 1-2 random (40 steps), then updates and an estimate
    assert all("upd_s=0" in f or "%" in f for f in warm) and "<" in learning[-1]
