"""Every env is a view of one batched core: the same seeds give the same numbers, bit for bit."""

import numpy as np
import pytest

from swarm_env import FlatSwarmEnv, SharedRewardWrapper, SwarmArrayEnv, SwarmConfig, links, parallel_env, physics
from swarm_env.simulator import SWARM_INFO_KEYS, SwarmSimulator
from swarm_env.slot import slot_outcome, team_reward
from swarm_env.vector import SwarmArrayVectorEnv, SwarmVectorEnv

CFG = SwarmConfig(num_uavs=8, episode_length=12)


def _actions(n, k=8, seed=0, dim=4):
    return np.random.default_rng(seed).uniform(-1.1, 1.1, (n, k, dim)).astype(np.float32)


@pytest.mark.parametrize("mode", ["velocity", "position", "formation"])
def test_flat_env_is_the_vector_core_with_one_env(mode):
    cfg = CFG.replace(action_mode=mode)
    flat, vec = FlatSwarmEnv(cfg), SwarmVectorEnv(cfg, num_envs=1)
    s, info = flat.reset(seed=4)
    vs, vinfo = vec.reset(seed=4)
    np.testing.assert_array_equal(s, vs[0])
    for a in _actions(cfg.episode_length, dim=flat.action_space.shape[0] // cfg.num_uavs):
        s, r, term, trunc, info = flat.step(a.reshape(-1))
        vs, vr, vterm, vtrunc, vinfo = vec.step(a.reshape(1, -1))
        np.testing.assert_array_equal(s, vs[0])
        assert r == vr[0] == vinfo["team_reward"][0]
        assert (term, trunc) == (vterm[0], vtrunc[0])
        for key in SWARM_INFO_KEYS + ("penalty",):
            assert info[key] == vinfo[key][0], key
    assert trunc


@pytest.mark.parametrize("reward_mode", ["shared", "difference"])
def test_array_env_is_the_parallel_env_stacked(reward_mode):
    arr = SwarmArrayEnv(CFG, reward_mode=reward_mode)
    par = SharedRewardWrapper(parallel_env(config=CFG), mode=reward_mode)
    obs, _ = arr.reset(seed=8)
    pobs, _ = par.reset(seed=8)
    np.testing.assert_array_equal(obs.obs, np.stack([pobs[a] for a in par.possible_agents]))
    for a in _actions(CFG.episode_length, seed=1):
        obs, rewards, _, trunc, info = arr.step(a)
        pobs, prewards, _, ptruncs, pinfos = par.step(dict(zip(par.possible_agents, a)))
        np.testing.assert_array_equal(obs.obs, np.stack([pobs[a] for a in par.possible_agents]))
        np.testing.assert_array_equal(obs.state, par.state())
        np.testing.assert_array_equal(rewards, [prewards[a] for a in par.possible_agents])
        assert info["secrecy_rate"] == pinfos["uav_0"]["secrecy_rate"] and trunc == ptruncs["uav_0"]


def test_array_vector_env_with_one_env_is_the_array_env():
    arr, vec = SwarmArrayEnv(CFG), SwarmArrayVectorEnv(CFG, num_envs=1)
    obs, _ = arr.reset(seed=3)
    vobs, _ = vec.reset(seed=3)
    np.testing.assert_array_equal(obs.obs, vobs.obs[0])
    for a in _actions(CFG.episode_length, seed=2):
        obs, rewards, _, _, info = arr.step(a)
        vobs, vrewards, _, _, vinfo = vec.step(a[None])
        np.testing.assert_array_equal(obs.obs, vobs.obs[0])
        np.testing.assert_array_equal(obs.state, vobs.state[0])
        assert rewards[0] == vrewards[0] == info["team_reward"] == vinfo["team_reward"][0]


def test_the_wrapper_reads_the_step_instead_of_recomputing(monkeypatch):
    env = SharedRewardWrapper(parallel_env(config=CFG))
    env.reset(seed=0)
    calls = []
    real = links.checked_metrics
    monkeypatch.setattr(links, "checked_metrics", lambda *a, **k: calls.append(1) or real(*a, **k))
    monkeypatch.setattr(links, "secrecy_metrics", lambda *a, **k: pytest.fail("recomputed the secrecy rate"))
    monkeypatch.setattr(physics, "secrecy_metrics", lambda *a, **k: pytest.fail("recomputed the secrecy rate"))
    env.step(dict(zip(env.possible_agents, _actions(1)[0])))
    assert len(calls) == 1  # the one physics call of the env's step


def test_team_reward_is_eq_20_from_the_physics():
    """eq. (20) against figures recomputed from the joint state with the public physics API."""
    env = FlatSwarmEnv(CFG)
    env.reset(seed=5)
    for a in _actions(5, seed=3):
        old, _, _ = env.joint_state()
        _, r, _, _, info = env.step(a.reshape(-1))
        pos, w, eve = env.joint_state()
        secrecy = physics.secrecy_metrics(pos, w, eve, CFG).secrecy_rate
        energy = physics.flight_energy((pos - old) / CFG.slot_duration, CFG)
        expected = CFG.secrecy_weight * secrecy - CFG.energy_weight * energy / CFG.energy_scale - info["penalty"]
        assert r == pytest.approx(float(expected), rel=1e-12, abs=1e-12)


def test_difference_rewards_equal_silencing_each_uav_in_turn():
    """The batched counterfactuals against K separate physics calls, each with one weight set to 0."""
    sim = SwarmSimulator(CFG, num_envs=3, difference_rewards=True)
    for i in range(3):
        sim.reset(i, 10 + i)
    outcome = sim.step(_actions(3, seed=4).astype(np.float64).clip(-1, 1))
    eve = sim.eve_positions()
    for b in range(3):
        for k in range(CFG.num_uavs):
            w = sim.weights[b].copy()
            w[k] = 0.0
            without = physics.secrecy_metrics(sim.positions[b], w, eve[b], CFG).secrecy_rate
            expected = CFG.secrecy_weight * (outcome.metrics.secrecy_rate[b] - without) + outcome.rewards[b, k]
            assert outcome.difference_rewards[b, k] == pytest.approx(float(expected), rel=1e-12, abs=1e-12)


def test_slot_outcome_is_what_the_env_pays():
    """The pure slot function (the optimiser's scorer) pays exactly the env's step for the same eavesdropper."""
    env = FlatSwarmEnv(CFG)
    env.reset(seed=6)
    for a in _actions(4, seed=5):
        pos, _, _ = env.joint_state()
        eve_next = env.next_eve_position()
        _, _, outcome = slot_outcome(pos[None], a[None].astype(np.float64).clip(-1, 1), eve_next[None], CFG)
        _, r, _, _, _ = env.step(a.reshape(-1))
        assert outcome.team_reward[0] == r
        assert team_reward(outcome.metrics.secrecy_rate, outcome.rewards, CFG)[0] == r


def test_obs_and_state_dims_take_the_config():
    from swarm_env.simulator import obs_dim, state_dim

    for cfg in (SwarmConfig(num_uavs=3), SwarmConfig(num_uavs=5, observation="phase", num_eavesdroppers=2)):
        sim = SwarmSimulator(cfg, 1)
        sim.reset(0, 1)
        assert (
            obs_dim(cfg)
            == obs_dim(cfg.num_uavs, cfg.observation, cfg.num_eavesdroppers)
            == sim.observations().shape[-1]
        )
        assert (
            state_dim(cfg) == state_dim(cfg.num_uavs, cfg.observation, cfg.num_eavesdroppers) == sim.states().shape[-1]
        )
