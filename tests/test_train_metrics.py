"""Learner update metrics in progress.csv / TensorBoard, and plotting any progress column."""

import csv
import math

import pytest

import train.loop as loop
from agents.base import UPDATE_METRICS, MeanMetrics, mean_metrics
from train.cli import main
from train.config import TrainConfig
from train.logs import CsvLog
from train.loop import EPISODE_COLUMNS, PROGRESS_COLUMNS, UpdateMetrics, train

ENV = {"num_uavs": 2, "episode_length": 10}
EPISODES = 4
OFF_POLICY = {"learning_starts": 20, "batch_size": 16}  # updates from the 20th transition (episode 2) on


def rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def finite(cell):
    return cell != "" and math.isfinite(float(cell))


def run(tmp_path, name, **fields):
    cfg = TrainConfig(
        episodes=EPISODES, seed=0, eval_every=0, eval_episodes=1, checkpoint_every=1000, env=ENV, **fields
    )
    return rows(train(cfg, tmp_path / name, progress=False) / "progress.csv")


def updated_rows(progress):
    """The rows of episodes during which at least one update ran (the counter moved)."""
    before = [0] + [int(r["updates"]) for r in progress[:-1]]
    return [r for r, b in zip(progress, before) if int(r["updates"]) > b]


@pytest.mark.parametrize(
    "setting, algo, expected",
    [
        ("flat", "td3", ("critic_loss", "q_mean", "actor_loss", "q_policy")),
        ("flat", "gdmtd3", ("critic_loss", "q_mean", "actor_loss", "q_policy")),
        ("flat", "sac", ("critic_loss", "q_mean", "actor_loss", "alpha", "alpha_loss", "entropy")),
        ("ctde", "gdmtd3", ("critic_loss", "q_mean", "actor_loss", "q_policy")),
        ("independent", "td3", ("critic_loss", "q_mean", "actor_loss", "q_policy")),
    ],
)
def test_off_policy_update_metrics_reach_progress_csv(tmp_path, setting, algo, expected):
    progress = run(tmp_path, algo, algo=algo, setting=setting, agent=OFF_POLICY)
    assert list(progress[0]) == list(PROGRESS_COLUMNS)
    assert progress[0]["updates"] == "0" and all(progress[0][m] == "" for m in UPDATE_METRICS)  # before learning
    learning = updated_rows(progress)
    # Episodes 3 and 4 run 10 updates each: every metric of the algorithm is there (actor_loss on every
    # second update), and nothing it does not report.
    assert [int(r["episode"]) for r in learning][-2:] == [3, 4]
    for r in learning[-2:]:
        assert all(finite(r[m]) for m in expected), r
        assert all(r[m] == "" for m in UPDATE_METRICS if m not in expected), r
        assert float(r["critic_loss"]) >= 0.0
    if algo == "sac":
        assert all(0.0 < float(r["alpha"]) <= 1.0 for r in learning)  # from init_alpha = 1, tuned down
        assert len({r["alpha"] for r in learning}) == len(learning)  # a per-episode figure, not a constant


def test_ppo_reports_kl_and_clip_fraction(tmp_path):
    # One rollout of 10 steps per episode: an update (2 epochs x 2 minibatches) at the end of each.
    progress = run(tmp_path, "ppo", algo="ppo", agent={"rollout_steps": 10, "minibatch_size": 5, "update_epochs": 2})
    assert [int(r["updates"]) for r in progress] == [4, 8, 12, 16]
    for r in progress:
        assert all(finite(r[m]) for m in ("kl", "clip_fraction", "policy_loss", "value_loss", "entropy"))
        assert 0.0 <= float(r["clip_fraction"]) <= 1.0 and float(r["kl"]) >= 0.0  # (ratio - 1) - log ratio >= 0
        assert r["critic_loss"] == r["q_mean"] == r["alpha"] == ""


def test_metrics_are_pooled_over_all_updates_of_the_batch():
    pool = UpdateMetrics()
    # A call of 2 updates whose actor step ran once, then one of 1 update without it.
    pool.add(MeanMetrics({"critic_loss": 1.0, "actor_loss": 4.0}, {"critic_loss": 2, "actor_loss": 1}), updates=2)
    pool.add(MeanMetrics({"critic_loss": 4.0}, {"critic_loss": 1}), updates=1)
    pool.add({"kl": 0.5}, updates=3)  # a plain dict: weighted by the updates the call ran
    pool.add({"kl": 1.5}, updates=1)
    assert pool.means() == {"critic_loss": 2.0, "actor_loss": 4.0, "kl": 0.75}
    assert mean_metrics([{"a": 1.0}, {"a": 3.0, "b": 2.0}]).counts == {"a": 2, "b": 1}


def test_num_envs_batch_rows_share_the_batch_means(tmp_path):
    progress = run(tmp_path, "vec", algo="td3", num_envs=2, agent={**OFF_POLICY, "learning_starts": 30})
    # Batches of 2 episodes run together: rows 3 and 4 (the second batch, 12 updates) carry its one mean.
    assert [int(r["updates"]) for r in progress] == [0, 0, 12, 12]
    assert progress[2]["critic_loss"] == progress[3]["critic_loss"] != ""
    assert progress[0]["critic_loss"] == progress[1]["critic_loss"] == ""  # the warm-up batch


def test_update_metrics_are_logged_to_tensorboard(tmp_path, monkeypatch):
    logged = []

    class Recorder:
        def __init__(self, log_dir):
            pass

        def log(self, values, step, prefix=""):
            logged.extend((f"{prefix}{k}", step, v) for k, v in values.items())

        def close(self):
            pass

    monkeypatch.setattr(loop, "Scalars", Recorder)
    progress = run(tmp_path, "tb", algo="td3", agent=OFF_POLICY)
    critic = {step: v for key, step, v in logged if key == "train/critic_loss"}
    assert sorted(critic) == [2, 3, 4]  # every episode that ran an update
    assert critic[4] == pytest.approx(float(progress[3]["critic_loss"]), rel=1e-5)


def test_plot_any_progress_column_and_name_the_known_ones(tmp_path, capsys):
    run(tmp_path, "run", algo="td3", agent=OFF_POLICY)
    png = tmp_path / "critic.png"
    assert main(["plot", str(tmp_path / "run"), "--metric", "critic_loss", "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 1000
    capsys.readouterr()
    assert main(["plot", str(tmp_path / "run"), "--metric", "critic_los"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "critic_los" in err and "critic_loss" in err and "secrecy_rate" in err
    assert main(["plot", str(tmp_path / "run"), "--metric", "alpha"]) == 2  # SAC's; a TD3 run has no values
    assert "alpha" in capsys.readouterr().err


def test_empty_cells_and_logs_from_before_the_metric_columns(tmp_path):
    path = tmp_path / "progress.csv"
    old = CsvLog(path, EPISODE_COLUMNS)  # a run folder written before the update metrics existed
    for episode in (1, 2):
        old.append({c: episode for c in EPISODE_COLUMNS})
    log = CsvLog(path, PROGRESS_COLUMNS)
    assert path.read_text().splitlines()[0] == ",".join(PROGRESS_COLUMNS)
    log.append({**{c: 3 for c in EPISODE_COLUMNS}, **{m: None for m in UPDATE_METRICS}, "critic_loss": 0.5})
    got = log.rows()
    assert [r["episode"] for r in got] == ["1", "2", "3"]
    assert got[0]["critic_loss"] == "" and got[2]["critic_loss"] == "0.5" and got[2]["q_mean"] == ""
    other = tmp_path / "other.csv"
    other.write_text("episode,something_else\n")
    with pytest.raises(ValueError, match="something_else"):
        CsvLog(other, PROGRESS_COLUMNS)


def test_resuming_a_run_logged_before_the_metric_columns(tmp_path):
    cfg = dict(algo="td3", seed=0, eval_every=0, eval_episodes=1, checkpoint_every=1, env=ENV, agent=OFF_POLICY)
    run_dir = train(TrainConfig(episodes=2, **cfg), tmp_path / "run", progress=False)
    path = run_dir / "progress.csv"
    old = rows(path)
    with open(path, "w", newline="") as fh:  # rewrite it as the older code wrote it
        writer = csv.DictWriter(fh, EPISODE_COLUMNS, extrasaction="ignore", lineterminator="\n")
        writer.writeheader()
        writer.writerows(old)
    train(TrainConfig(episodes=4, **cfg), run_dir, resume=True, progress=False)
    progress = rows(path)
    assert [int(r["episode"]) for r in progress] == [1, 2, 3, 4]
    assert progress[1]["critic_loss"] == "" and finite(progress[3]["critic_loss"])
