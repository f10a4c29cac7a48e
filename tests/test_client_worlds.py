"""The clients' own checks in the richest world the simulator models: the formation action mode, three
eavesdroppers and spherical waves (what a new user tries after the default scenario)."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test

from swarm_env import FlatSwarmEnv, SharedRewardWrapper, SwarmConfig, parallel_env, swarmcb_v0

WORLD = dict(num_uavs=3, episode_length=20, action_mode="formation", num_eavesdroppers=3, propagation="spherical")


def test_pettingzoo_parallel_aec_seed_and_render_tests():
    parallel_api_test(SharedRewardWrapper(parallel_env(**WORLD)), num_cycles=40)
    api_test(swarmcb_v0.env(reward="shared", **WORLD), num_cycles=40)
    parallel_seed_test(lambda: parallel_env(**WORLD), num_cycles=40)
    render_test(lambda render_mode=None: swarmcb_v0.env(render_mode=render_mode, **WORLD))


def test_gymnasium_check_env():
    check_env(FlatSwarmEnv(SwarmConfig(**WORLD)), skip_render_check=True)
    check_env(gymnasium.make("SwarmCB-Flat-v0", **WORLD).unwrapped, skip_render_check=True)


def test_torchrl_pettingzoo_wrapper_passes_check_env_specs():
    pytest.importorskip("torchrl")
    from torchrl.envs import check_env_specs
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    check_env_specs(PettingZooWrapper(SharedRewardWrapper(parallel_env(**WORLD)), return_state=True))


def test_sb3_td3_trains_in_the_formation_mode():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import TD3

    env = gymnasium.make("SwarmCB-Flat-v0", **WORLD)
    model = TD3("MlpPolicy", env, learning_starts=20, train_freq=10, seed=0, device="cpu")
    model.learn(total_timesteps=60)
    action, _ = model.predict(env.reset(seed=1)[0], deterministic=True)
    assert action.shape == (11 * 3,) and np.all(np.abs(action) <= 1.0)
