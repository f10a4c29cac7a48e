"""SAC and PPO: learning, GAE, rollout mechanics, seeding and checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents import PPO, SAC, PPOConfig, ReplayBuffer, SACConfig, compute_gae

torch.set_num_threads(1)
W_STAR = np.array([[0.5, -0.3, 0.2], [-0.2, 0.4, 0.3]], dtype=np.float32)  # bandit target a* = W s


def _bandit_scores(policy, rng: np.random.Generator) -> tuple[float, float, float]:  # type: ignore[no-untyped-def]
    """(learned, zero-action, random-action) mean reward of -||a - W s||^2 on 500 fresh states."""
    s = rng.uniform(-1, 1, (500, 3)).astype(np.float32)
    target = s @ W_STAR.T
    learned = -((policy(s) - target) ** 2).sum(1).mean()
    zero = -(target**2).sum(1).mean()
    rand = -((rng.uniform(-1, 1, (500, 2)) - target) ** 2).sum(1).mean()
    assert rand < -0.6 and zero < -0.15  # the task is not trivially solved
    return float(learned), float(zero), float(rand)


# ------------------------------------------------------------------ learning
def test_sac_learns_one_step_bandit() -> None:
    """300 updates on 2000 random-action transitions. Measured (seeds 0-2):
    -0.016..-0.026; zero action ~-0.23, random ~-0.85."""
    rng = np.random.default_rng(0)
    agent = SAC(3, 2, SACConfig(actor_lr=1e-3, critic_lr=1e-3, alpha_lr=1e-3), seed=0)
    s = rng.uniform(-1, 1, (2000, 3)).astype(np.float32)
    a = rng.uniform(-1, 1, (2000, 2)).astype(np.float32)
    buf = ReplayBuffer(3, 2, 4096, seed=0)
    buf.add(s, a, -((a - s @ W_STAR.T) ** 2).sum(1), s, np.ones(2000))
    for _ in range(300):
        info = agent.update(buf.sample(128))
    assert set(info) == {"critic_loss", "actor_loss", "alpha_loss", "alpha", "entropy", "q_mean"}
    assert info["alpha"] < 1.0  # temperature is being tuned (entropy above the -act_dim target)
    learned, zero, rand = _bandit_scores(lambda x: agent.act(x, explore=False), rng)
    assert learned > -0.08, (learned, zero, rand)


def test_ppo_learns_one_step_bandit_vectorised() -> None:
    """N=4 envs through the batched observe path, 20 rollouts of 64 steps.
    Measured (seeds 0-2): -0.002..-0.003; zero action ~-0.23, random ~-0.88."""
    rng = np.random.default_rng(0)
    cfg = PPOConfig(
        rollout_steps=64, minibatch_size=64, lr=1e-3, actor_hidden=(64, 64), critic_hidden=(64, 64), init_log_std=-0.5
    )
    agent = PPO(3, 2, cfg, seed=0)
    s = rng.uniform(-1, 1, (4, 3)).astype(np.float32)
    infos = []
    for _ in range(20 * 64):
        a = agent.act(s, explore=True)
        assert a.shape == (4, 2) and np.all(np.abs(a) <= 1.0)
        info = agent.observe(s, a, -((a - s @ W_STAR.T) ** 2).sum(1), s, np.ones(4), np.zeros(4))
        if info:
            infos.append(info)
        s = rng.uniform(-1, 1, (4, 3)).astype(np.float32)
    assert len(infos) == 20 and agent.num_iterations == 20
    assert agent.num_updates == 20 * cfg.update_epochs * (64 * 4 // 64)
    assert set(infos[-1]) == {"policy_loss", "value_loss", "entropy", "kl", "clip_fraction", "std_mean"}
    learned, zero, rand = _bandit_scores(lambda x: agent.act(x, explore=False), rng)
    assert learned > -0.05, (learned, zero, rand)


# ------------------------------------------------------------------ GAE
def _reference_gae(r, v, nv, term, trunc, gamma, lam):  # type: ignore[no-untyped-def]
    """Per env and step, the explicit sum A_t = sum_l (gamma lam)^l delta_{t+l} up to the episode end."""
    T, N = r.shape
    adv = np.zeros((T, N))
    for n in range(N):
        for t in range(T):
            total, discount = 0.0, 1.0
            for u in range(t, T):
                delta = r[u, n] + gamma * (0.0 if term[u, n] else nv[u, n]) - v[u, n]
                total += discount * delta
                if term[u, n] or trunc[u, n]:
                    break
                discount *= gamma * lam
            adv[t, n] = total
    return adv


def test_gae_matches_reference_with_terminated_and_truncated() -> None:
    rng = np.random.default_rng(3)
    T, N = 6, 2
    r, v, nv = (rng.standard_normal((T, N)) for _ in range(3))
    term, trunc = np.zeros((T, N)), np.zeros((T, N))
    term[1, 0] = 1  # env 0: terminated at t=1 (no bootstrap)
    trunc[3, 0] = 1  # env 0: truncated at t=3 (bootstraps from nv[3, 0])
    trunc[2, 1], term[4, 1] = 1, 1
    adv, ret = compute_gae(r, v, nv, term, trunc, 0.9, 0.95)
    ref = _reference_gae(r, v, nv, term, trunc, 0.9, 0.95)
    np.testing.assert_allclose(adv, ref, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, ref + v, rtol=1e-5, atol=1e-5)
    # Spot checks of the two boundary kinds.
    assert adv[1, 0] == pytest.approx(r[1, 0] - v[1, 0], abs=1e-5)
    assert adv[3, 0] == pytest.approx(r[3, 0] + 0.9 * nv[3, 0] - v[3, 0], abs=1e-5)


def test_ppo_observe_bootstraps_truncation_from_final_next_obs() -> None:
    """The stored next-value of a truncated step is V(final next_obs), not V(reset obs)."""
    agent = PPO(3, 2, PPOConfig(rollout_steps=10, normalize_obs=False, actor_hidden=(8,), critic_hidden=(8,)))
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((2, 3)).astype(np.float32)
    flags = [((0, 0), (0, 0)), ((1, 0), (0, 0)), ((0, 0), (0, 1)), ((0, 0), (0, 0))]  # (terminated, truncated)
    finals = []
    for term, trunc in flags:
        a = agent.act(obs, explore=True)
        final = rng.standard_normal((2, 3)).astype(np.float32)  # true successor (final obs when done)
        assert agent.observe(obs, a, rng.standard_normal(2), final, np.array(term), np.array(trunc)) == {}
        finals.append(final)
        done = np.maximum(term, trunc).astype(bool)
        obs = np.where(done[:, None], rng.standard_normal((2, 3)).astype(np.float32), final)  # autoreset
    with torch.no_grad():
        v_final = agent.critic(torch.as_tensor(np.stack(finals))).squeeze(-1).numpy()
    ro = agent.rollout
    np.testing.assert_allclose(ro.next_value[:4], v_final, rtol=1e-6)
    adv, _ = agent.advantages()
    ref = _reference_gae(ro.reward[:4], ro.value[:4], v_final, ro.terminated[:4], ro.truncated[:4], 0.9, 0.95)
    np.testing.assert_allclose(adv, ref, rtol=1e-4, atol=1e-5)


# ------------------------------------------------------------------ PPO mechanics
def test_ppo_stores_unclipped_sample_and_its_log_prob() -> None:
    agent = PPO(3, 2, PPOConfig(rollout_steps=4, init_log_std=1.0, normalize_obs=False), seed=1)
    obs = np.random.default_rng(0).standard_normal((8, 3)).astype(np.float32)
    a = agent.act(obs, explore=True)
    agent.observe(obs, a, np.zeros(8), obs, np.zeros(8), np.zeros(8))
    raw = agent.rollout.action[0]
    assert np.any(np.abs(raw) > 1.0) and np.all(np.abs(a) <= 1.0)  # std e^1: many samples were clipped
    np.testing.assert_array_equal(np.clip(raw, -1, 1), a)
    with torch.no_grad():
        mean = agent.actor_mean(torch.as_tensor(obs))
        ref = torch.distributions.Normal(mean, agent.actor_logstd.exp()).log_prob(torch.as_tensor(raw)).sum(-1)
    np.testing.assert_allclose(agent.rollout.logp[0], ref.numpy(), rtol=1e-5)
    # An action that act() did not produce is taken as the sample itself.
    other = np.full((8, 2), 0.25, np.float32)
    agent.observe(obs, other, np.zeros(8), obs, np.zeros(8), np.zeros(8))
    np.testing.assert_array_equal(agent.rollout.action[1], other)


def test_ppo_update_schedule_single_env_and_shape_checks() -> None:
    cfg = PPOConfig(rollout_steps=5, minibatch_size=2, update_epochs=3, actor_hidden=(8,), critic_hidden=(8,))
    agent = PPO(4, 2, cfg, seed=0)
    rng = np.random.default_rng(0)
    infos = []
    for _ in range(10):
        o = rng.standard_normal(4).astype(np.float32)
        a = agent.act(o, explore=True)
        assert a.shape == (2,)
        infos.append(agent.observe(o, a, 1.0, o, False, False))
    assert [bool(i) for i in infos] == [False] * 4 + [True] + [False] * 4 + [True]
    assert agent.num_updates == 2 * 3 * 3  # 2 rollouts x 3 epochs x ceil(5 / 2) minibatches
    assert agent.env_steps == 10
    with pytest.raises(ValueError, match="envs"):
        agent.observe(np.zeros((2, 4)), np.zeros((2, 2)), np.zeros(2), np.zeros((2, 4)), np.zeros(2), np.zeros(2))


def test_ppo_normaliser_tracks_observations() -> None:
    agent = PPO(2, 1, PPOConfig(rollout_steps=1000, actor_hidden=(8,), critic_hidden=(8,)))
    rng = np.random.default_rng(0)
    for _ in range(200):
        o = (rng.standard_normal((4, 2)) * [2.0, 0.5] + [3.0, -1.0]).astype(np.float32)
        agent.observe(o, agent.act(o, True), np.zeros(4), o, np.zeros(4), np.zeros(4))
    np.testing.assert_allclose(agent.obs_rms.mean, [3.0, -1.0], atol=0.15)
    np.testing.assert_allclose(np.sqrt(agent.obs_rms.var), [2.0, 0.5], rtol=0.1)
    assert np.abs(agent.rollout.obs[150:200]).mean() < 1.5  # stored obs are normalised


# ------------------------------------------------------------------ SAC mechanics
def test_sac_act_shapes_determinism_and_no_global_rng_use() -> None:
    global_state = torch.get_rng_state()
    a1, a2 = SAC(5, 3, seed=7), SAC(5, 3, seed=7)
    obs = np.random.default_rng(0).standard_normal((6, 5)).astype(np.float32)
    x = a1.act(obs, explore=True)
    assert x.shape == (6, 3) and np.all(np.abs(x) <= 1.0)
    assert a1.act(obs[0], explore=False).shape == (3,)
    np.testing.assert_array_equal(x, a2.act(obs, explore=True))  # same seed, same samples
    np.testing.assert_array_equal(a1.act(obs, False), a1.act(obs, False))  # tanh(mean): deterministic
    assert not np.array_equal(a1.act(obs, True), a1.act(obs, True))
    assert torch.equal(global_state, torch.get_rng_state())
    assert SAC(5, 3).target_entropy == -3.0
    assert SAC(5, 3, SACConfig(target_entropy=-1.5)).target_entropy == -1.5


@pytest.mark.parametrize(
    "cls,field,value",
    [
        (SACConfig, "tau", 0.0),
        (SACConfig, "batch_size", 0),
        (SACConfig, "init_alpha", -1.0),
        (PPOConfig, "clip_coef", 0.0),
        (PPOConfig, "rollout_steps", 1.5),
        (PPOConfig, "gae_lambda", 2.0),
    ],
)
def test_config_validation_names_field(cls, field, value) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=field):
        cls(**{field: value})
    assert cls(actor_hidden=[32, 32]).actor_hidden == (32, 32)


# ------------------------------------------------------------------ checkpoints
def test_sac_checkpoint_round_trip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(4, 2, 512, seed=0)
    buf.add(
        rng.standard_normal((256, 4)),
        rng.uniform(-1, 1, (256, 2)),
        rng.standard_normal(256),
        rng.standard_normal((256, 4)),
        rng.integers(0, 2, 256),
    )
    cfg = SACConfig(actor_hidden=(32,), critic_hidden=(32,))
    agent = SAC(4, 2, cfg, seed=0)
    for _ in range(3):
        agent.update(buf.sample(64))
    agent.save(tmp_path / "sac.pt")
    clone = SAC(4, 2, cfg, seed=99)
    clone.load(tmp_path / "sac.pt")
    obs = rng.standard_normal((5, 4)).astype(np.float32)
    np.testing.assert_array_equal(agent.act(obs, True), clone.act(obs, True))
    for b in [buf.sample(64) for _ in range(3)]:
        assert agent.update(b) == clone.update(b)
    assert agent.alpha == clone.alpha and agent.num_updates == clone.num_updates == 6


def _drive(agent: PPO, steps: int, seed: int) -> tuple[list[np.ndarray], list[dict[str, float]]]:
    """Run `steps` vectorised (N=2) bandit steps with env randomness from `seed`."""
    rng = np.random.default_rng(seed)
    actions, infos = [], []
    for _ in range(steps):
        o = rng.standard_normal((2, 3)).astype(np.float32)
        a = agent.act(o, explore=True)
        trunc = rng.random(2) < 0.2
        infos.append(agent.observe(o, a, -(a**2).sum(1), o + 0.1, rng.random(2) < 0.2, trunc))
        actions.append(a)
    return actions, infos


@pytest.mark.parametrize("include_buffer", [True, False])
def test_ppo_checkpoint_round_trip(tmp_path, include_buffer: bool) -> None:  # type: ignore[no-untyped-def]
    cfg = PPOConfig(rollout_steps=8, minibatch_size=4, update_epochs=2, actor_hidden=(16,), critic_hidden=(16,))
    agent = PPO(3, 2, cfg, seed=0)
    # With the buffer: checkpoint mid-rollout (11 = 8 + 3 steps); without: at a rollout boundary.
    _drive(agent, 11 if include_buffer else 16, seed=1)
    agent.save(tmp_path / "ppo.pt", include_buffer=include_buffer)
    sd = torch.load(tmp_path / "ppo.pt", weights_only=False)
    assert "normalisers" in sd and ("rollout" in sd) == include_buffer
    clone = PPO(3, 2, cfg, seed=99)
    clone.load(tmp_path / "ppo.pt")
    acts_a, infos_a = _drive(agent, 13, seed=2)
    acts_b, infos_b = _drive(clone, 13, seed=2)
    for x, y in zip(acts_a, acts_b):
        np.testing.assert_array_equal(x, y)
    assert infos_a == infos_b and any(infos_a)  # at least one update after the load, identical metrics
    assert agent.num_updates == clone.num_updates and agent.env_steps == clone.env_steps
