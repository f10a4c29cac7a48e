"""train.experiments: every paper experiment end to end on a tiny budget, skipping, bad input."""

import argparse
import csv
import json

import pytest

from train.config import ConfigError
from train.experiments import EXPERIMENTS, PAPER, QUICK, add_experiment_parser, prepare_experiment

# Shrinks every run: 3 episodes of 5 slots, updates after 5 transitions, one seed.
TINY = [
    "episodes=3",
    "env.episode_length=5",
    "eval_every=1",
    "eval_episodes=2",
    "checkpoint_every=1",
    "agent.learning_starts=5",
    "agent.batch_size=8",
    "experiment.seeds=[0]",
    "experiment.optimizer_episodes=1",
    "optimizer.candidates=8",
    "optimizer.restarts=2",
    "optimizer.iterations=3",
]
# Per experiment: K=2 unless it sets K itself, and short lists of the compared values.
EXTRA = {
    "deployments": ["env.num_uavs=2"],
    "drl": ["env.num_uavs=2"],
    "seeds": ["env.num_uavs=2", "experiment.values=[0,1]"],
    "schedules": ["env.num_uavs=2", "experiment.values=vp,cosine"],
    "steps": ["env.num_uavs=2", "experiment.values=[1,2]"],
    "uavs": ["experiment.values=[2,3]"],
    "settings": ["env.num_uavs=2"],
}
RUNS = {
    "deployments": ["gdmtd3-s0"],
    "drl": ["gdmtd3-s0", "td3-s0", "ddpg-s0", "sac-s0", "ppo-s0", "transformer_td3-s0"],
    "seeds": ["gdmtd3-s0", "gdmtd3-s1"],
    "schedules": ["schedule-vp-s0", "schedule-cosine-s0"],
    "steps": ["T1-s0", "T2-s0"],
    "uavs": ["K2-s0", "K3-s0"],
    "settings": ["flat-s0", "ctde-s0", "independent-s0"],
}


def parser():
    p = argparse.ArgumentParser(prog="swarmcb")
    add_experiment_parser(p.add_subparsers(dest="command", required=True))
    return p


def argv(name, out, extra=()):
    items = ["experiment", name, "--preset", "quick", "--out", str(out), "--jobs", "1", "--no-progress"]
    for item in [*TINY, *EXTRA[name], *extra]:
        items += ["--set", item]
    return items


def file_mtimes(folder):
    return {p: p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()}


def run_cli(name, out, capsys):
    args = parser().parse_args(argv(name, out))
    assert args.func(args) == 0
    return json.loads((out / "experiment.json").read_text()), capsys.readouterr().out


@pytest.mark.parametrize("name", list(EXPERIMENTS))
def test_experiment_end_to_end_on_a_tiny_budget(name, tmp_path, capsys):
    out = tmp_path / name
    report, printed = run_cli(name, out, capsys)
    assert "quick preset" in printed and str(out) in printed
    assert sorted(r["name"] for r in report["runs"]) == sorted(RUNS[name])
    assert all(r["status"] == "done" and r["final_episode"] == 3 for r in report["runs"])  # episodes=3 wins
    for f in ("summary.md", "results.csv", "runs.csv", "experiment.json"):
        assert (out / f).stat().st_size > 0
    figures = (
        ["deployments.png"]
        if name == "deployments"
        else ["curves_reward.png", "curves_secrecy_rate.png", "curves_energy_j.png", "final.png"]
    )
    for f in figures:
        assert (out / f).stat().st_size > 1000, f
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    md = (out / "summary.md").read_text()
    if name == "deployments":
        assert [r["policy"] for r in rows] == [
            "gdmtd3",
            "random",
            "laa",
            "paa",
            "caa",
            "endfire_binomial",
            "line_opt",
            "grid_opt",
            "cube_opt",
            "causal",
            "optimizer",
        ]
        assert float(rows[-1]["fraction_of_optimizer"]) == pytest.approx(1.0)
        assert all(r["fraction_of_optimizer"] != "" for r in rows)
        causal = {r["policy"]: float(r["fraction_of_causal"]) for r in rows}
        assert causal["causal"] == pytest.approx(1.0)
        assert "secrecy / optimiser" in md and "secrecy / causal ceiling" in md
        assert len(list(out.glob("causal-*.json"))) == 2  # all evaluation episodes, and the optimiser's subset
    else:
        assert len(rows) == len(RUNS[name]) and all(r["finished"] == "1" for r in rows)
        # Every learned group against the optimiser of its own scenario (uavs: one per K).
        for r in rows:
            assert float(r["optimizer_secrecy"]) > 0
            ratio = float(r["secrecy_on_optimizer_episodes"]) / float(r["optimizer_secrecy"])
            assert float(r["fraction_of_optimizer"]) == pytest.approx(ratio, rel=1e-4)  # 6 digits in the CSV
        assert len(list(out.glob("optimizer-*.json"))) == (2 if name == "uavs" else 1)
        assert "secrecy / optimiser" in md and "secrecy / causal" in md
        for r in rows:  # the causal ceiling of the group's own scenario and evaluation episodes
            assert float(r["fraction_of_causal"]) == pytest.approx(
                float(r["secrecy_rate_mean"]) / float(r["causal_secrecy"]), rel=1e-4
            )
    for run in report["runs"]:
        saved = json.loads((out / "runs" / run["name"] / "config.json").read_text())
        assert saved["episodes"] == 3 and saved["env"]["episode_length"] == 5
        assert saved["env"]["num_uavs"] == (int(run["name"][1]) if name == "uavs" else 2)
        if saved["algo"] != "ppo":
            assert saved["agent"]["learning_starts"] == 5  # --set wins over the preset's 1000
        else:
            assert "learning_starts" not in saved["agent"]  # agent.* keys go only where they exist
    if name == "steps":
        assert {
            json.loads((out / "runs" / r / "config.json").read_text())["agent"]["denoising_steps"] for r in RUNS[name]
        } == {1, 2}


def test_second_call_skips_the_finished_runs(tmp_path, capsys):
    out = tmp_path / "schedules"
    run_cli("schedules", out, capsys)
    before = file_mtimes(out / "runs")
    optimizer_mtime = next(out.glob("optimizer-*.json")).stat().st_mtime_ns
    report, _ = run_cli("schedules", out, capsys)
    assert [r["status"] for r in report["runs"]] == ["skipped", "skipped"]
    assert file_mtimes(out / "runs") == before  # the finished run folders are untouched
    cached = list(out.glob("optimizer-*.json"))
    assert len(cached) == 1 and cached[0].stat().st_mtime_ns == optimizer_mtime  # not measured again
    assert (out / "curves_reward.png").exists() and "| vp | 1/1 |" in (out / "summary.md").read_text()


def test_unknown_name_is_a_config_error(tmp_path):
    args = parser().parse_args(["experiment", "figure9", "--out", str(tmp_path)])
    with pytest.raises(ConfigError, match="unknown experiment 'figure9'; choose from deployments, drl"):
        args.func(args)
    assert not any(tmp_path.iterdir())  # nothing was started


@pytest.mark.parametrize(
    "name, preset, overrides, message",
    [
        ("drl", "fast", [], "unknown preset 'fast'"),
        ("schedules", "quick", ["agent.schedule=vp"], "would make every group"),
        ("drl", "quick", ["algo=td3"], "would make every group"),
        ("uavs", "quick", ["env.num_uavs=2"], "would make every group"),
        ("drl", "quick", ["experiment.values=[td3,nope]"], "unknown algorithm"),
        ("drl", "quick", ["agent.nonsense=1"], "unknown agent field"),
        ("drl", "quick", ["optimizer.steps=5"], "optimizer.candidates"),
        ("drl", "quick", ["experiment.optimizer_episodes=-1"], "integer >= 0"),
        ("deployments", "quick", ["experiment.values=[1]"], "compares no values"),
        ("steps", "quick", ["experiment.wat=1"], "unknown key"),
        ("steps", "quick", ["experiment.values=[1,1]"], "no repeats"),
    ],
)
def test_bad_input_is_a_one_line_config_error(name, preset, overrides, message):
    with pytest.raises(ConfigError, match=message) as info:
        prepare_experiment(name, preset, overrides=overrides)
    assert "\n" not in str(info.value)


def test_presets_paper_is_table_iii_and_quick_fits_half_an_hour():
    for name in EXPERIMENTS:
        paper = prepare_experiment(name, "paper", jobs=2)
        assert {s.config["episodes"] for s in paper.specs} == {8000}
        assert all(s.config["env"].get("num_uavs", 8) == 8 for s in paper.specs) or name == "uavs"
        assert all("learning_starts" not in s.config["agent"] for s in paper.specs)  # Table III defaults
        quick = prepare_experiment(name, "quick", jobs=2)
        assert quick.estimate_s <= 30 * 60, (name, quick.estimate_s)
        assert QUICK[name].episodes < PAPER[name].episodes
    assert PAPER["steps"].values == tuple(range(1, 11)) and QUICK["steps"].values == (1, 2, 4, 6, 10)
    assert PAPER["uavs"].values == (4, 8, 12, 16)
    # The seeds experiment draws one group per seed.
    seeds = prepare_experiment("seeds", "quick", overrides=["experiment.seeds=[3,5]"])
    assert sorted(s.config["seed"] for s in seeds.specs) == [3, 5]
