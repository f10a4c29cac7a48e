"""The pooled critic (``critic_arch='set'``): the flat state's UAV layout against the geometry, the critic's
invariances (renaming the UAVs, a full turn of a phase), its wiring into the learners and its errors; and the
pessimistic actor objective (``actor_objective='min'``)."""

import numpy as np
import pytest
import torch

from agents.multi_agent import make_multi_agent
from agents.networks import SetCritic, TwinCritic
from agents.registry import make_agent
from agents.td3 import TD3Config, actor_value
from swarm_env import SwarmConfig
from swarm_env.eavesdropper import eve_position_3d
from swarm_env.simulator import SwarmSimulator, state_dim, state_layout

SEED = 12_345


@pytest.mark.parametrize(("k", "e", "observation"), [(5, 1, "phase"), (4, 2, "phase"), (6, 1, "paper")])
def test_state_layout_picks_each_uavs_position_and_phases(k, e, observation):
    """state[..., uav_index[k]] is UAV k's position scaled to [-1, 1] and, with the phase observation, the cos and
    sin of its phase at each eavesdropper, worked from the geometry; the two index sets cover the state once."""
    cfg = SwarmConfig(num_uavs=k, num_eavesdroppers=e, observation=observation)
    sim = SwarmSimulator(cfg, num_envs=2)
    sim.reset(0, SEED)
    sim.reset(1, SEED + 1)
    state = sim.states()
    uav, glob = state_layout(cfg)
    assert uav.shape == (k, 3 + (2 * e if observation == "phase" else 0))
    assert sorted(np.concatenate([uav.ravel(), glob]).tolist()) == list(range(state_dim(cfg)))
    low, high = (np.asarray(b) for b in cfg.uav_bounds)
    np.testing.assert_allclose(state[:, uav[:, :3]], 2 * (sim.positions - low) / (high - low) - 1, atol=1e-6)
    eve_low = np.array([cfg.eve_area_x[0], cfg.eve_area_y[0]])
    eve_high = np.array([cfg.eve_area_x[1], cfg.eve_area_y[1]])
    eve_xy = 2 * (sim.eve.position_xy - eve_low) / (eve_high - eve_low) - 1  # (B, E, 2)
    np.testing.assert_allclose(state[:, glob[: 2 * e]], eve_xy.reshape(2, -1), atol=1e-6)
    if observation == "phase":
        centre = sim.positions.mean(axis=1)
        eve = eve_position_3d(sim.eve.position_xy)
        for j in range(e):
            to_eve = eve[:, j] - centre
            to_bs = np.asarray(cfg.bs_position) - centre
            g = to_eve / np.linalg.norm(to_eve, axis=-1, keepdims=True) - to_bs / np.linalg.norm(
                to_bs, axis=-1, keepdims=True
            )
            psi = cfg.phase_constant * np.einsum("bkd,bd->bk", sim.positions - centre[:, None], g)
            np.testing.assert_allclose(state[:, uav[:, 3 + 2 * j]], np.cos(psi), atol=1e-5)
            np.testing.assert_allclose(state[:, uav[:, 4 + 2 * j]], np.sin(psi), atol=1e-5)


def _critic(k=4, channels=3, angles=(0, 1, 0), twin=True):
    torch.manual_seed(0)
    uav = np.arange(3 * k).reshape(k, 3)
    glob = np.arange(3 * k, 3 * k + 2)
    return SetCritic(3 * k + 2, k * channels, uav, glob, angles, hidden=(32, 32), width=16, twin=twin)


def test_renaming_the_uavs_leaves_q_unchanged_and_moving_one_does_not():
    critic, k = _critic(), 4
    obs, act = torch.randn(6, 3 * k + 2), torch.rand(6, 3 * k) * 2 - 1
    perm = torch.tensor([2, 0, 3, 1])
    obs_p = torch.cat((obs[:, : 3 * k].reshape(6, k, 3)[:, perm].reshape(6, -1), obs[:, 3 * k :]), dim=1)
    act_p = act.reshape(6, k, 3)[:, perm].reshape(6, -1)
    q1, q2 = critic(obs, act)
    p1, p2 = critic(obs_p, act_p)
    torch.testing.assert_close(p1, q1)
    torch.testing.assert_close(p2, q2)
    only_actions = critic(obs, act_p)[0]  # the actions renamed but not the UAVs: another swarm
    assert (only_actions - q1).abs().max() > 1e-4


def test_a_full_turn_of_the_phase_channel_is_the_same_action():
    """Channel 1 is an angle pi a: a = -1 and a = 1 are one phase, so Q is equal there; the plain channel 0 at -1
    and 1 is two different actions."""
    critic, k = _critic(), 4
    obs, act = torch.randn(5, 3 * k + 2), torch.rand(5, 3 * k) * 2 - 1
    lo, hi = act.clone().reshape(5, k, 3), act.clone().reshape(5, k, 3)
    lo[:, 2, 1], hi[:, 2, 1] = -1.0, 1.0
    torch.testing.assert_close(critic.q1(obs, lo.reshape(5, -1)), critic.q1(obs, hi.reshape(5, -1)))
    lo[:, 2, 0], hi[:, 2, 0] = -1.0, 1.0
    assert (critic.q1(obs, lo.reshape(5, -1)) - critic.q1(obs, hi.reshape(5, -1))).abs().max() > 1e-4


def test_q1_is_the_first_tower_and_no_second_without_twin():
    critic = _critic()
    obs, act = torch.randn(3, 14), torch.rand(3, 12)
    torch.testing.assert_close(critic.q1(obs, act), critic(obs, act)[0])
    single = _critic(twin=False)
    assert single(obs, act)[1] is None and len(single.towers) == 1


def test_the_learners_build_the_critic_the_config_names():
    cfg = SwarmConfig(num_uavs=4, action_mode="formation", observation="phase")
    layout = state_layout(cfg)
    obs_dim, act_dim = state_dim(cfg), 4 * 11
    for algo in ("td3", "gdmtd3"):
        agent = make_agent(algo, obs_dim, act_dim, overrides={"critic_arch": "set"}, critic_layout=layout)
        assert isinstance(agent.learner.critic, SetCritic)
        assert isinstance(agent.learner.critic_target, SetCritic)
        assert isinstance(make_agent(algo, obs_dim, act_dim, critic_layout=layout).learner.critic, TwinCritic)
    ctde = make_multi_agent("ctde", "td3", 4, 20, obs_dim, 11, overrides={"critic_arch": "set"}, critic_layout=layout)
    assert isinstance(ctde.critic, SetCritic)
    q1, q2 = ctde.critic(torch.zeros(2, obs_dim), torch.zeros(2, act_dim))
    assert q1.shape == (2,) and q2.shape == (2,)


def test_bad_critic_settings_are_named():
    with pytest.raises(ValueError, match="critic_arch"):
        make_agent("td3", 10, 4, overrides={"critic_arch": "deep"})
    with pytest.raises(ValueError, match="layout"):
        make_agent("td3", 14, 12, overrides={"critic_arch": "set"})
    with pytest.raises(ValueError, match="independent"):
        make_multi_agent("independent", "td3", 4, 20, 14, 3, overrides={"critic_arch": "set"})
    with pytest.raises(ValueError, match="act_dim=10 must be K=4 blocks"):
        SetCritic(14, 10, np.arange(12).reshape(4, 3), np.arange(12, 14))
    with pytest.raises(ValueError, match="obs_dim=12"):
        SetCritic(12, 12, np.arange(12).reshape(4, 3), np.arange(12, 14))


class _FixedTwins(torch.nn.Module):
    """Q1 = sum of the action, Q2 = 1 - Q1: the two disagree everywhere but at sum 0.5."""

    def q1(self, obs, act):
        return act.sum(-1)

    def forward(self, obs, act):
        return act.sum(-1), 1.0 - act.sum(-1)


def test_the_pessimistic_actor_ascends_the_lower_twin():
    critic, obs = _FixedTwins(), torch.zeros(3, 2)
    act = torch.tensor([[0.0, 0.1], [0.4, 0.5], [1.0, 0.0]])  # sums 0.1, 0.9, 1.0: Q2 = 0.9, 0.1, 0.0
    torch.testing.assert_close(actor_value(critic, obs, act, "q1"), torch.tensor([0.1, 0.9, 1.0]))
    torch.testing.assert_close(actor_value(critic, obs, act, "min"), torch.tensor([0.1, 0.1, 0.0]))
    one = _critic(twin=False)
    o, a = torch.randn(2, 14), torch.rand(2, 12)
    torch.testing.assert_close(actor_value(one, o, a, "min"), one.q1(o, a))  # no twin: Q1
    with pytest.raises(ValueError, match="actor_objective"):
        TD3Config(actor_objective="max")


def test_the_learner_steps_its_actor_on_the_objective_it_is_given():
    """One update from the same seed and batch: the twin-minimum actor reports Q of the policy at most Q1's, and its
    actor moves differently (the objective reaches the actor's gradient)."""
    g = torch.Generator().manual_seed(0)
    batch = {
        "obs": torch.randn(32, 6, generator=g),
        "action": torch.rand(32, 2, generator=g) * 2 - 1,
        "reward": torch.randn(32, generator=g),
        "next_obs": torch.randn(32, 6, generator=g),
        "done": torch.zeros(32),
    }
    runs = {}
    for objective in ("q1", "min"):
        learner = make_agent("td3", 6, 2, overrides={"actor_objective": objective, "policy_delay": 1}).learner
        info = learner.update(batch)
        runs[objective] = (info["q_policy"], torch.cat([p.flatten() for p in learner.actor.parameters()]))
    assert runs["min"][0] <= runs["q1"][0] + 1e-9
    assert (runs["min"][1] - runs["q1"][1]).abs().max() > 1e-6
