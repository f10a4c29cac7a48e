"""The vectorised envs equal B separate envs, step by step, across autoresets."""

import numpy as np
import pytest

from swarm_env import FlatSwarmEnv, SwarmArrayEnv, SwarmConfig
from swarm_env.simulator import SWARM_INFO_KEYS
from swarm_env.vector import SwarmArrayVectorEnv, SwarmVectorEnv

CFG = SwarmConfig(num_uavs=3, episode_length=30)
B = 4


def separate_step(envs, done, actions, seeds_used):
    """NEXT_STEP autoreset by hand: an env whose last step ended resets and ignores its action."""
    out = []
    for i, env in enumerate(envs):
        if done[i]:
            obs, info = env.reset()
            out.append((obs, 0.0, False, info))
            done[i] = False
        else:
            obs, r, term, trunc, info = env.step(actions[i])
            out.append((obs, r, trunc, info))
            done[i] = term or trunc
    return out


def test_vector_env_equals_separate_flat_envs():
    venv = SwarmVectorEnv(CFG, num_envs=B)
    envs = [FlatSwarmEnv(CFG) for _ in range(B)]
    obs, infos = venv.reset(seed=100)
    for i, env in enumerate(envs):
        o, info = env.reset(seed=100 + i)
        np.testing.assert_array_equal(obs[i], o)
        for key in SWARM_INFO_KEYS:
            assert infos[key][i] == pytest.approx(info[key], rel=1e-12, abs=1e-12)
    rng = np.random.default_rng(0)
    done = [False] * B
    resets = 0
    for _ in range(200):
        actions = rng.uniform(-1.2, 1.2, (B, 12)).astype(np.float32)
        obs, rewards, terms, truncs, infos = venv.step(actions)
        expected = separate_step(envs, done, actions, None)
        for i, (o, r, trunc, info) in enumerate(expected):
            np.testing.assert_array_equal(obs[i], o)
            assert rewards[i] == pytest.approx(r, rel=1e-12, abs=1e-12)
            assert truncs[i] == trunc and not terms[i]
            for key in SWARM_INFO_KEYS + ("penalty",):
                assert infos[key][i] == pytest.approx(info[key], rel=1e-12, abs=1e-12), key
        resets += int(np.sum(truncs))
    assert resets == 6 * B  # 200 steps of 30-slot episodes (+1 reset step each): 6 complete episodes per env


def test_array_vector_env_equals_separate_array_envs():
    venv = SwarmArrayVectorEnv(CFG, num_envs=B)
    envs = [SwarmArrayEnv(CFG) for _ in range(B)]
    obs, _ = venv.reset(seed=[5, 6, 7, 8])
    assert obs.obs.shape == (B, 3, 18) and obs.state.shape == (B, 11)
    for i, env in enumerate(envs):
        o, _ = env.reset(seed=5 + i)
        np.testing.assert_array_equal(obs.obs[i], o.obs)
        np.testing.assert_array_equal(obs.state[i], o.state)
    rng = np.random.default_rng(1)
    done = [False] * B
    for _ in range(100):
        actions = rng.uniform(-1, 1, (B, 3, 4))
        obs, rewards, _, truncs, infos = venv.step(actions)
        for i, env in enumerate(envs):
            if done[i]:
                o, _ = env.reset()
                r, trunc = 0.0, False
                done[i] = False
            else:
                o, rv, term, trunc, info = env.step(actions[i])
                r = info["team_reward"]
                done[i] = term or trunc
                assert rv == pytest.approx(np.full(3, r))  # shared reward: every UAV gets the team reward
            np.testing.assert_array_equal(obs.obs[i], o.obs)
            np.testing.assert_array_equal(obs.state[i], o.state)
            assert rewards[i] == pytest.approx(r, rel=1e-12, abs=1e-12)
            assert truncs[i] == trunc


def test_vector_env_bad_actions_name_the_env():
    venv = SwarmVectorEnv(CFG, num_envs=3)
    venv.reset(seed=0)
    actions = np.zeros((3, 12))
    actions[2, 5] = np.nan
    with pytest.raises(ValueError, match=r"envs \[2\]"):
        venv.step(actions)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((2, 12)))


def test_vector_env_spaces_and_gymnasium_infos():
    venv = SwarmVectorEnv(CFG, num_envs=2)
    obs, infos = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    assert venv.single_action_space.shape == (12,)
    assert infos["_secrecy_rate"].all() and infos["secrecy_rate"].shape == (2,)


def _hand_policy(obs: np.ndarray) -> np.ndarray:
    """A deterministic policy of the observation row alone (velocity mode): a fixed mix of its first features."""
    obs = np.atleast_2d(obs)
    a = CFG.num_uavs * 4
    return np.tanh(obs[:, np.arange(a) % obs.shape[1]] * 3.0 - 0.2)


def test_evaluate_batched_equals_episode_by_episode():
    """B lockstep episodes give evaluate()'s per-episode figures, episode by episode, flat and per-UAV."""
    from swarm_env.evaluation import evaluate, evaluate_batched

    seed_base = 1234
    one = evaluate(FlatSwarmEnv(CFG), lambda o: _hand_policy(o)[0], B, seed_base)
    flat = evaluate_batched(SwarmVectorEnv(CFG, num_envs=B), _hand_policy, seed_base)
    per_uav = evaluate_batched(
        SwarmArrayVectorEnv(CFG, num_envs=B), lambda o: _hand_policy(o.state).reshape(B, CFG.num_uavs, 4), seed_base
    )
    assert len(flat) == len(per_uav) == B
    for a, b, c in zip(one, flat, per_uav):
        for key in ("secrecy_rate", "energy_j", "reward", "collisions", "out_of_area", "penalty", "forming_collisions"):
            assert b[key] == pytest.approx(a[key], rel=1e-12, abs=1e-12), key
            assert c[key] == pytest.approx(a[key], rel=1e-12, abs=1e-12), key
    assert len({round(r["reward"], 9) for r in flat}) == B  # the seeds differ, so the episodes do
