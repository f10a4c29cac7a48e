"""OffPolicyAgent schedule, registry construction/overrides, and crash-safe checkpoints."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from agents import (
    ALGORITHMS,
    Agent,
    OffPolicyAgent,
    ReplayBuffer,
    TD3Config,
    algorithm_defaults,
    atomic_save,
    load_checkpoint,
    make_agent,
    make_td3,
)

torch.set_num_threads(1)
K = 3
OBS, ACT = 3 * K + 2, 4 * K  # SwarmCB flat layout: K UAV positions + 2 global features; 4 actions per UAV
SMALL = {"buffer_capacity": 256, "batch_size": 8, "learning_starts": 10}


def _off_policy(
    learning_starts: int = 10, updates_per_step: int = 1, seed: int = 0, noise: float = 0.1
) -> OffPolicyAgent:
    cfg = TD3Config(batch_size=8, actor_hidden=(16,), critic_hidden=(16,), exploration_noise=noise)
    return OffPolicyAgent(
        make_td3(OBS, ACT, cfg, seed=seed),
        ReplayBuffer(OBS, ACT, 256, seed=seed),
        learning_starts,
        updates_per_step,
        seed=seed,
    )


def _expert(obs: np.ndarray) -> np.ndarray:
    """A stand-in expert for DAgger (a fixed function of the observation)."""
    obs = np.asarray(obs)
    return np.tanh(obs.mean(axis=-1, keepdims=True) + np.linspace(-1.0, 1.0, ACT))


class _WindowModel:
    """A stand-in world model for APG's interface (the real one: tests/test_apg.py)."""

    generator = torch.Generator().manual_seed(0)

    def rollout(self, policy, states, horizon, discount=1.0):
        return -(policy(states) ** 2).mean(-1), None


def _step(agent: Agent, rng: np.random.Generator, n: int | None = None, terminated=None, truncated=None):  # type: ignore[no-untyped-def]
    shape = (OBS,) if n is None else (n, OBS)
    o = rng.standard_normal(shape).astype(np.float32)
    a = agent.act(o, explore=True)
    r = -(np.asarray(a) ** 2).sum(-1)
    term = np.zeros(shape[:-1]) if terminated is None else terminated
    trunc = np.zeros(shape[:-1]) if truncated is None else truncated
    return a, agent.observe(o, a, r, o + 0.1, term, trunc)


# ------------------------------------------------------------------ OffPolicyAgent
def test_random_actions_before_learning_starts_then_learner_actions() -> None:
    agent = _off_policy(learning_starts=5, noise=0.0, seed=3)
    expected = np.random.default_rng(3)  # the agent's own warm-up stream
    rng = np.random.default_rng(0)
    for _ in range(5):
        o = rng.standard_normal(OBS).astype(np.float32)
        a = agent.act(o, explore=True)
        np.testing.assert_array_equal(a, expected.uniform(-1, 1, ACT).astype(np.float32))
        np.testing.assert_array_equal(agent.act(o, explore=False), agent.learner.act(o, False))  # eval: learner
        agent.observe(o, a, 0.0, o, 0.0, 0.0)
    o = rng.standard_normal((4, OBS)).astype(np.float32)
    np.testing.assert_array_equal(agent.act(o, explore=True), agent.learner.act(o, explore=False))  # noise=0
    assert agent.env_steps == 5 and not agent.warming_up


@pytest.mark.parametrize("updates_per_step", [1, 2])
def test_one_update_per_transition_after_warmup(updates_per_step: int) -> None:
    agent = _off_policy(learning_starts=10, updates_per_step=updates_per_step)
    rng = np.random.default_rng(0)
    counts = []
    for _ in range(15):
        _, info = _step(agent, rng)
        counts.append(agent.num_updates)
        assert bool(info) == (agent.num_updates > 0)
    # Updates start at the 10th transition (len(buffer) == learning_starts), then updates_per_step each.
    assert counts == [0] * 9 + [updates_per_step * i for i in range(1, 7)]
    _, info = _step(agent, rng, n=4)  # a batch of N rows gives N * updates_per_step updates
    assert agent.num_updates == updates_per_step * 10
    assert {"critic_loss", "q_mean", "actor_loss"} <= set(info)


def test_updates_wait_for_batch_size_and_done_is_terminated_only() -> None:
    agent = _off_policy(learning_starts=0)  # batch_size 8 still gates the first update
    rng = np.random.default_rng(0)
    _step(agent, rng, n=3, terminated=np.array([1, 0, 0]), truncated=np.array([0, 1, 0]))
    np.testing.assert_array_equal(agent.buffer.done[:3], [1, 0, 0])  # truncation bootstraps
    assert agent.num_updates == 0
    _step(agent, rng, n=5)
    assert agent.num_updates == 5


@pytest.mark.parametrize("include_buffer", [True, False])
def test_off_policy_checkpoint_round_trip(tmp_path, include_buffer: bool) -> None:  # type: ignore[no-untyped-def]
    agent = _off_policy(learning_starts=10)
    rng = np.random.default_rng(0)
    for _ in range(14):
        _step(agent, rng)
    path = tmp_path / "agent.pt"
    agent.save(path, include_buffer=include_buffer)
    assert os.listdir(tmp_path) == ["agent.pt"]
    assert ("buffer" in load_checkpoint(path)) == include_buffer
    clone = _off_policy(learning_starts=10, seed=99)
    clone.load(path)
    assert clone.env_steps == 14 and clone.num_updates == agent.num_updates == 5
    obs = rng.standard_normal((3, OBS)).astype(np.float32)
    np.testing.assert_array_equal(agent.act(obs, True), clone.act(obs, True))
    if include_buffer:  # identical subsequent updates too (buffer contents and sampling RNG restored)
        ra, rb = np.random.default_rng(5), np.random.default_rng(5)
        for _ in range(4):
            (xa, ia), (xb, ib) = _step(agent, ra), _step(clone, rb)
            np.testing.assert_array_equal(xa, xb)
            assert ia == ib and ia
    else:  # empty buffer: updates pause until it refills to learning_starts
        assert len(clone.buffer) == 0
        _, info = _step(clone, rng)
        assert info == {} and clone.num_updates == 5


# ------------------------------------------------------------------ checkpoint files
class _Boom:
    def __reduce__(self):  # type: ignore[no-untyped-def]
        raise RuntimeError("boom while pickling")


def test_atomic_save_no_temp_and_interrupted_save_keeps_old_file(  # type: ignore[no-untyped-def]
    tmp_path, monkeypatch
) -> None:
    path = tmp_path / "ckpt.pt"
    atomic_save({"x": torch.arange(3), "a": np.arange(4.0), "rng": np.random.default_rng(0).bit_generator.state}, path)
    assert os.listdir(tmp_path) == ["ckpt.pt"]
    with pytest.raises(RuntimeError, match="boom"):  # fails halfway through writing
        atomic_save({"x": torch.zeros(10_000), "bad": _Boom()}, path)
    assert os.listdir(tmp_path) == ["ckpt.pt"]

    def interrupted_replace(src, dst):  # type: ignore[no-untyped-def]
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", interrupted_replace)  # killed after the write, before the rename
    with pytest.raises(KeyboardInterrupt):
        atomic_save({"x": torch.ones(3)}, path)
    monkeypatch.undo()
    assert os.listdir(tmp_path) == ["ckpt.pt"]
    old = load_checkpoint(path)
    assert torch.equal(old["x"], torch.arange(3)) and np.array_equal(old["a"], np.arange(4.0))


def test_load_checkpoint_errors_name_the_path(tmp_path) -> None:  # type: ignore[no-untyped-def]
    missing = tmp_path / "missing.pt"
    with pytest.raises(ValueError, match="missing.pt"):
        load_checkpoint(missing)
    corrupt = tmp_path / "corrupt.pt"
    atomic_save({"x": torch.zeros(100)}, corrupt)
    corrupt.write_bytes(corrupt.read_bytes()[:50])  # torn write
    with pytest.raises(ValueError, match="corrupt.pt"):
        load_checkpoint(corrupt)
    unsafe = tmp_path / "unsafe.pt"
    torch.save({"obj": ValueError("not allowlisted")}, unsafe)
    with pytest.raises(ValueError, match="unsafe.pt"):
        load_checkpoint(unsafe)


# ------------------------------------------------------------------ registry
@pytest.mark.parametrize("algo", ALGORITHMS)
def test_every_algorithm_constructs_and_acts(algo: str) -> None:
    overrides = {"ppo": {"rollout_steps": 4}, "dagger": {"capacity": 64}, "apg": {"capacity": 64}}.get(
        algo, {"buffer_capacity": 64}
    )
    agent = make_agent(
        algo,
        OBS,
        ACT,
        seed=0,
        overrides=overrides,
        token_layout=(K, 3, 2),
        expert=_expert,
        model=_WindowModel() if algo == "apg" else None,
    )
    assert isinstance(agent, Agent)
    rng = np.random.default_rng(0)
    for explore in (True, False):
        a1 = agent.act(rng.standard_normal(OBS).astype(np.float32), explore)
        a4 = agent.act(rng.standard_normal((4, OBS)).astype(np.float32), explore)
        assert a1.shape == (ACT,) and a4.shape == (4, ACT)
        assert a1.dtype == np.float32 and np.all(np.abs(a4) <= 1.0)
    _step(agent, rng, n=4)
    sd = agent.state_dict()
    agent.load_state_dict(sd)


def test_make_agent_is_seeded() -> None:
    obs = np.random.default_rng(0).standard_normal((3, OBS)).astype(np.float32)
    for algo in ("sac", "ppo", "gdmtd3"):
        acts = [
            make_agent(algo, OBS, ACT, seed=s, overrides={"learning_starts": 0} if algo != "ppo" else None).act(
                obs, explore=True
            )
            for s in (1, 1, 2)
        ]
        np.testing.assert_array_equal(acts[0], acts[1])
        assert not np.array_equal(acts[0], acts[2])


def test_overrides_are_applied_and_coerced() -> None:
    agent = make_agent(
        "gdmtd3",
        OBS,
        ACT,
        overrides={
            "gamma": 1,
            "actor_hidden": [32],
            "denoising_steps": 3.0,
            "updates_per_step": 2,
            "learning_starts": 0,
        },
    )
    assert agent.learner.cfg.gamma == 1.0 and isinstance(agent.learner.cfg.gamma, float)
    assert agent.learner.actor.T == 3 and agent.updates_per_step == 2 and agent.learning_starts == 0
    sac = make_agent("sac", OBS, ACT, overrides={"target_entropy": -2, "critic_hidden": (8, 8)})
    assert sac.learner.target_entropy == -2.0 and sac.learner.cfg.critic_hidden == (8, 8)
    assert make_agent("sac", OBS, ACT, overrides={"target_entropy": None}).learner.target_entropy == -ACT
    ppo = make_agent("ppo", OBS, ACT, overrides={"rollout_steps": 16, "normalize_obs": False})
    assert ppo.cfg.rollout_steps == 16 and ppo.cfg.normalize_obs is False
    tr = make_agent("transformer_td3", OBS, ACT, overrides={"d_model": 16, "nhead": 4}, token_layout=(K, 3, 2))
    assert tr.learner.actor.embed.out_features == 16


def test_registry_errors_name_the_problem() -> None:
    with pytest.raises(ValueError, match="'a2c'.*gdmtd3, td3, ddpg, transformer_td3, sac, ppo"):
        make_agent("a2c", OBS, ACT)
    with pytest.raises(ValueError, match="'lr'.*actor_lr"):  # lr is PPO's; TD3 has actor_lr/critic_lr
        make_agent("td3", OBS, ACT, overrides={"lr": 1e-3})
    with pytest.raises(ValueError, match="denoising_steps"):  # diffusion keys only for gdmtd3
        make_agent("td3", OBS, ACT, overrides={"denoising_steps": 4})
    with pytest.raises(ValueError, match="twin"):  # fixed by DDPG's definition
        make_agent("ddpg", OBS, ACT, overrides={"twin": True})
    with pytest.raises(ValueError, match="updates_per_step"):
        make_agent("ppo", OBS, ACT, overrides={"updates_per_step": 2})
    for key, bad in [("batch_size", 1.5), ("gamma", "0.9"), ("twin", 1), ("actor_hidden", 256), ("batch_size", True)]:
        with pytest.raises(ValueError, match=key):
            make_agent("td3", OBS, ACT, overrides={key: bad})
    with pytest.raises(ValueError, match="gamma"):  # right type, invalid value: the config's own check
        make_agent("sac", OBS, ACT, overrides={"gamma": 2.0})
    with pytest.raises(ValueError, match="updates_per_step"):
        make_agent("sac", OBS, ACT, overrides={"updates_per_step": 0})
    with pytest.raises(ValueError, match="schedule"):
        make_agent("gdmtd3", OBS, ACT, overrides={"schedule": "quadratic"})
    with pytest.raises(ValueError, match="token_layout"):
        make_agent("transformer_td3", OBS, ACT)
    with pytest.raises(ValueError, match="obs_dim"):  # layout inconsistent with obs_dim
        make_agent("transformer_td3", OBS, ACT, token_layout=(K, 4, 2))
    with pytest.raises(ValueError, match="unknown algorithm"):
        algorithm_defaults("nope")


@pytest.mark.parametrize("algo", ALGORITHMS)
def test_algorithm_defaults_keys_equal_accepted_overrides(algo: str) -> None:
    defaults = algorithm_defaults(algo)
    extra = {"token_layout": (K, 3, 2), "expert": _expert, "model": _WindowModel() if algo == "apg" else None}
    for key in defaults:  # every listed key is accepted on its own ...
        make_agent(algo, OBS, ACT, overrides={key: defaults[key]}, **extra)
    with pytest.raises(ValueError, match="unknown"):  # ... and nothing else is
        make_agent(algo, OBS, ACT, overrides={"not_a_key": 1}, **extra)
    # The whole dict round-trips (the training CLI saves it as the resolved config).
    agent = make_agent(algo, OBS, ACT, overrides=defaults, **extra)
    assert isinstance(agent, Agent)
    assert defaults.get("gamma", 0.90) == 0.90  # DAgger has no discount (APG's window discount is its own)
