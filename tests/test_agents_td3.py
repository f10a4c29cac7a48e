"""TD3 learner, factories, replay buffer and network shapes."""

from __future__ import annotations

import copy
import os

import numpy as np
import pytest
import torch

from agents import (
    TD3,
    MLPActor,
    ReplayBuffer,
    TD3Config,
    TransformerActor,
    TwinCritic,
    make_ddpg,
    make_gdmtd3,
    make_td3,
    make_transformer_td3,
)

torch.set_num_threads(1)
OBS, ACT = 26, 32  # K = 8 UAVs: state 3K + 2, action 4K


def _filled_buffer(obs_dim: int = OBS, act_dim: int = ACT, n: int = 512, seed: int = 0) -> ReplayBuffer:
    rng = np.random.default_rng(seed)
    buf = ReplayBuffer(obs_dim, act_dim, 1024, seed=seed)
    buf.add(
        rng.standard_normal((n, obs_dim)),
        rng.uniform(-1, 1, (n, act_dim)),
        rng.standard_normal(n),
        rng.standard_normal((n, obs_dim)),
        rng.integers(0, 2, n),
    )
    return buf


# ------------------------------------------------------------------ learning
W_STAR = np.array([[0.5, -0.3, 0.2], [-0.2, 0.4, 0.3]], dtype=np.float32)


@pytest.mark.parametrize("factory", [make_td3, make_gdmtd3], ids=["mlp", "diffusion"])
def test_learns_one_step_bandit(factory) -> None:  # type: ignore[no-untyped-def]
    """reward = -||a - W s||^2, done=1. Measured after 300 updates: ~-0.003
    (both actors); random actions ~-0.85, always-zero action ~-0.23."""
    rng = np.random.default_rng(0)
    agent = factory(3, 2, TD3Config(actor_lr=1e-3, critic_lr=1e-3), seed=0)
    s = rng.uniform(-1, 1, (2000, 3)).astype(np.float32)
    a = rng.uniform(-1, 1, (2000, 2)).astype(np.float32)
    buf = ReplayBuffer(3, 2, 4096, seed=0)
    buf.add(s, a, -((a - s @ W_STAR.T) ** 2).sum(1), s, np.ones(2000))
    for _ in range(300):
        agent.update(buf.sample(128))
    s_eval = rng.uniform(-1, 1, (500, 3)).astype(np.float32)
    target = s_eval @ W_STAR.T
    learned = -((agent.act(s_eval, explore=False) - target) ** 2).sum(1).mean()
    zero_action = -(target**2).sum(1).mean()
    random_action = -((rng.uniform(-1, 1, (500, 2)) - target) ** 2).sum(1).mean()
    assert random_action < -0.6 and zero_action < -0.15  # the task is not trivially solved
    assert learned > -0.05, (learned, zero_action, random_action)


# ------------------------------------------------------------------ updates
def test_update_returns_losses_and_respects_policy_delay() -> None:
    agent = make_td3(OBS, ACT, seed=0)
    buf = _filled_buffer()
    actor_before = [p.detach().clone() for p in agent.actor.parameters()]
    info1 = agent.update(buf.sample(128))
    assert set(info1) == {"critic_loss", "q_mean"}
    assert all(torch.equal(a, b) for a, b in zip(actor_before, agent.actor.parameters()))
    info2 = agent.update(buf.sample(128))
    assert set(info2) == {"critic_loss", "q_mean", "actor_loss", "q_policy"}
    assert all(np.isfinite(v) for v in info2.values())
    assert not all(torch.equal(a, b) for a, b in zip(actor_before, agent.actor.parameters()))


def test_soft_update_matches_polyak_formula() -> None:
    cfg = TD3Config(tau=0.1, policy_delay=1)
    agent = make_td3(4, 2, cfg, seed=0)
    tgt_before = [p.detach().clone() for p in agent.critic_target.parameters()]
    agent.update(_filled_buffer(4, 2).sample(32))
    for t_old, t_new, online in zip(tgt_before, agent.critic_target.parameters(), agent.critic.parameters()):
        torch.testing.assert_close(t_new, 0.1 * online.detach() + 0.9 * t_old)


def test_target_uses_min_of_twin_critics_and_done_mask() -> None:
    """Critic loss equals the hand-computed TD3 target with smoothing off."""
    cfg = TD3Config(target_smoothing=False, gamma=0.5)
    agent = make_td3(4, 2, cfg, seed=0)
    batch = _filled_buffer(4, 2).sample(64)
    with torch.no_grad():
        tq1, tq2 = agent.critic_target(batch["next_obs"], agent.actor_target(batch["next_obs"]))
        y = batch["reward"] + 0.5 * (1 - batch["done"]) * torch.minimum(tq1, tq2)
        q1, q2 = agent.critic(batch["obs"], batch["action"])
        expected = ((q1 - y) ** 2).mean() + ((q2 - y) ** 2).mean()
    assert agent.update(batch)["critic_loss"] == pytest.approx(expected.item(), rel=1e-5)


def test_ddpg_uses_single_critic() -> None:
    agent = make_ddpg(OBS, ACT, seed=0)
    assert agent.critic.q2_net is None and agent.critic_target.q2_net is None
    assert agent.cfg.policy_delay == 1 and not agent.cfg.twin and not agent.cfg.target_smoothing
    n_q1 = sum(p.numel() for p in agent.critic.q1_net.parameters())
    assert sum(p.numel() for p in agent.critic.parameters()) == n_q1
    info = agent.update(_filled_buffer().sample(128))
    assert "actor_loss" in info  # actor updated on every step


def test_act_shapes_bounds_and_exploration() -> None:
    agent = make_td3(OBS, ACT, seed=0)
    obs = np.random.default_rng(0).standard_normal((5, OBS)).astype(np.float32) * 10
    a1 = agent.act(obs[0], explore=False)
    assert a1.shape == (ACT,) and a1.dtype == np.float32
    a_det = agent.act(obs, explore=False)
    a_exp = agent.act(obs, explore=True)
    assert a_det.shape == a_exp.shape == (5, ACT)
    assert np.abs(a_exp).max() <= 1.0 and not np.array_equal(a_det, a_exp)
    np.testing.assert_array_equal(a_det, agent.act(obs, explore=False))


def test_config_validation_names_field() -> None:
    with pytest.raises(ValueError, match="gamma=1.5"):
        TD3Config(gamma=1.5)
    with pytest.raises(ValueError, match="policy_delay=0"):
        TD3Config(policy_delay=0)
    with pytest.raises(ValueError, match="tau"):
        TD3Config(tau=0.0)


# ------------------------------------------------------------------ checkpoints
@pytest.mark.parametrize("factory", [make_td3, make_gdmtd3], ids=["mlp", "diffusion"])
def test_checkpoint_round_trip(factory, tmp_path) -> None:  # type: ignore[no-untyped-def]
    buf = _filled_buffer()
    agent = factory(OBS, ACT, seed=0)
    for _ in range(3):
        agent.update(buf.sample(128))
    path = tmp_path / "ckpt.pt"
    agent.save(path)
    assert os.listdir(tmp_path) == ["ckpt.pt"]  # no temp files left behind
    agent.save(path)  # overwriting goes through os.replace too
    assert os.listdir(tmp_path) == ["ckpt.pt"]

    clone = factory(OBS, ACT, seed=99)  # different init and RNG: all must come from the file
    clone.load(path)
    obs = np.random.default_rng(1).standard_normal((4, OBS)).astype(np.float32)
    np.testing.assert_array_equal(agent.act(obs, explore=True), clone.act(obs, explore=True))
    batches = [buf.sample(128) for _ in range(3)]
    for b in batches:
        assert agent.update(b) == clone.update(b)
    for p, q in zip(agent.actor.parameters(), clone.actor.parameters()):
        assert torch.equal(p, q)
    assert agent.num_updates == clone.num_updates == 6


# ------------------------------------------------------------------ buffer
def test_buffer_ring_wraparound_and_sample_shapes() -> None:
    buf = ReplayBuffer(2, 1, capacity=5, seed=0)
    for i in range(3):
        buf.add([i, i], [i], i, [i + 1, i + 1], 0)
    assert len(buf) == 3 and buf.ptr == 3
    buf.add(
        np.array([[3, 3], [4, 4], [5, 5], [6, 6]]),
        np.arange(3, 7)[:, None],
        np.arange(3, 7),
        np.array([[4, 4], [5, 5], [6, 6], [7, 7]]),
        [0, 0, 0, 1],
    )
    assert len(buf) == 5 and buf.ptr == 2
    np.testing.assert_array_equal(buf.reward, [5, 6, 2, 3, 4])  # 0 and 1 overwritten
    np.testing.assert_array_equal(buf.obs[:, 0], [5, 6, 2, 3, 4])
    np.testing.assert_array_equal(buf.done, [0, 1, 0, 0, 0])
    s = buf.sample(8)
    assert s["obs"].shape == (8, 2) and s["next_obs"].shape == (8, 2) and s["action"].shape == (8, 1)
    assert s["reward"].shape == (8,) and s["done"].shape == (8,)
    assert all(t.dtype == torch.float32 for t in s.values())
    assert set(s["reward"].tolist()) <= {2.0, 3.0, 4.0, 5.0, 6.0}
    torch.testing.assert_close(s["next_obs"][:, 0], s["obs"][:, 0] + 1)  # rows stay aligned
    assert buf.obs.dtype == np.float32 and buf.obs.shape == (5, 2)  # preallocated, not a list


def test_buffer_batch_larger_than_capacity_keeps_newest() -> None:
    buf = ReplayBuffer(1, 1, capacity=3, seed=0)
    buf.add(np.arange(7)[:, None], np.zeros((7, 1)), np.arange(7), np.zeros((7, 1)), np.zeros(7))
    assert len(buf) == 3 and sorted(buf.reward.tolist()) == [4, 5, 6]


def test_buffer_state_dict_round_trip() -> None:
    buf = _filled_buffer(n=700)
    buf.sample(10)
    sd = buf.state_dict()
    other = ReplayBuffer(OBS, ACT, 1024, seed=123)
    other.load_state_dict(sd)
    assert (other.ptr, other.size) == (buf.ptr, buf.size)
    a, b = buf.sample(64), other.sample(64)
    for k in a:
        assert torch.equal(a[k], b[k]), k
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(OBS, ACT, 10).load_state_dict(sd)


def test_buffer_sample_empty_raises() -> None:
    with pytest.raises(RuntimeError):
        ReplayBuffer(2, 2, 4).sample(1)


# ------------------------------------------------------------------ networks
def test_network_shapes() -> None:
    obs, act = torch.randn(7, OBS), torch.rand(7, ACT) * 2 - 1
    critic = TwinCritic(OBS, ACT)
    q1, q2 = critic(obs, act)
    assert q1.shape == q2.shape == (7,)
    torch.testing.assert_close(critic.q1(obs, act), q1)
    assert not torch.allclose(q1, q2)  # independent networks
    assert sum(1 for m in critic.q1_net if isinstance(m, torch.nn.Linear)) == 3
    a = MLPActor(OBS, ACT)(obs * 100)
    assert a.shape == (7, ACT) and a.abs().max() <= 1.0


def test_transformer_actor_shapes_and_validation() -> None:
    actor = TransformerActor(OBS, ACT, num_tokens=8, token_dim=3, global_dim=2)
    obs = torch.randn(5, OBS)
    a = actor(obs)
    assert a.shape == (5, ACT) and a.abs().max() <= 1.0
    # Permutation equivariance over UAV tokens: swapping UAVs 0 and 1 swaps their action slices.
    perm = obs.clone()
    perm[:, 0:3], perm[:, 3:6] = obs[:, 3:6], obs[:, 0:3]
    ap = actor(perm)
    torch.testing.assert_close(ap[:, 0:4], a[:, 4:8], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(ap[:, 8:], a[:, 8:], atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="obs_dim=27"):
        TransformerActor(27, ACT, num_tokens=8, token_dim=3, global_dim=2)
    with pytest.raises(ValueError, match="act_dim=30"):
        TransformerActor(OBS, 30, num_tokens=8, token_dim=3, global_dim=2)
    agent = make_transformer_td3(OBS, ACT, num_tokens=8, token_dim=3, global_dim=2, seed=0)
    info = agent.update(_filled_buffer().sample(32))
    assert np.isfinite(info["critic_loss"])


def test_swapping_actor_is_one_argument() -> None:
    cfg = TD3Config()
    for actor in (MLPActor(OBS, ACT), TransformerActor(OBS, ACT, 8, 3, 2)):
        agent = TD3(OBS, ACT, actor, cfg, seed=0)
        assert agent.act(np.zeros(OBS, np.float32), explore=False).shape == (ACT,)


def test_lean_fused_adam_steps_exactly_like_torch_adam() -> None:
    """agents.td3's optimiser short-cuts Adam.step; torch's fused Adam is the reference, bit for bit,
    through a state-dict reload and a step where one parameter has no gradient."""
    from agents.td3 import _adam

    torch.manual_seed(0)
    ref_net, net = TwinCritic(6, 2, (16,)), TwinCritic(6, 2, (16,))
    net.load_state_dict(ref_net.state_dict())
    ref, opt = torch.optim.Adam(ref_net.parameters(), lr=1e-2, fused=True), _adam(net.parameters(), 1e-2)
    rng = torch.Generator().manual_seed(1)
    for step in range(6):
        for p, q in zip(ref_net.parameters(), net.parameters()):
            g = torch.randn(p.shape, generator=rng)
            p.grad, q.grad = g.clone(), g.clone()
        if step == 4:  # a parameter without a gradient is skipped by Adam
            next(ref_net.parameters()).grad = next(net.parameters()).grad = None
        ref.step()
        opt.step()
        if step == 2:
            # Fresh state tensors (as from a checkpoint file; a live state dict would share ref's):
            # the cached lists must follow.
            opt.load_state_dict(copy.deepcopy(ref.state_dict()))
        for p, q in zip(ref_net.parameters(), net.parameters()):
            assert torch.equal(p, q), step
    assert opt._lean is not None  # the short path was the one taken
    for a, b in zip(ref.state_dict()["state"].values(), opt.state_dict()["state"].values()):
        assert all(torch.equal(a[k], b[k]) for k in a)
