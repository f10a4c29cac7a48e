"""Stable-Baselines3 on the multi-agent env through swarm_env.clients.sb3: the real client, seeded runs repeat."""

import numpy as np
import pytest
import torch

from swarm_env import SwarmConfig
from swarm_env.simulator import obs_dim

sb3 = pytest.importorskip("stable_baselines3")
from swarm_env.clients.sb3 import sb3_vec_env  # noqa: E402

CFG = SwarmConfig(num_uavs=2, episode_length=10)


def trained_parameters(seed: int) -> torch.Tensor:
    model = sb3.PPO(
        "MlpPolicy",
        sb3_vec_env(CFG, num_vec_envs=2),
        n_steps=16,
        batch_size=32,
        n_epochs=2,
        seed=seed,
        verbose=0,
        device="cpu",
    )
    model.learn(96)
    return torch.cat([p.detach().flatten() for p in model.policy.parameters()])


def test_seeded_ppo_repeats_exactly_and_another_seed_differs():
    first, again, other = trained_parameters(0), trained_parameters(0), trained_parameters(1)
    assert torch.equal(first, again)
    assert not torch.equal(first, other)


def test_every_uav_is_a_slot_and_the_seed_reaches_the_envs():
    env = sb3_vec_env(CFG, num_vec_envs=3)
    assert env.num_envs == 3 * 2 and env.observation_space.shape == (obs_dim(2),)
    env.seed(7)
    first = env.reset()
    env.seed(7)
    np.testing.assert_array_equal(env.reset(), first)
    env.seed(8)
    assert not np.array_equal(env.reset(), first)
    obs, rewards, dones, infos = env.step(np.zeros((6, 4), dtype=np.float32))
    assert rewards.shape == (6,) and np.all(rewards[:2] == rewards[0])  # both UAVs of copy 0: the team reward
    assert "secrecy_rate" in infos[0]
    with pytest.raises(ValueError, match="num_vec_envs"):
        sb3_vec_env(CFG, num_vec_envs=0)


def test_sb3_on_the_flat_env_passes_its_checker_and_repeats():
    import gymnasium
    from stable_baselines3.common.env_checker import check_env

    check_env(gymnasium.make("SwarmCB-Flat-v0", num_uavs=2, episode_length=10).unwrapped)

    def run(seed):
        model = sb3.PPO(
            "MlpPolicy",
            gymnasium.make("SwarmCB-Flat-v0", num_uavs=2, episode_length=10),
            n_steps=32,
            batch_size=32,
            n_epochs=2,
            seed=seed,
            verbose=0,
            device="cpu",
        )
        model.learn(64)
        return torch.cat([p.detach().flatten() for p in model.policy.parameters()])

    assert torch.equal(run(3), run(3))


def test_episode_ends_are_time_limits_and_the_agent_index_is_appended():
    env = sb3_vec_env(CFG, num_vec_envs=2, agent_index=True)
    assert env.observation_space.shape == (obs_dim(2) + 2,)
    env.seed(3)
    obs = env.reset()
    np.testing.assert_array_equal(obs[:, -2:], np.eye(2, dtype=np.float32)[[0, 1, 0, 1]])
    for slot in range(CFG.episode_length):
        obs, _, dones, infos = env.step(np.zeros((4, 4), dtype=np.float32))
        assert dones.all() == (slot == CFG.episode_length - 1)
    assert all(info["TimeLimit.truncated"] for info in infos)
    assert all(info["terminal_observation"].shape == (obs_dim(2) + 2,) for info in infos)
    np.testing.assert_array_equal(obs[:, -2:], np.eye(2, dtype=np.float32)[[0, 1, 0, 1]])


def test_the_done_step_reports_the_last_slot_not_the_next_reset():
    """SB3's infos on the done step are the last slot's figures, equal to the parallel env's own."""
    from swarm_env import SharedRewardWrapper, parallel_env

    env = sb3_vec_env(CFG, num_vec_envs=1)
    env.seed(5)
    env.reset()
    reference = SharedRewardWrapper(parallel_env(CFG))
    reference.reset(seed=5)
    for _slot in range(CFG.episode_length):
        _, _, dones, infos = env.step(np.zeros((2, 4), dtype=np.float32))
        _, _, _, _, expected = reference.step({a: np.zeros(4, dtype=np.float32) for a in reference.agents})
    assert dones.all() and infos[0]["energy_j"] > 0
    assert infos[0]["secrecy_rate"] == expected["uav_0"]["secrecy_rate"]
    assert infos[1]["uav_energy_j"] == expected["uav_1"]["uav_energy_j"]


def test_the_old_import_path_still_works_with_a_deprecation_warning():
    import importlib
    import sys

    sys.modules.pop("swarm_env.sb3", None)
    with pytest.warns(DeprecationWarning, match="swarm_env.clients.sb3"):
        old = importlib.import_module("swarm_env.sb3")
    assert old.sb3_vec_env is sb3_vec_env
