"""train.main_job: the `make run` job end to end on a tiny budget, with the optimiser's ceiling."""

import csv
import re

import pytest

from train.main_job import run_main_job


def test_main_job_writes_its_files_and_the_ceiling_tops_every_policy(tmp_path):
    out = run_main_job(tmp_path, episodes=2, eval_episodes=2, progress=False, optimizer_episodes=1,
                       optimizer_args=dict(candidates=16, restarts=2, iterations=2))
    for name in ("results.md", "results.csv", "results.json", "curves.png", "comparison.png"):
        assert (out / name).stat().st_size > 0, name
    with open(out / "results.csv", newline="") as fh:
        secrecy = {r["policy"]: float(r["mean"]) for r in csv.DictReader(fh) if r["metric"] == "secrecy_rate"}
    assert set(secrecy) == {"GDMTD3", "random", "LAA", "PAA", "CAA", "optimiser (oracle)"}
    assert secrecy["optimiser (oracle)"] > max(v for k, v in secrecy.items() if k != "optimiser (oracle)")
    md = (out / "results.md").read_text()
    listed = md.split("on the first 1 of those episodes: ")[1].split(".\n")[0]
    fractions = {k.strip(): v for k, v in re.findall(r"([\w ()]+?) (\d+\.\d)%", listed)}
    assert float(fractions["optimiser (oracle)"]) == 100.0
    assert all(float(v) < 100.0 for k, v in fractions.items() if k != "optimiser (oracle)")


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
    assert main(["run", "--out", str(tmp_path), "--torch-threads", "2"]) == 0
    assert seen["torch_threads"] == 2
    assert main_job.main_job_config(torch_threads=2).torch_threads == 2
    assert main_job.main_job_config().torch_threads == TrainConfig().torch_threads
    with pytest.raises(SystemExit) as exc:
        main(["run", "--out", str(tmp_path), "--torch-threads", "0"])
    assert exc.value.code == 2
