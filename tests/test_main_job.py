"""train.main_job: the `make run` job end to end on a tiny budget, with the optimiser's ceiling."""

import csv
import dataclasses
import json
import re

import numpy as np
import pytest

from train.main_job import (
    CAUSAL,
    CLONE,
    DEMONSTRATOR,
    MISSION,
    MISSION_BASE,
    ORACLE,
    PAPER,
    PLANNED,
    PLANNED_CLONE,
    RECIPE,
    SHIELD_CLEARANCE_M,
    clone_config,
    error_aware_recipe_config,
    recipe_at_size,
    recipe_config,
    run_main_job,
)

#: The smallest job that still trains and evaluates every row: one episode of each follow-up, one evaluation.
TINY_JOB = dict(
    eval_episodes=1,
    progress=False,
    optimizer_episodes=0,
    weight_iterations=2,
    jobs=1,
    mission_episodes=1,
    planner_episodes=1,
    planned_clone_episodes=1,
    mission_base_episodes=1,
    mission_refine_steps=2,  # the deployment refinement's path, at a test's cost
)


def test_main_job_writes_its_files_and_the_ceilings_top_every_policy(tmp_path):
    kwargs = dict(
        episodes=2,
        recipe_episodes=2,
        mission_episodes=2,
        planner_episodes=2,
        planned_clone_episodes=2,
        mission_base_episodes=1,
        mission_refine_steps=2,
        eval_episodes=2,
        progress=False,
        optimizer_episodes=1,
        optimizer_args=dict(candidates=16, restarts=2, iterations=2),
        weight_iterations=5,
        jobs=1,  # the runner's two-process pool is tests/test_runner.py's; the job's code is the same for any jobs
    )
    out = run_main_job(tmp_path, **kwargs)
    for name in ("results.md", "results.csv", "results.json", "curves.png", "comparison.png"):
        assert (out / name).stat().st_size > 0, name
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    secrecy = {r["policy"]: float(r["mean"]) for r in rows if r["metric"] == "secrecy_rate"}
    fraction = {r["policy"]: float(r["mean"]) for r in rows if r["metric"] == "fraction_of_causal"}
    assert set(secrecy) == {
        PAPER,
        RECIPE,
        CLONE,
        PLANNED_CLONE,
        MISSION_BASE,
        MISSION,
        PLANNED,
        "random",
        "LAA",
        "PAA",
        "CAA",
        "end-fire binomial line",
        "line + optimal weights",
        "grid + optimal weights",
        "cube + optimal weights",
        CAUSAL,
        ORACLE,
        DEMONSTRATOR.format(pattern="thue-morse"),
    }
    # The causal controller tops everything but the oracle (measured: 8.8 bps/Hz vs at most ~7 for the rest).
    assert fraction[CAUSAL] == 1.0
    assert all(v < 1.0 for k, v in fraction.items() if k not in (CAUSAL, ORACLE))
    md = (out / "results.md").read_text()
    listed = md.split("as a fraction of the per-step optimiser's: ")[1].split(".\n")[0]
    assert f"{PAPER} " in listed and f"{CAUSAL} " in listed
    assert "LAA's" in md
    machine = json.loads((out / "results.json").read_text())["machine"]  # which CPU and versions gave the table
    assert machine["packages"]["numpy"] == np.__version__ and machine["cpu"] and machine["cpu_count"] >= 1
    # A second call finds both runs finished and reports their own training time, not the call's.
    trained = re.findall(r"Training took (\d+) s", md)
    md2 = (run_main_job(tmp_path, **kwargs) / "results.md").read_text()
    assert re.findall(r"Training took (\d+) s", md2) == trained


def test_main_job_rejects_more_optimiser_episodes_than_evaluation_episodes(tmp_path):
    with pytest.raises(ValueError, match="optimizer_episodes"):
        run_main_job(tmp_path, episodes=1, eval_episodes=1, optimizer_episodes=2, progress=False)
    assert not any(tmp_path.iterdir())  # nothing was trained


def test_run_takes_torch_threads_and_passes_them_to_the_training_config(monkeypatch, tmp_path):
    import train.main_job as main_job
    from train.cli import main
    from train.config import TrainConfig

    seen = {}
    monkeypatch.setattr(main_job, "run_main_job", lambda out, **kwargs: seen.update(kwargs))
    assert main(["run", "--out", str(tmp_path), "--torch-threads", "2", "--mission-episodes", "120"]) == 0
    assert seen["torch_threads"] == 2 and seen["mission_episodes"] == 120
    assert main_job.main_job_config(torch_threads=2).torch_threads == 2
    assert main_job.main_job_config().torch_threads == TrainConfig().torch_threads
    with pytest.raises(SystemExit) as exc:
        main(["run", "--out", str(tmp_path), "--torch-threads", "0"])
    assert exc.value.code == 2


def test_an_interrupted_main_job_resumed_gives_the_uninterrupted_numbers(tmp_path):
    # Both runs keep their replay buffers (and the recipe its demonstrations) in the checkpoint, so a job
    # stopped with updates behind both learners (GDMTD3 learns from episode 11, the recipe from episode 2) and
    # run again one episode further equals one that trained that far at once.  One job (in this process).
    stop = {"gdmtd3": 11, "recipe": 2}
    run_main_job(tmp_path / "resumed", episodes=stop["gdmtd3"], recipe_episodes=stop["recipe"], **TINY_JOB)
    further = dict(episodes=stop["gdmtd3"] + 1, recipe_episodes=stop["recipe"] + 1, **TINY_JOB)
    resumed = run_main_job(tmp_path / "resumed", **further)
    straight = run_main_job(tmp_path / "straight", **further)
    for name in ("gdmtd3", "recipe"):
        a = (resumed / name / "progress.csv").read_text().splitlines()
        b = (straight / name / "progress.csv").read_text().splitlines()
        assert len(a) == len(b) == stop[name] + 2  # the header and every episode
        assert int(a[stop[name]].split(",")[2]) > 0  # updates ran before the stop, so the buffer matters
        # every column but the wall-clock ones
        cut = lambda row: [v for i, v in enumerate(row.split(",")) if i not in (9, 10)]  # noqa: E731
        assert [cut(r) for r in a] == [cut(r) for r in b]
    rows = lambda out: [r for r in (out / "results.csv").read_text().splitlines() if "secrecy_rate" in r]  # noqa: E731
    assert rows(resumed) == rows(straight)  # the mission's fine-tune too: retrained from the clone that trained on


def test_a_finished_job_asked_for_more_mission_episodes_trains_only_the_mission_again(tmp_path):
    """The longer run of the mission (``swarmcb run --mission-episodes N`` on a finished job): the mission is
    trained again for N episodes from its base, and every other run is left as it was."""
    out = run_main_job(tmp_path, episodes=1, recipe_episodes=1, **TINY_JOB)
    logs = {p.parent.name: p.read_text() for p in out.glob("*/progress.csv")}
    run_main_job(tmp_path, episodes=1, recipe_episodes=1, **{**TINY_JOB, "mission_episodes": 2})
    after = {p.parent.name: p.read_text() for p in out.glob("*/progress.csv")}
    assert set(after) == set(logs) and "mission" in after
    assert {name for name in logs if after[name] != logs[name]} == {"mission"}
    assert len(after["mission"].splitlines()) == 3  # the header and two episodes


def test_main_job_runs_at_another_swarm_size(tmp_path):
    """``swarmcb run --uavs K``: every policy at K (here 4, the demonstrator's Thue-Morse pattern at its smallest)."""
    out = run_main_job(tmp_path, episodes=1, recipe_episodes=1, num_uavs=4, **TINY_JOB)
    report = json.loads((out / "results.json").read_text())
    assert {name: cfg["env"].get("num_uavs") for name, cfg in report["configs"].items()} == {
        PAPER: 4,
        RECIPE: 4,
        CLONE: 4,
        PLANNED_CLONE: 4,
        MISSION_BASE: 4,
        MISSION: 4,
        PLANNED: 4,
    }
    assert "K = 4" in (out / "results.md").read_text()
    with pytest.raises(ValueError, match="num_uavs must be an integer >= 2"):
        run_main_job(tmp_path / "bad", num_uavs=1)


def test_beyond_eight_uavs_the_recipe_takes_the_shield_a_closer_line_and_more_updates():
    """recipe_at_size: at K <= 8 the recipe as it is; beyond, the shield, the teacher's spacing margin 0.5 m up to
    16 UAVs and 0.2 m beyond (the 32-UAV line at 1 m, 46.5 m long, would not fit the 40 m area), and 3 updates
    per env step with the learning rate decaying over all of them."""
    for make in (recipe_config, clone_config):
        base = make(10)
        assert recipe_at_size(base, 8) == base.at_size(8)
        k16, k32 = recipe_at_size(base, 16), recipe_at_size(base, 32)
        assert k16.shield == k32.shield == SHIELD_CLEARANCE_M
        assert (k16.demonstrator["spacing_margin"], k32.demonstrator["spacing_margin"]) == (0.5, 0.2)
        assert k16.agent["updates_per_step"] == 3.0
        assert k16.agent["lr_decay_updates"] == 3 * base.agent["lr_decay_updates"]
        assert k32.swarm_config().num_uavs == 32
        assert (32 - 1) * (k32.swarm_config().min_separation + 1.0) > 40.0


def test_the_error_aware_recipe_plans_for_the_world_it_trains_in_and_names_a_bad_error():
    """error_aware_recipe_config: the world carries the error, the teacher (its clone's labels) places the swarm by
    the expected secrecy under that error with the travel cost, in the factored mode behind the shield."""
    cfg = error_aware_recipe_config(10, {"position_error_std_m": 0.01}, seed=3)
    swarm, teacher = cfg.swarm_config(), cfg.make_demonstrator()
    assert swarm.position_error_std_m == 0.01 and swarm.formation_phases == "factored" and cfg.seed == 3
    assert teacher.controller.error_aware and teacher.controller.travel_cost == 0.005
    assert cfg.shield == SHIELD_CLEARANCE_M
    with pytest.raises(ValueError, match="position_error_m"):
        error_aware_recipe_config(10, {"position_error_m": 0.01})
    with pytest.raises(ValueError, match="above 0"):
        error_aware_recipe_config(10, {"phase_error_std_rad": 0.0})


def test_beyond_sixteen_uavs_the_recipe_trains_on_short_episodes_and_is_judged_on_the_scenarios():
    """recipe_at_size beyond 16 UAVs: episodes of 25 slots, four times as many (the same 100 x episodes slots,
    checkpoints and evaluations at the same slots), while every evaluation env flies the scenario's 100; at 16 the
    episodes are the scenario's.  The evaluation env of a run folder (load_trained) flies 100 slots to the end."""
    base = clone_config(10)
    k16, k32 = recipe_at_size(base, 16), recipe_at_size(base, 32)
    assert (k16.episodes, k16.swarm_config().episode_length, k16.eval_episode_length) == (10, 100, None)
    assert (k32.episodes, k32.swarm_config().episode_length, k32.eval_episode_length) == (40, 25, 100)
    assert (k32.checkpoint_every, k32.eval_every) == (4 * base.checkpoint_every, 4 * base.eval_every)
    assert k32.episodes * k32.swarm_config().episode_length == 100 * base.episodes
    assert k32.evaluation_swarm_config().episode_length == 100
    from train.loop import make_env

    env = make_env(k32, evaluation=True)
    env.reset(seed=0)
    hold = np.zeros((env.num_agents, env.act_dim))
    steps, done = 0, False
    while not done:
        _obs, _r, terminated, truncated, _info = env.step(hold)
        done, steps = terminated or truncated, steps + 1
    assert steps == 100
    assert make_env(k32).config.episode_length == 25
    from train.config import ConfigError

    with pytest.raises(ConfigError, match="eval_episode_length must be an integer >= 1"):
        dataclasses.replace(base, eval_episode_length=0)
