"""Multi-agent learners: centralised critic shapes, per-agent updates, decentralised execution, learning."""

import numpy as np
import pytest
import torch
from torch import nn

from agents.diffusion import DiffusionActor
from agents.multi_agent import CTDETD3, IndependentTD3, make_multi_agent
from agents.networks import MLPActor
from agents.residual import ResidualActor
from agents.td3 import TD3Config
from swarm_env import SwarmArrayEnv, SwarmConfig
from train.config import TrainConfig
from train.evaluate import evaluate, evaluate_deployment, summarise
from train.loop import build_agent, load_agent_checkpoint, make_env, train

SMALL = {"learning_starts": 8, "batch_size": 8}


def make(setting, algo, k, share=True, per_agent_reward=False):
    env = SwarmArrayEnv(SwarmConfig(num_uavs=k, episode_length=12), "difference" if per_agent_reward else "shared")
    agent = make_multi_agent(
        setting,
        algo,
        k,
        env.obs_dim,
        env.state_dim,
        env.act_dim,
        seed=0,
        overrides=SMALL,
        share=share,
        per_agent_reward=per_agent_reward,
    )
    return env, agent


def rollout(env, agent, steps, seed=0):
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        action = agent.act(obs, explore=True)
        nxt, rewards, term, trunc, _ = env.step(action)
        agent.observe(obs, action, rewards, nxt, term, trunc)
        obs = env.reset()[0] if (term or trunc) else nxt
    return obs


@pytest.mark.parametrize("per_agent_reward", [False, True])
def test_centralised_critic_sees_global_state_and_joint_action(per_agent_reward):
    k = 4
    env, agent = make("ctde", "td3", k, per_agent_reward=per_agent_reward)
    first = agent.critic.q1_net[0]
    assert first.in_features == (3 * k + 2) + (k if per_agent_reward else 0) + 4 * k
    seen = []
    hook = first.register_forward_hook(lambda m, inp, out: seen.append(inp[0].shape))
    rollout(env, agent, 12)
    hook.remove()
    assert seen and all(s[-1] == first.in_features for s in seen)
    assert agent.buffer.obs.shape[1] == (3 * k + 2) + k * (4 * k + 6)
    assert agent.buffer.action.shape[1] == 4 * k


@pytest.mark.parametrize("algo", ["td3", "gdmtd3"])
def test_actor_update_leaves_other_agents_unchanged_without_sharing(algo):
    env, agent = make("ctde", algo, 3, share=False)
    rollout(env, agent, 12)
    batch = agent.buffer.sample(8)
    state, obs = agent._unpack(batch["obs"])
    before = [[p.detach().clone() for p in agent.actors.agent_parameters(i)] for i in range(3)]
    critic_before = [p.detach().clone() for p in agent.critic.parameters()]
    agent.actor_step(state, obs, batch["action"], agents=[1])
    after = [list(agent.actors.agent_parameters(i)) for i in range(3)]
    changed = [any(not torch.equal(b, a) for b, a in zip(before[i], after[i])) for i in range(3)]
    assert changed == [False, True, False]
    assert all(torch.equal(b, a) for b, a in zip(critic_before, agent.critic.parameters()))


@pytest.mark.parametrize("setting", ["ctde", "independent"])
@pytest.mark.parametrize("share", [True, False])
def test_execution_is_decentralised(setting, share):
    env, agent = make(setting, "td3", 3, share=share)
    obs, _ = env.reset(seed=1)
    base = agent.act(obs, explore=False)
    other = obs.obs.copy()
    other[0] += 0.5  # UAV 0 sees something else
    moved = agent.act(type(obs)(obs.state * 0, other), explore=False)
    np.testing.assert_allclose(moved[1:], base[1:], atol=1e-6)
    assert not np.allclose(moved[0], base[0])


@pytest.mark.parametrize("k", [2, 4, 8, 16])
@pytest.mark.parametrize("setting", ["ctde", "independent"])
def test_any_swarm_size(setting, k):
    env, agent = make(setting, "gdmtd3", k)
    rollout(env, agent, 10)
    assert agent.num_updates > 0
    obs, _ = env.reset(seed=0)
    assert agent.act(obs, explore=False).shape == (k, 4)


def test_independent_learners_each_update_and_see_only_their_own_inputs():
    env, agent = make("independent", "td3", 3, share=False)
    assert isinstance(agent, IndependentTD3) and len(agent.learners) == 3
    assert agent.learners[0].critic.q1_net[0].in_features == (4 * 3 + 6) + 4
    rollout(env, agent, 12)
    assert [lr.num_updates for lr in agent.learners] == [5, 5, 5]


def test_checkpoint_round_trip_gives_identical_actions(tmp_path):
    env, agent = make("ctde", "gdmtd3", 3)
    rollout(env, agent, 12)
    sd = agent.state_dict(include_buffer=True)
    _, clone = make("ctde", "gdmtd3", 3)
    clone.load_state_dict(sd)
    obs, _ = env.reset(seed=4)
    np.testing.assert_array_equal(agent.act(obs, explore=True), clone.act(obs, explore=True))
    b1, b2 = agent.buffer.sample(8), clone.buffer.sample(8)
    assert agent.update(b1)["critic_loss"] == pytest.approx(clone.update(b2)["critic_loss"])


def test_unknown_setting_and_algo_are_rejected():
    with pytest.raises(ValueError, match="swarming"):
        make_multi_agent("swarming", "td3", 2, 14, 8, 4)
    with pytest.raises(ValueError, match="ppo"):
        make_multi_agent("ctde", "ppo", 2, 14, 8, 4)


ENV = {"num_uavs": 2, "episode_length": 25}


@pytest.fixture(scope="module")
def random_strategy():
    return evaluate_deployment("random", TrainConfig(env=ENV).swarm_config(), 20)  # only the row compared


@pytest.mark.parametrize("setting, algo, episodes", [("ctde", "gdmtd3", 60), ("independent", "td3", 80)])
def test_multi_agent_training_beats_the_random_strategy(tmp_path, setting, algo, episodes, random_strategy):
    # Measured when written (K = 2, 80 episodes of 25 slots, seeds 0 / 1): secrecy rate per step
    # ctde/gdmtd3 0.277 / 0.315, independent/td3 0.359 / 0.278, random 0.124; reward per episode
    # ctde/gdmtd3 -18.2 / -22.5, independent/td3 -16.1 / -18.1, random -59.9.  ctde/gdmtd3 at 60 episodes
    # (2026-12-20, seeds 0 / 1 / 2): secrecy 0.395 / 0.446 / 0.349, reward -15.5 / -14.3 / -20.1; at 40 episodes
    # seed 0's reward (-47.8) fails the margin, so 60 is the shortest budget measured to keep it.
    cfg = TrainConfig(
        setting=setting,
        algo=algo,
        episodes=episodes,
        seed=0,
        eval_every=0,
        eval_episodes=1,
        checkpoint_every=1000,
        env=ENV,
        agent={"learning_starts": 200, "batch_size": 64},
    )
    train(cfg, tmp_path / "run", progress=False)
    env = make_env(cfg, evaluation=True)
    agent = build_agent(cfg, env)
    assert isinstance(agent, CTDETD3 if setting == "ctde" else IndependentTD3)
    load_agent_checkpoint(agent, tmp_path / "run" / "checkpoint.pt", 2)
    learned = summarise(evaluate(env, lambda o: agent.act(o, explore=False), 20))
    assert learned["secrecy_rate"]["mean"] > 1.5 * random_strategy["secrecy_rate"]["mean"]
    assert learned["reward"]["mean"] > random_strategy["reward"]["mean"] + 20.0


# =========================================================================== worked by hand
# The learners against their equations (fast; mutation testing's subset): TD3's exploration (a = clip(pi(o) +
# sigma eps)), the warm-up's uniform actions, the replay rows a centralised critic reads, MADDPG's per-agent actor
# loss with TD3+BC's normalised Q term, the TD target with smoothed target actions (eqs. (24)-(25)), and the noise
# streams that make a run reproducible.
K, D, S, A = 3, 4, 5, 2  # UAVs, observation, global state and action sizes


def mlp_actor(in_dim, out_dim):
    return MLPActor(in_dim, out_dim, (8,))


def config(**changes):
    return TD3Config(**{"learning_starts": 0, "batch_size": 4, "critic_hidden": (8,), **changes})


def ctde(seed=3, share=True, updates_per_step=1, **changes):
    return CTDETD3(K, D, S, A, mlp_actor, config(**changes), share=share, updates_per_step=updates_per_step, seed=seed)


def independent(share=True, seed=3, **changes):
    return make_multi_agent(
        "independent",
        "td3",
        K,
        D,
        S,
        A,
        seed=seed,
        share=share,
        overrides={"learning_starts": 0, "batch_size": 4, "actor_hidden": (8,), "critic_hidden": (8,), **changes},
    )


def observation(n, rng):
    """``(state (n, S), obs (n, K, D))`` in float64, as envs hand them over."""
    return rng.normal(size=(n, S)), rng.normal(size=(n, K, D))


def copy_of(generator):
    g = torch.Generator()
    g.set_state(generator.get_state())
    return g


def policy(agent, obs):
    with torch.no_grad():
        return agent.actors(torch.as_tensor(obs, dtype=torch.float32)).numpy()


# --------------------------------------------------------------------------- acting
def test_ctde_exploration_is_the_policy_plus_per_channel_gaussian_noise_clipped_to_the_box():
    """a = clip(pi(o) + sigma eps * scale, -1, 1), eps ~ N(0, 1) from the learner's own stream."""
    rng = np.random.default_rng(0)
    agent = ctde(exploration_noise=0.7, noise_scale=(0.5, 2.0))
    state, obs = observation(16, rng)
    pi = policy(agent, obs)
    eps = torch.randn((16, K, A), generator=copy_of(agent.generator)).numpy()
    want = np.clip(pi + 0.7 * eps * np.array([0.5, 2.0]), -1.0, 1.0)
    got = agent.act((state, obs), explore=True)
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert (got == -1.0).any() and (got == 1.0).any()  # the noise reaches past the box and is clipped onto it
    np.testing.assert_allclose(agent.act((state, obs), explore=False), pi, atol=1e-6)
    one = agent.act((state[0], obs[0]), explore=False)  # one env: (K, A)
    assert one.shape == (K, A)

    quiet = ctde(exploration_noise=0.0)
    before = quiet.generator.get_state().clone()
    np.testing.assert_array_equal(quiet.act((state, obs), True), quiet.act((state, obs), False))
    assert torch.equal(quiet.generator.get_state(), before)  # no noise: nothing drawn


@pytest.mark.parametrize("make", [ctde, independent], ids=["ctde", "independent"])
def test_warm_up_acts_uniformly_in_the_box_until_learning_starts_counting_every_env(make):
    """Random actions U(-1, 1) for the first ``learning_starts`` env steps, B envs counting B steps."""
    rng = np.random.default_rng(1)
    agent = make(learning_starts=5, batch_size=512, exploration_noise=0.0)
    wide = observation(256, rng)
    a = agent.act(wide, explore=True)
    assert a.dtype == np.float32 and a.shape == (256, K, A)
    assert a.min() >= -1.0 and a.max() <= 1.0 and a.min() < -0.99 and a.max() > 0.99
    assert abs(a.mean()) < 0.06  # the mean of 1536 U(-1, 1) draws: standard error 0.015
    for n in (2, 2):
        o, nxt = observation(n, rng), observation(n, rng)
        agent.observe(o, agent.act(o, True), np.zeros(n), nxt, np.zeros(n), np.zeros(n))
    assert agent.env_steps == 4
    assert not np.array_equal(agent.act(wide, True), agent.act(wide, False))  # still warming up
    o, nxt = observation(1, rng), observation(1, rng)
    agent.observe(o, agent.act(o, True), np.zeros(1), nxt, np.zeros(1), np.zeros(1))
    assert agent.env_steps == 5
    np.testing.assert_array_equal(agent.act(wide, True), agent.act(wide, False))  # the policy, no noise


@pytest.mark.parametrize("share", [True, False])
def test_independent_exploration_adds_noise_after_the_warm_up(share):
    rng = np.random.default_rng(2)
    agent = independent(share=share, exploration_noise=0.3)
    o = observation(8, rng)
    explored, greedy = agent.act(o, True), agent.act(o, False)
    assert explored.shape == greedy.shape == (8, K, A)
    spread = (explored - greedy).std()
    assert 0.2 < spread < 0.4  # noise of std 0.3 (a little less where clipped)


# --------------------------------------------------------------------------- replay rows
def test_ctde_replay_rows_are_the_state_then_every_uavs_observation_with_the_team_reward():
    rng = np.random.default_rng(3)
    agent = ctde(batch_size=512)
    (s, o), (ns, no) = observation(3, rng), observation(3, rng)
    act = rng.uniform(-1, 1, (3, K, A))
    agent.observe((s, o), act, [1.0, 2.0, 3.0], (ns, no), [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])
    # The team reward handed over once per UAV (K equal values) is stored once.
    agent.observe((s, o), act, np.repeat([[4.0], [5.0], [6.0]], K, axis=1), (ns, no), [0.0] * 3, [0.0] * 3)
    obs, action, reward, next_obs, done = agent.buffer.rows()
    np.testing.assert_allclose(obs[:3], np.concatenate([s, o.reshape(3, -1)], 1), rtol=1e-6)
    np.testing.assert_allclose(next_obs[:3], np.concatenate([ns, no.reshape(3, -1)], 1), rtol=1e-6)
    np.testing.assert_allclose(action[:3], act.reshape(3, K * A), rtol=1e-6)
    np.testing.assert_array_equal(reward, [1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(done[:3], [0, 1, 0])  # terminated, not truncated: truncation bootstraps


def test_ctde_demonstrations_are_replay_rows_and_rows_of_their_own():
    rng = np.random.default_rng(4)
    agent = ctde()
    (s, o), (ns, no) = observation(3, rng), observation(3, rng)
    act = rng.uniform(-1, 1, (3, K, A))
    agent.add_demonstrations((s, o), act, [1.0, 2.0, 3.0], (ns, no), [0.0, 0.0, 1.0])
    for buffer in (agent.buffer, agent._demos):
        obs, action, reward, next_obs, done = buffer.rows()
        np.testing.assert_allclose(obs, np.concatenate([s, o.reshape(3, -1)], 1), rtol=1e-6)
        np.testing.assert_allclose(next_obs, np.concatenate([ns, no.reshape(3, -1)], 1), rtol=1e-6)
        np.testing.assert_allclose(action, act.reshape(3, K * A), rtol=1e-6)
        np.testing.assert_array_equal(reward, [1, 2, 3])
        np.testing.assert_array_equal(done, [0, 0, 1])
    assert agent.env_steps == 0  # demonstrations are not env steps
    single = ctde()
    single.add_demonstrations((s[:1], o[:1]), act[:1], [1.0], (ns[:1], no[:1]), [0.0])  # one transition is enough
    assert len(single.buffer) == 1
    with pytest.raises(ValueError, match="no transitions"):
        ctde().add_demonstrations((s[:0], o[:0]), act[:0], [], (ns[:0], no[:0]), [])


@pytest.mark.parametrize("share", [True, False])
def test_independent_rows_are_each_uavs_own_observation_with_the_team_reward(share):
    rng = np.random.default_rng(5)
    n = 2  # not K, so rows of envs and rows of UAVs cannot be confused
    agent = independent(share=share, batch_size=512)
    (s, o), (ns, no) = observation(n, rng), observation(n, rng)
    act = rng.uniform(-1, 1, (n, K, A))
    agent.observe((s, o), act, [1.0, 2.0], (ns, no), [0.0, 1.0], [0.0, 0.0])
    demo = independent(share=share)
    demo.add_demonstrations((s, o), act, [1.0, 2.0], (ns, no), [0.0, 1.0])
    ids = np.eye(K)
    for rows in [agent.buffers[i].rows() for i in range(len(agent.buffers))], [b.rows() for b in demo._demos]:
        if share:
            ((obs, action, reward, next_obs, done),) = rows
            want_obs = np.concatenate([o, np.broadcast_to(ids, (n, K, K))], 2).reshape(n * K, -1)
            want_next = np.concatenate([no, np.broadcast_to(ids, (n, K, K))], 2).reshape(n * K, -1)
            np.testing.assert_allclose(obs, want_obs, rtol=1e-6)
            np.testing.assert_allclose(next_obs, want_next, rtol=1e-6)
            np.testing.assert_allclose(action, act.reshape(n * K, A), rtol=1e-6)
            np.testing.assert_array_equal(reward, [1.0] * K + [2.0] * K)
            np.testing.assert_array_equal(done, [0.0] * K + [1.0] * K)
        else:
            assert len(rows) == K
            for i, (obs, action, reward, next_obs, done) in enumerate(rows):
                np.testing.assert_allclose(obs, o[:, i], rtol=1e-6)
                np.testing.assert_allclose(next_obs, no[:, i], rtol=1e-6)
                np.testing.assert_allclose(action, act[:, i], rtol=1e-6)
                np.testing.assert_array_equal(reward, [1.0, 2.0])
                np.testing.assert_array_equal(done, [0.0, 1.0])


# --------------------------------------------------------------------------- learning
def _batch(rng, b=6):
    (s, o), (ns, no) = observation(b, rng), observation(b, rng)
    f = lambda x: torch.as_tensor(x, dtype=torch.float32)
    return {
        "obs": f(np.concatenate([s, o.reshape(b, -1)], 1)),
        "next_obs": f(np.concatenate([ns, no.reshape(b, -1)], 1)),
        "action": f(rng.uniform(-1, 1, (b, K * A))),
        "reward": f(rng.normal(size=b)),
        "done": f(rng.integers(0, 2, b)),
    }


def _maddpg_terms(agent, batch):
    """Per agent i: Q1(s, a_1..pi_i(o_i)..a_K) with the other agents' actions from the batch, by hand."""
    state, obs = batch["obs"][:, :S], batch["obs"][:, S:].reshape(-1, K, D)
    with torch.no_grad():
        pi = agent.actors(obs)
        qs = []
        for i in range(K):
            joint = batch["action"].reshape(-1, K, A).clone()
            joint[:, i] = pi[:, i]
            qs.append(agent.critic.q1(state, joint.reshape(-1, K * A)))
    return state, obs, qs


def test_ctde_actor_loss_is_maddpgs_per_agent_q_with_td3_bc_worked_by_hand():
    """Without demonstrations: mean_i -mean Q_i.  With them: mean_i (-mean Q_i / mean |Q_i|) + w(t) mean((pi(o_d) -
    a_d) / reach)^2, w(t) = bc_weight (1 - t / bc_decay_updates); within critic_warmup the Q term is left out."""
    rng = np.random.default_rng(6)
    agent = ctde(bc_weight=0.5, bc_decay_updates=10, critic_warmup=4, bc_in_reach=True, residual_scale=(0.5, 0.25))
    batch, demo = _batch(rng), _batch(rng)
    state, obs, qs = _maddpg_terms(agent, batch)
    d_obs = demo["obs"][:, S:].reshape(-1, K, D)
    with torch.no_grad():
        bc = (((agent.actors(d_obs) - demo["action"].reshape(-1, K, A)) / torch.tensor([0.5, 0.25])) ** 2).mean()
    action = batch["action"]

    agent.num_updates = 4  # still warming the critic up: cloning alone, at w = 0.5 (1 - 0.4) = 0.3
    assert agent.actor_step(state, obs, action, range(K), demo=copy_dict(demo)) == pytest.approx(
        0.3 * bc.item(), rel=1e-5
    )
    assert agent.actor_step(state, obs, action, range(K)) is None  # nothing to learn from yet
    fresh = ctde(bc_weight=0.5, bc_decay_updates=10, critic_warmup=4, bc_in_reach=True, residual_scale=(0.5, 0.25))
    fresh.num_updates = 5  # w = 0.25, with the Q term
    state, obs, qs = _maddpg_terms(fresh, batch)
    with torch.no_grad():
        bc = (((fresh.actors(d_obs) - demo["action"].reshape(-1, K, A)) / torch.tensor([0.5, 0.25])) ** 2).mean()
    want = np.mean([(-q.mean() / q.abs().mean()).item() for q in qs]) + 0.25 * bc.item()
    info = {}
    assert fresh.actor_step(state, obs, action, range(K), demo=copy_dict(demo), info=info) == pytest.approx(
        want, rel=1e-5
    )
    assert info["q_policy"] == pytest.approx(np.mean([q.mean().item() for q in qs]), rel=1e-5)
    assert info["bc_loss"] == pytest.approx(bc.item(), rel=1e-5)

    plain = ctde(bc_weight=0.5)  # cloning asked for, no demonstration batch given: the plain Q term
    plain.num_updates = 1  # past the (zero) warm-up
    state, obs, qs = _maddpg_terms(plain, batch)
    before = np.mean([q.mean().item() for q in qs])
    assert plain.actor_step(state, obs, action, range(K)) == pytest.approx(-before, rel=1e-5)
    _, _, qs = _maddpg_terms(plain, batch)
    assert np.mean([q.mean().item() for q in qs]) > before  # the step ascends Q


def copy_dict(batch):
    return {k: v.clone() for k, v in batch.items()}


def test_ctde_critic_loss_is_the_td_target_with_smoothed_per_channel_target_actions_eqs_24_25():
    """y = r + gamma (1 - d) min(Q1', Q2')(s', clip(pi'(o') + clip(sigma eps, -c, c) scale, -1, 1))."""
    rng = np.random.default_rng(7)
    agent = ctde(policy_noise=0.4, noise_clip=0.5, noise_scale=(0.5, 2.0), gamma=0.9, policy_delay=2)
    batch = _batch(rng)
    g = copy_of(agent.generator)
    ns, no = batch["next_obs"][:, :S], batch["next_obs"][:, S:].reshape(-1, K, D)
    with torch.no_grad():
        next_act = agent.actors_target(no)
        eps = (torch.randn(next_act.shape, generator=g) * 0.4).clamp(-0.5, 0.5)
        next_act = (next_act + eps * torch.tensor([0.5, 2.0])).clamp(-1, 1)
        tq1, tq2 = agent.critic_target(ns, next_act.reshape(-1, K * A))
        y = batch["reward"] + 0.9 * (1 - batch["done"]) * torch.minimum(tq1, tq2)
        q1, q2 = agent.critic(batch["obs"][:, :S], batch["action"])
        want = ((q1 - y) ** 2).mean() + ((q2 - y) ** 2).mean()
    info = agent.update(copy_dict(batch))
    assert info["critic_loss"] == pytest.approx(want.item(), rel=1e-5)
    assert "actor_loss" not in info  # the actor waits policy_delay updates
    assert "actor_loss" in agent.update(copy_dict(batch)) and agent.num_updates == 2


def test_ctde_critics_take_the_configs_shape_and_targets_take_no_gradient():
    lean = ctde(twin=False, critic_layer_norm=True, critic_hidden=(12, 6))
    assert lean.critic.q2_net is None
    widths = [m.out_features for m in lean.critic.q1_net.modules() if isinstance(m, nn.Linear)]
    assert widths == [12, 6, 1]
    assert any(isinstance(m, nn.LayerNorm) for m in lean.critic.q1_net.modules())
    for net in (lean.actors_target, lean.critic_target):
        assert not any(p.requires_grad for p in net.parameters())
    default = CTDETD3(K, D, S, A, mlp_actor)  # documented defaults: shared actor, team reward, UTD 1, seed 0
    assert default.actors.share and not default.per_agent_reward and default.updates_per_step == 1
    same = CTDETD3(K, D, S, A, mlp_actor, seed=0)
    for a, b in zip(default.actors.parameters(), same.actors.parameters()):
        assert torch.equal(a, b)


def test_make_multi_agent_builds_the_asked_actors():
    mlp = make_multi_agent("ctde", "td3", K, D, S, A, overrides={"actor_hidden": (12,)})
    assert [m.out_features for m in mlp.actors.nets[0].modules() if isinstance(m, nn.Linear)] == [12, A]
    wide = make_multi_agent("ctde", "gdmtd3", K, D, S, A, overrides={"diffusion_hidden": 24})
    assert isinstance(wide.actors.nets[0], DiffusionActor)
    assert wide.actors.nets[0].eps_net.state_mlp[0].out_features == 24
    base = nn.Linear(D + K, A)
    options = {"residual_scale": (0.1,), "actor_hidden": (12,), "residual_ramp_updates": 10}
    on_base = make_multi_agent("ctde", "td3", K, D, S, A, base=base, overrides=options)
    actor = on_base.actors.nets[0]
    assert isinstance(actor, ResidualActor) and actor.base is base
    assert torch.equal(actor.scale, torch.full((A,), 0.1))
    assert [m.out_features for m in actor.residual.modules() if isinstance(m, nn.Linear)] == [12, A]
    assert actor.ramp.item() == 0.0  # ramped in from no share at the first update ...
    sd = on_base.state_dict()
    sd["num_updates"] = 5
    resumed = make_multi_agent("ctde", "td3", K, D, S, A, base=base, overrides=options)
    resumed.load_state_dict(sd)
    assert resumed.actors.nets[0].ramp.item() == 0.5  # ... to 5 / 10 of it after 5 updates, also when resumed
    assert make_multi_agent("ctde", "td3", K, D, S, A)._seed == 0


# --------------------------------------------------------------------------- streams and checkpoints
@pytest.mark.parametrize("setting", ["ctde", "independent"])
def test_diffusion_learners_reproduce_whatever_the_global_torch_stream(setting):
    """Every draw (the chains, the replay and demonstration batches) comes from the learner's own seeded streams."""

    def run(global_seed):
        rng = np.random.default_rng(8)
        agent = make_multi_agent(
            setting,
            "gdmtd3",
            K,
            D,
            S,
            A,
            seed=5,
            share=False,
            overrides={
                "learning_starts": 0,
                "batch_size": 4,
                "bc_weight": 0.5,
                "demo_fraction": 0.5,
                "critic_hidden": (8,),
                "diffusion_hidden": 8,
                "denoising_steps": 2,
                "policy_delay": 1,
            },
        )
        o, nxt = observation(4, rng), observation(4, rng)
        agent.add_demonstrations(o, rng.uniform(-1, 1, (4, K, A)), np.ones(4), nxt, np.zeros(4))
        torch.manual_seed(global_seed)
        actions = [agent.act(o, True), agent.act(o, False)]
        for _ in range(3):
            torch.manual_seed(global_seed + 1)
            agent.observe(o, actions[0], np.ones(4), nxt, np.zeros(4), np.zeros(4))
        return actions, [
            p.detach().clone() for p in (agent.actors if setting == "ctde" else agent.learners[0].actor).parameters()
        ]

    (acts_a, params_a), (acts_b, params_b) = run(0), run(123)
    for a, b in zip(acts_a, acts_b):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(params_a, params_b):
        assert torch.equal(a, b)


@pytest.mark.parametrize("make", [ctde, independent], ids=["ctde", "independent"])
def test_a_checkpoint_resumes_the_update_schedule_the_streams_and_the_replay(make):
    """Half an update per env step: the owed half survives the round trip, and so do the replay rows."""
    rng = np.random.default_rng(9)
    agent = make(updates_per_step=0.5, exploration_noise=0.2)
    obs = [observation(1, rng) for _ in range(6)]
    for t in range(3):
        agent.observe(obs[t], agent.act(obs[t], True), [1.0], obs[t + 1], [0.0], [0.0])
    assert "buffer" not in agent.state_dict() and "buffers" not in agent.state_dict()  # replay only when asked
    resumed = make(updates_per_step=0.5, exploration_noise=0.2)
    resumed.load_state_dict(agent.state_dict(include_buffer=True))
    for t in range(3, 5):
        a, b = agent.act(obs[t], True), resumed.act(obs[t], True)
        np.testing.assert_array_equal(a, b)
        agent.observe(obs[t], a, [1.0], obs[t + 1], [0.0], [0.0])
        resumed.observe(obs[t], b, [1.0], obs[t + 1], [0.0], [0.0])
    assert resumed.num_updates == agent.num_updates and resumed.env_steps == agent.env_steps == 5
    np.testing.assert_array_equal(resumed.act(obs[5], True), agent.act(obs[5], True))


def test_ctde_checkpoint_without_an_evaluation_seed_keeps_the_learners_own():
    old = ctde(seed=7).state_dict()
    del old["eval_seed"]
    agent = ctde(seed=3)
    agent.load_state_dict(old)
    assert agent.eval_generator.initial_seed() == ctde(seed=3).eval_generator.initial_seed()
    assert agent.eval_generator.initial_seed() != ctde(seed=7).eval_generator.initial_seed()


@pytest.mark.parametrize("share", [True, False])
def test_independent_metrics_average_every_learners_updates(share):
    rng = np.random.default_rng(10)
    agent = independent(share=share, batch_size=2)
    o, nxt = observation(2, rng), observation(2, rng)
    info = agent.observe(o, agent.act(o, True), [1.0, 1.0], nxt, [0.0, 0.0], [0.0, 0.0])
    learners = 1 if share else K
    assert info.counts["critic_loss"] == 2 * learners  # two env steps, one update each, per learner
    assert isinstance(agent, IndependentTD3) and agent.num_updates == 2 * learners
