"""TorchRL consumes the envs unmodified: GymEnv by id with keyword arguments, the info reader, the vector
env in the autoreset modes TorchRL accepts, and the PettingZoo wrapper (the real client, its own checks)."""

import gymnasium
import pytest

pytest.importorskip("torchrl")
from torchrl.envs import GymEnv, GymWrapper, check_env_specs  # noqa: E402
from torchrl.envs.libs.gym import default_info_dict_reader  # noqa: E402

import swarm_env  # noqa: E402,F401 - registers SwarmCB-Flat-v0
from swarm_env import SwarmConfig, parallel_env  # noqa: E402
from swarm_env.vector import SwarmVectorEnv  # noqa: E402


def test_gym_env_by_id_with_swarm_keyword_arguments():
    env = GymEnv("SwarmCB-Flat-v0", num_uavs=4)  # TorchRL passes frameskip and drops it on the TypeError
    check_env_specs(env)
    assert env.rollout(3)["next", "reward"].shape == (3, 1)


def test_info_figures_reach_torchrl_through_its_default_reader():
    env = GymWrapper(gymnasium.make("SwarmCB-Flat-v0", num_uavs=2))
    env = env.set_info_dict_reader(default_info_dict_reader(["secrecy_rate", "energy_j"]))
    td = env.rollout(4)
    assert td["next", "secrecy_rate"].shape == (4,) and (td["next", "energy_j"] > 0).all()


def test_the_projects_info_reader_passes_check_env_specs():
    """TorchRL's documented first step with the info figures read: the default reader declares them float32
    and check_env_specs fails on the dtype; swarm_env.clients.torchrl declares the env's float64."""
    import torch

    from swarm_env.clients.torchrl import info_dict_reader

    env = GymWrapper(gymnasium.make("SwarmCB-Flat-v0", num_uavs=2, episode_length=6))
    env = env.set_info_dict_reader(info_dict_reader(["secrecy_rate", "energy_j", "collisions"]))
    check_env_specs(env)
    td = env.rollout(3)
    assert td["next", "secrecy_rate"].dtype == torch.float64 and (td["next", "energy_j"] > 0).all()
    plain = GymWrapper(gymnasium.make("SwarmCB-Flat-v0", num_uavs=2, episode_length=6))
    plain = plain.set_info_dict_reader(default_info_dict_reader(["secrecy_rate", "energy_j"]))
    with pytest.raises(AssertionError, match="dtype"):  # what the reader is for
        check_env_specs(plain)
    with pytest.raises(ValueError, match="secrecy"):
        info_dict_reader(["secrecy"])


@pytest.mark.parametrize("mode", [gymnasium.vector.AutoresetMode.SAME_STEP, gymnasium.vector.AutoresetMode.DISABLED])
def test_native_vector_env_in_torchrl(mode):
    env = GymWrapper(SwarmVectorEnv(num_envs=3, num_uavs=2, episode_length=4, autoreset_mode=mode))
    check_env_specs(env)
    if mode == gymnasium.vector.AutoresetMode.SAME_STEP:  # through the episode ends (slot 4), reset in place
        td = env.rollout(6, break_when_any_done=False)
        assert tuple(td.batch_size) == (3, 6) and td["next", "truncated"][:, 3].all()
    else:
        assert tuple(env.rollout(6).batch_size) == (3, 4)  # stops where the episodes end


def test_pettingzoo_wrapper_still_works():
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    env = PettingZooWrapper(parallel_env(SwarmConfig(num_uavs=2, episode_length=5)), return_state=True)
    check_env_specs(env)
