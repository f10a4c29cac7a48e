"""train.compare: the settings x algorithms x seeds grid, its tables and figures, and its CLI."""

import argparse
import csv
import json

import pytest

from train.compare import add_compare_parser, build_specs, compare
from train.config import ConfigError

TINY_SETS = [
    "env.episode_length=10",
    "agent.learning_starts=20",
    "agent.batch_size=16",
    "eval_every=2",
    "eval_episodes=1",
    "checkpoint_every=1",
]


def parser():
    p = argparse.ArgumentParser(prog="swarmcb")
    add_compare_parser(p.add_subparsers(dest="command", required=True))
    return p


def file_mtimes(folder):
    return {p: p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()}


def test_compare_two_settings_then_skip_the_finished_runs(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = [
        "compare",
        "--settings",
        "flat,ctde",
        "--algos",
        "td3",
        "--seeds",
        "0",
        "--uavs",
        "2",
        "--episodes",
        "3",
        "--jobs",
        "1",
        "--out",
        str(out),
        "--no-progress",
    ]
    for item in TINY_SETS:
        argv += ["--set", item]
    args = parser().parse_args(argv)
    assert args.func(args) == 0
    printed = capsys.readouterr().out
    assert "flat/td3" in printed and "ctde/td3" in printed and str(out) in printed

    for name in ("curves_reward.png", "curves_secrecy_rate.png", "curves_energy_j.png"):
        assert (out / name).stat().st_size > 1000
    report = json.loads((out / "compare.json").read_text())
    assert [r["status"] for r in report["runs"]] == ["done", "done"]
    assert [r["name"] for r in report["runs"]] == ["flat-td3-s0", "ctde-td3-s0"]
    for run in report["runs"]:
        assert run["final_episode"] == 3 and set(run["final"]) == {"reward", "secrecy_rate", "energy_j"}
        assert run["wall_time_s"] > 0
        saved = json.loads((out / "runs" / run["name"] / "config.json").read_text())
        assert saved["setting"] == run["setting"] and saved["env"]["episode_length"] == 10
        assert saved["env"]["num_uavs"] == 2 and saved["agent"]["batch_size"] == 16
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["setting"], r["algo"]) for r in rows] == [("flat", "td3"), ("ctde", "td3")]
    assert float(rows[0]["secrecy_rate_std"]) == 0.0  # one seed
    md = (out / "results.md").read_text()
    assert "| flat/td3 | 1/1 |" in md and "Total training wall time" in md
    # The causal ceiling of the runs' own scenario and evaluation episodes, once (cached) for both groups.
    for r in rows:
        assert float(r["causal_secrecy"]) > 0
        assert float(r["fraction_of_causal"]) == pytest.approx(
            float(r["secrecy_rate_mean"]) / float(r["causal_secrecy"]), rel=1e-4
        )
    assert len(list(out.glob("causal-*.json"))) == 1 and "of causal ceiling" in md

    before = file_mtimes(out / "runs")
    args = parser().parse_args(argv)
    assert args.func(args) == 0
    again = json.loads((out / "compare.json").read_text())
    assert [r["status"] for r in again["runs"]] == ["skipped", "skipped"]
    assert file_mtimes(out / "runs") == before  # skipped runs' folders are untouched
    assert again["groups"] == report["groups"]  # the same table from the same folders
    assert (out / "results.md").read_text().split("| run |")[0] == md.split("| run |")[0]


def test_compare_function_with_a_base_mapping(tmp_path):
    base = {
        "env": {"episode_length": 10},
        "agent": {"learning_starts": 20, "batch_size": 16},
        "eval_every": 0,
        "eval_episodes": 1,
    }
    report = compare(["flat"], ["td3"], [0, 1], uavs=2, episodes=2, out=tmp_path, jobs=1, base=base)
    assert [g["finished"] for g in report["groups"]] == [2]
    assert all(r["final_episode"] == 2 for r in report["runs"])  # eval_every=0: only the final evaluation
    assert report["total_train_wall_time_s"] == pytest.approx(sum(r["wall_time_s"] for r in report["runs"]))


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--settings", "flat,hierarchical"], "hierarchical"),
        (["--algos", "td3,dqn"], "dqn"),
        (["--algos", ""], "algos"),
        (["--seeds", "0,,1"], "seeds"),
        (["--seeds", "0,x"], "seeds"),
        (["--seeds", "0,-1"], "seed"),
        (["--seeds", "1,1"], "repeats"),
        (["--uavs", "0"], "uavs"),
        (["--episodes", "-5"], "episodes"),
        (["--jobs", "0"], "jobs"),
        (["--set", "seed=3"], "--seeds"),
        (["--set", "env.no_such_field=1"], "no_such_field"),
        (["--set", "agent.batch_size=big"], "batch_size"),
        (["--ray-address", "127.0.0.1:6379"], "--backend ray"),
    ],
)
def test_bad_input_is_a_one_line_config_error(tmp_path, argv, message):
    args = parser().parse_args(["compare", "--settings", "flat", "--out", str(tmp_path)] + argv)
    with pytest.raises(ConfigError, match=message) as info:
        args.func(args)
    assert "\n" not in str(info.value)
    assert not (tmp_path / "runs").exists()  # nothing started


def test_specs_name_their_folders_and_apply_overrides_per_algorithm(tmp_path):
    specs = build_specs(
        ["flat"],
        ["gdmtd3", "td3"],
        [0, 2],
        uavs=3,
        episodes=7,
        out=tmp_path,
        base={"agent": {"learning_starts": 50}},
        overrides=["agent.batch_size=8"],
    )
    assert [s.name for s in specs] == ["flat-gdmtd3-s0", "flat-gdmtd3-s2", "flat-td3-s0", "flat-td3-s2"]
    assert specs[3].run_dir == str(tmp_path / "runs" / "flat-td3-s2")
    assert all(s.config["agent"] == {"learning_starts": 50, "batch_size": 8} for s in specs)
    assert all(s.config["env"]["num_uavs"] == 3 and s.config["episodes"] == 7 for s in specs)
    assert [s.config["seed"] for s in specs] == [0, 2, 0, 2]
