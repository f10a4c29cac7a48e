"""Multi-agent learners: centralised critic shapes, per-agent updates, decentralised execution, learning."""

import numpy as np
import pytest
import torch

from agents.multi_agent import CTDETD3, IndependentTD3, make_multi_agent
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
