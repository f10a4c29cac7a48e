"""Evaluation draws from its own noise streams: evaluating never changes a training run."""

import csv

import numpy as np
import pytest
import torch

from agents import make_agent
from agents.multi_agent import make_multi_agent
from train.config import TrainConfig
from train.evaluate import evaluate, summarise
from train.loop import CHECKPOINT, load_trained, train

ENV = {"num_uavs": 2, "episode_length": 10}
TIMING = ("wall_time_s", "updates_per_s")  # the only columns allowed to differ between two runs


def training_columns(run_dir):
    with open(run_dir / "progress.csv", newline="") as fh:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(fh)]


def assert_same_state(a, b, where="agent"):
    """Recursive bit-for-bit equality of two checkpoint trees."""
    assert type(a) is type(b), where
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            assert_same_state(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_state(x, y, f"{where}[{i}]")
    elif isinstance(a, torch.Tensor):
        assert torch.equal(a, b), where
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=where)
    else:
        assert a == b, where


@pytest.mark.parametrize("setting", ["flat", "ctde", "independent"])
def test_eval_every_does_not_change_the_training_run(tmp_path, setting):
    """GDMTD3's deterministic policy still samples its diffusion chain; with a shared generator
    every evaluation would shift the training noise, so the two runs would part ways."""
    runs = []
    for eval_every in (1, 3):
        cfg = TrainConfig(
            algo="gdmtd3",
            setting=setting,
            episodes=4,
            seed=0,
            eval_every=eval_every,
            eval_episodes=2,
            checkpoint_every=1000,
            env=ENV,
            agent={"learning_starts": 15, "batch_size": 8},
        )
        runs.append(train(cfg, tmp_path / f"every{eval_every}", progress=False))
    with open(runs[0] / "eval.csv") as a, open(runs[1] / "eval.csv") as b:
        assert len(a.readlines()) == 1 + 4 and len(b.readlines()) == 1 + 2  # they did evaluate differently often
    first, second = training_columns(runs[0]), training_columns(runs[1])
    assert len(first) == 4 and int(first[-1]["updates"]) > 0
    assert first == second  # reward, secrecy rate, energy, penalties, update counts and losses, bit for bit
    ck = [torch.load(r / CHECKPOINT, weights_only=False)["agent"] for r in runs]
    assert_same_state(ck[0], ck[1])


def test_an_evaluation_depends_only_on_the_parameters(tmp_path):
    """The loop restarts the evaluation stream before each evaluation: the final evaluation of a run
    equals a fresh evaluation of its checkpoint, however many evaluations came before."""

    def final_eval(eval_every):
        cfg = TrainConfig(
            algo="gdmtd3",
            episodes=3,
            seed=1,
            eval_every=eval_every,
            eval_episodes=2,
            checkpoint_every=1000,
            env=ENV,
            agent={"learning_starts": 15, "batch_size": 8},
        )
        with open(train(cfg, tmp_path / f"e{eval_every}", progress=False) / "eval.csv", newline="") as fh:
            return list(csv.DictReader(fh))[-1]

    last = final_eval(1)
    assert last == final_eval(0)
    env, agent, _ = load_trained(tmp_path / "e1")  # what `swarmcb eval` does
    fresh = summarise(evaluate(env, lambda o: agent.act(o, explore=False), 2))
    for metric in ("secrecy_rate", "energy_j", "reward"):
        assert float(last[metric]) == pytest.approx(fresh[metric]["mean"], rel=1e-5, abs=1e-9)


def _learners():
    """(name, agent, observation) for every learner the loop can build."""
    rng = np.random.default_rng(0)
    flat_obs = rng.uniform(-1, 1, (3, 11)).astype(np.float32)
    multi_obs = (rng.uniform(-1, 1, (3, 8)).astype(np.float32), rng.uniform(-1, 1, (3, 2, 14)).astype(np.float32))
    out = [
        (algo, make_agent(algo, 11, 8, seed=2, overrides={"learning_starts": 0}), flat_obs)
        for algo in ("gdmtd3", "td3", "sac")
    ]
    out.append(("ppo", make_agent("ppo", 11, 8, seed=2), flat_obs))
    out += [
        (setting, make_multi_agent(setting, "gdmtd3", 2, 14, 8, 4, seed=2, overrides={"learning_starts": 0}), multi_obs)
        for setting in ("ctde", "independent")
    ]
    return out


def _training_generators(agent):
    if hasattr(agent, "learners"):  # IndependentTD3
        return [learner.generator for learner in agent.learners]
    return [getattr(agent, "learner", agent).generator]  # OffPolicyAgent's learner, PPO, CTDETD3


@pytest.mark.parametrize("name, agent, obs", _learners(), ids=lambda v: v if isinstance(v, str) else "")
def test_acting_without_exploration_leaves_every_training_generator_untouched(name, agent, obs):
    before = [g.get_state() for g in _training_generators(agent)]
    global_before = torch.get_rng_state()
    first = agent.act(obs, explore=False)
    second = agent.act(obs, explore=False)
    assert all(torch.equal(b, g.get_state()) for b, g in zip(before, _training_generators(agent)))
    assert torch.equal(global_before, torch.get_rng_state())
    if name in ("td3", "sac", "ppo"):  # their evaluation policy draws no noise at all
        np.testing.assert_array_equal(first, second)
    else:  # a diffusion chain: stochastic, and a restarted evaluation stream repeats its actions
        assert not np.array_equal(first, second)
        agent.seed_evaluation()
        a1 = agent.act(obs, explore=False)
        agent.seed_evaluation()
        np.testing.assert_array_equal(a1, agent.act(obs, explore=False))
