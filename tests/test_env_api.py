"""Conformance: PettingZoo, SuperSuit and Gymnasium test suites on the swarm envs."""

import pickle
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    state_test,
)
from pettingzoo.utils.conversions import parallel_to_aec

from swarm_env import FlatSwarmEnv, SharedRewardWrapper, SwarmConfig, parallel_env, swarmcb_v0

SMALL = dict(num_uavs=3, episode_length=30)


def test_parallel_api():
    parallel_api_test(parallel_env(**SMALL), num_cycles=100)


def test_parallel_api_with_shared_reward_wrapper():
    parallel_api_test(SharedRewardWrapper(parallel_env(**SMALL)), num_cycles=60)
    parallel_api_test(SharedRewardWrapper(parallel_env(**SMALL), mode="difference"), num_cycles=60)


def test_parallel_seed():
    parallel_seed_test(lambda: parallel_env(**SMALL), num_cycles=60)


def test_space_dicts_are_the_space_methods_objects():
    """ParallelEnv declares observation_spaces / action_spaces; wrappers that read them must get the very
    objects observation_space(agent) / action_space(agent) return, in every action mode."""
    for mode in ("velocity", "formation"):
        env = parallel_env(action_mode=mode, **SMALL)
        assert set(env.observation_spaces) == set(env.action_spaces) == set(env.possible_agents)
        for agent in env.possible_agents:
            assert env.observation_spaces[agent] is env.observation_space(agent)
            assert env.action_spaces[agent] is env.action_space(agent)
        assert env.action_space("uav_0").shape == ((11,) if mode == "formation" else (4,))
        obs, _ = env.reset(seed=3)
        assert all(env.observation_spaces[a].contains(o) for a, o in obs.items())


def test_max_cycles():
    max_cycles_test(swarmcb_v0)


def test_aec_api():
    api_test(parallel_to_aec(parallel_env(**SMALL)), num_cycles=60)


def test_aec_env_has_the_team_reward_options():
    """swarmcb_v0.env(reward=...) is the AEC view of the same wrapped env: the API test passes, and every
    agent's reward is the parallel SharedRewardWrapper's team reward on the same seed and actions."""
    api_test(swarmcb_v0.env(reward="shared", **SMALL), num_cycles=40)
    aec = swarmcb_v0.env(reward="shared", **SMALL)
    par = SharedRewardWrapper(parallel_env(**SMALL))
    aec.reset(seed=5)
    par.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(3):
        actions = {a: rng.uniform(-1, 1, 4).astype(np.float32) for a in par.agents}
        for agent in aec.agents:
            aec.step(actions[agent])
        _, team, *_ = par.step(actions)
        assert {a: aec.rewards[a] for a in aec.agents} == team
        assert len(set(team.values())) == 1
    with pytest.raises(ValueError, match="reward"):
        parallel_env(reward="team", **SMALL)


def test_render():
    render_test(lambda render_mode=None: swarmcb_v0.env(render_mode=render_mode, num_uavs=3))


def test_state():
    state_test(swarmcb_v0.env(**SMALL), parallel_env(**SMALL), num_cycles=10)


def test_supersuit_vector_env():
    import supersuit as ss

    venv = ss.pettingzoo_env_to_vec_env_v1(SharedRewardWrapper(parallel_env(**SMALL)))
    venv = ss.concat_vec_envs_v1(venv, 2, num_cpus=0, base_class="gymnasium")
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (2 * 3, 4 * 3 + 6)
    for _ in range(40):  # crosses an episode end: supersuit autoresets
        actions = np.stack([venv.action_space.sample() for _ in range(venv.num_envs)])
        obs, rew, term, trunc, infos = venv.step(actions)
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
    venv.close()


def test_gymnasium_check_env_flat():
    check_env(FlatSwarmEnv(SwarmConfig(**SMALL)), skip_render_check=True)


def test_gymnasium_check_env_registered():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # check_env notes that make() wraps the env
        env = gymnasium.make("SwarmCB-Flat-v0", **SMALL)
        check_env(env.unwrapped, skip_render_check=True)
        check_env(env, skip_render_check=True)
    assert env.unwrapped.config.num_uavs == 3
    assert env.observation_space.shape == (11,) and env.action_space.shape == (12,)


def test_pickle_round_trip_keeps_the_episode():
    env = SharedRewardWrapper(parallel_env(render_mode="rgb_array", **SMALL))
    env.reset(seed=3)
    env.render()
    clone = pickle.loads(pickle.dumps(env))
    actions = {a: np.full(4, 0.3, np.float32) for a in env.agents}
    a = env.step(actions)
    b = clone.step(actions)
    assert a[1] == b[1]
    assert all(np.array_equal(a[0][k], b[0][k]) for k in a[0])
    env.close()
