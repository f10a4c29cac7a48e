"""Fractional update-to-data ratios: after M rows (once warm), exactly floor(M * ratio) updates."""

import csv
import math
from fractions import Fraction

import numpy as np
import pytest
import torch

from agents import OffPolicyAgent, ReplayBuffer, TD3Config, make_agent, make_td3
from agents.multi_agent import make_multi_agent
from train.cli import main
from train.config import TrainConfig
from train.loop import train

torch.set_num_threads(1)
OBS, ACT = 11, 8
WARM = 16  # learning_starts: the rows before the threshold do not count
TINY = {"actor_hidden": [16], "critic_hidden": [16], "batch_size": 8, "learning_starts": WARM}
# The ratio as the user means it (exact decimal) -> the float the agent is given.
RATIOS = [Fraction("0.25"), Fraction(2), Fraction("0.3"), Fraction(1, 3)]


def _flat(ratio: float):
    return make_agent("td3", OBS, ACT, seed=0, overrides={**TINY, "updates_per_step": ratio})


def _feed(agent, rng, n: int, multi: bool = False):
    if multi:
        k, d, s = agent.num_agents, agent.obs_dim, agent.state_dim
        obs = (rng.uniform(-1, 1, (n, s)).astype(np.float32), rng.uniform(-1, 1, (n, k, d)).astype(np.float32))
        nxt = (rng.uniform(-1, 1, (n, s)).astype(np.float32), rng.uniform(-1, 1, (n, k, d)).astype(np.float32))
    else:
        obs, nxt = (rng.uniform(-1, 1, (n, OBS)).astype(np.float32) for _ in range(2))
    action = agent.act(obs, explore=True)
    agent.observe(obs, action, rng.normal(size=n), nxt, np.zeros(n), np.zeros(n))


def _check_schedule(agent, ratio: Fraction, batch: int, calls: int, warm_rows: int, multi: bool = False):
    """Feed ``calls`` batches of ``batch`` rows; counted rows start with the batch that brings the
    buffer to ``warm_rows`` (the threshold batch counts all its rows)."""
    rng = np.random.default_rng(1)
    seen = counted = 0
    for _ in range(calls):
        _feed(agent, rng, batch, multi)
        seen += batch
        if seen >= warm_rows:
            counted += batch
        assert agent.num_updates == math.floor(counted * ratio), (float(ratio), batch, seen)
    assert agent.num_updates > 0


@pytest.mark.parametrize("ratio", RATIOS, ids=str)
@pytest.mark.parametrize("batch", [8, 3, 1])
def test_flat_agent_runs_floor_of_rows_times_ratio(ratio, batch):
    _check_schedule(_flat(float(ratio)), ratio, batch, calls=80 // batch, warm_rows=WARM)


@pytest.mark.parametrize("ratio", RATIOS[:3], ids=str)
@pytest.mark.parametrize("setting, share", [("ctde", True), ("independent", True), ("independent", False)])
def test_multi_agent_learners_follow_the_same_schedule(setting, share, ratio):
    k = 2
    agent = make_multi_agent(
        setting,
        "td3",
        k,
        obs_dim=6,
        state_dim=5,
        act_dim=4,
        seed=0,
        overrides={**TINY, "updates_per_step": float(ratio)},
        share=share,
    )
    # A shared independent learner stores every UAV's row, so its threshold is k * learning_starts rows,
    # reached after the same WARM env steps; unshared, each of the k learners runs the schedule.
    per_learner = k if (setting == "independent" and not share) else 1
    rng = np.random.default_rng(1)
    seen = counted = 0
    for _ in range(8):
        _feed(agent, rng, 8, multi=True)
        seen += 8
        if seen >= WARM:
            counted += 8
        assert agent.num_updates == per_learner * math.floor(counted * ratio)
    assert agent.num_updates > 0


def test_the_credit_survives_a_checkpoint():
    agent, rng = _flat(0.3), np.random.default_rng(2)
    for _ in range(5):
        _feed(agent, rng, 3)  # 15 rows; counted from the 6th batch on
    _feed(agent, rng, 3)  # 18 rows, 3 counted: 0 updates, 0.9 owed
    assert agent.num_updates == 0
    clone = _flat(0.3)
    clone.load_state_dict(agent.state_dict(include_buffer=True))
    for a in (agent, clone):
        _feed(a, np.random.default_rng(3), 1)  # 4 counted rows: 1.2 -> the first update
    assert agent.num_updates == clone.num_updates == 1


@pytest.mark.parametrize("bad", [0, 0.0, -1.0, float("nan"), float("inf"), True, "2", 1e-9])
def test_bad_ratios_are_rejected_naming_the_field_and_value(bad):
    learner = make_td3(OBS, ACT, TD3Config(batch_size=8, actor_hidden=(16,), critic_hidden=(16,)))
    with pytest.raises(ValueError, match="updates_per_step") as err:
        OffPolicyAgent(learner, ReplayBuffer(OBS, ACT, 64), 0, bad)
    assert repr(bad) in str(err.value)
    with pytest.raises(ValueError, match="updates_per_step"):
        make_agent("sac", OBS, ACT, overrides={"updates_per_step": bad})
    with pytest.raises(ValueError, match="updates_per_step"):
        make_multi_agent("ctde", "td3", 2, 6, 5, 4, overrides={"updates_per_step": bad})


def test_cli_and_loop_take_a_fraction(tmp_path, capsys):
    base = [
        "--uavs",
        "2",
        "--set",
        "env.episode_length=10",
        "--set",
        "agent.learning_starts=16",
        "--set",
        "agent.batch_size=8",
        "--num-envs",
        "8",
        "--episodes",
        "8",
        "--eval-episodes",
        "1",
        "--no-progress",
    ]
    for ratio in ("0.25", "2"):
        out = tmp_path / ratio
        assert main(["train", "--algo", "td3", "--updates-per-step", ratio, "--out", str(out)] + base) == 0
        with open(out / "progress.csv", newline="") as fh:
            progress = list(csv.DictReader(fh))
        # One batch of 8 envs x 10 slots = 80 rows, 8 per step: the threshold (16 rows) is met on the
        # 2nd step, so 80 - 8 rows count.
        assert int(progress[-1]["updates"]) == math.floor((80 - 8) * Fraction(ratio))
    with pytest.raises(SystemExit) as exit_:  # argparse's own usage error
        main(["train", "--updates-per-step", "0", "--out", str(tmp_path / "zero")] + base)
    assert exit_.value.code == 2 and "--updates-per-step" in capsys.readouterr().err
    assert main(["train", "--set", "agent.updates_per_step=NaN", "--out", str(tmp_path / "nan")] + base) == 2
    assert "updates_per_step=nan" in capsys.readouterr().err
    with pytest.raises(ValueError, match="updates_per_step"):  # on-policy PPO has no such knob
        train(TrainConfig(algo="ppo", agent={"updates_per_step": 2.0}), tmp_path / "ppo")
