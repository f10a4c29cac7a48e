"""train.runner: parallel independent runs, failure isolation, skip and resume, the Ray backend."""

import csv
import time

import pytest

from train.config import ConfigError
from train.runner import RunSpec, complete_rows, is_finished, run_all

TINY = {
    "algo": "td3",
    "setting": "flat",
    "episodes": 3,
    "seed": 0,
    "eval_every": 2,
    "eval_episodes": 1,
    "checkpoint_every": 1,
    "env": {"num_uavs": 2, "episode_length": 10},
    "agent": {"learning_starts": 20, "batch_size": 16},
}


def tiny(**changes):
    return {**TINY, **changes}


def episodes_logged(run_dir):
    with open(run_dir / "progress.csv", newline="") as fh:
        return [int(r["episode"]) for r in csv.DictReader(fh)]


@pytest.mark.parametrize("jobs", [1, 2])  # in this process, and in two worker processes
def test_a_failing_run_does_not_affect_another(tmp_path, jobs):
    specs = [
        RunSpec("bad", tiny(algo="no-such-algo"), str(tmp_path / "bad")),
        RunSpec("good", tiny(), str(tmp_path / "good")),
    ]
    import torch

    caller = torch.get_num_threads()
    torch.set_num_threads(caller + 1)  # a run in this process sets its own count (1) and must put this back
    try:
        bad, good = run_all(specs, jobs=jobs)
        assert torch.get_num_threads() == caller + 1
    finally:
        torch.set_num_threads(caller)
    assert bad.status == "failed" and "no-such-algo" in bad.error and bad.name == "bad"
    assert good.status == "done" and good.error is None and good.wall_time_s > 0
    assert episodes_logged(tmp_path / "good") == [1, 2, 3]
    assert is_finished(specs[1]) and not is_finished(specs[0])


def test_a_run_of_no_evaluation_episodes_never_evaluates_and_is_finished(tmp_path):
    """eval_episodes=0: no evaluation row (never a row of NaN from zero episodes), every training episode logged,
    and the finished run is recognised as finished (so a caller that evaluates it itself does not retrain it)."""
    run = tmp_path / "run"
    spec = RunSpec("r", tiny(eval_episodes=0), str(run))
    assert [r.status for r in run_all([spec], jobs=1)] == ["done"]
    assert episodes_logged(run) == [1, 2, 3]
    assert complete_rows(run / "eval.csv") == []
    assert is_finished(spec)
    assert not is_finished(RunSpec("r", tiny(eval_episodes=0, episodes=4), str(run)))


def test_a_partial_run_resumes_and_a_finished_one_is_skipped(tmp_path):
    run = tmp_path / "run"
    short = RunSpec("r", tiny(episodes=2), str(run))
    assert [r.status for r in run_all([short], jobs=1)] == ["done"]
    assert episodes_logged(run) == [1, 2]

    # Asking for more episodes in the same folder resumes from its checkpoint.
    longer = RunSpec("r", tiny(episodes=4), str(run))
    assert not is_finished(longer)
    (result,) = run_all([longer], jobs=1)
    assert result.status == "done", result.error
    assert episodes_logged(run) == [1, 2, 3, 4]
    assert int(complete_rows(run / "eval.csv")[-1]["episode"]) == 4

    mtimes = {p: p.stat().st_mtime_ns for p in run.rglob("*") if p.is_file()}
    start = time.perf_counter()
    (again,) = run_all([longer], jobs=2)
    assert again.status == "skipped" and again.wall_time_s == 0.0
    assert time.perf_counter() - start < 5  # no process was started
    assert {p: p.stat().st_mtime_ns for p in run.rglob("*") if p.is_file()} == mtimes


def test_a_changed_config_is_not_skipped_but_refused(tmp_path):
    run = tmp_path / "run"
    assert run_all([RunSpec("r", tiny(), str(run))], jobs=1)[0].status == "done"
    changed = RunSpec("r", tiny(seed=5), str(run))
    assert not is_finished(changed)  # stale results are never reused silently
    (result,) = run_all([changed], jobs=1)
    assert result.status == "failed" and "seed" in result.error


def test_a_torn_last_log_line_is_not_a_row(tmp_path):
    path = tmp_path / "progress.csv"
    path.write_text("episode,reward\n1,0.5\n2,0.")
    assert complete_rows(path) == [{"episode": "1", "reward": "0.5"}]
    assert complete_rows(tmp_path / "missing.csv") == []


def test_bad_arguments_are_config_errors(tmp_path):
    spec = RunSpec("a", tiny(), str(tmp_path / "a"))
    with pytest.raises(ConfigError, match="backend"):
        run_all([spec], backend="slurm")
    with pytest.raises(ConfigError, match="jobs"):
        run_all([spec], jobs=0)
    with pytest.raises(ConfigError, match="share the folder"):
        run_all([spec, RunSpec("b", tiny(seed=1), str(tmp_path / "a"))])
    with pytest.raises(ConfigError, match="ray backend"):
        run_all([spec], ray_address="127.0.0.1:6379")


def test_ray_backend_on_a_local_ray(tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        specs = [
            RunSpec("s0", tiny(seed=0), str(tmp_path / "s0")),
            RunSpec("s1", tiny(seed=1), str(tmp_path / "s1")),
            RunSpec("bad", tiny(algo="no-such-algo"), str(tmp_path / "bad")),
        ]
        results = run_all(specs, backend="ray", jobs=2)
        assert [r.status for r in results] == ["done", "done", "failed"]
        assert "no-such-algo" in results[2].error
        assert episodes_logged(tmp_path / "s0") == [1, 2, 3] == episodes_logged(tmp_path / "s1")
        assert ray.is_initialized()  # the runner leaves a Ray it did not start running
        assert [r.status for r in run_all(specs[:2], backend="ray")] == ["skipped", "skipped"]
    finally:
        ray.shutdown()


def test_train_all_raises_naming_the_failed_run_and_its_folder(tmp_path):
    from train.runner import RunResult, check_trained, train_all

    with pytest.raises(RuntimeError, match=r"training bad into .*bad failed: .*no-such-algo"):
        train_all([RunSpec("bad", tiny(algo="no-such-algo"), str(tmp_path / "bad"))], jobs=1)
    done = RunResult("good", str(tmp_path), "done", 1.0)
    assert check_trained(done) is done
