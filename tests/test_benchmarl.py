"""The BenchMARL task (swarm_env.clients.benchmarl): its env passes TorchRL's spec check and a MAPPO
experiment runs.  Skipped where BenchMARL is not installed (the optional ``benchmarl`` extra)."""

import pytest

pytest.importorskip("benchmarl")
import torch  # noqa: E402
from benchmarl.algorithms import MappoConfig  # noqa: E402
from benchmarl.experiment import Experiment, ExperimentConfig  # noqa: E402
from benchmarl.models.mlp import MlpConfig  # noqa: E402
from torchrl.envs import SerialEnv, check_env_specs  # noqa: E402

from swarm_env.clients.benchmarl import SwarmCBTask  # noqa: E402


def test_task_env_passes_torchrl_spec_check():
    task = SwarmCBTask.SWARMCB.get_task({"num_uavs": 3, "episode_length": 5})
    env = task.get_env_fun(num_envs=1, continuous_actions=True, seed=0, device="cpu")()
    check_env_specs(env)
    assert task.group_map(env) == {"uav": ["uav_0", "uav_1", "uav_2"]}
    assert task.max_steps(env) == 5 and task.supports_continuous_actions()
    assert task.action_spec(env)["uav", "action"].shape == (3, 4)
    assert task.state_spec(env)["state"].shape == (3 * 3 + 2,)
    assert ("uav", "info", "secrecy_rate") in task.info_spec(env).keys(True, True)
    assert set(task.observation_spec(env)["uav"].keys()) == {"observation"}
    td = env.rollout(10)  # stops where the episode truncates
    assert td.batch_size == (5,) and td["next", "uav", "reward"].shape == (5, 3, 1)
    # The team reward: the same for every UAV.
    assert torch.equal(td["next", "uav", "reward"], td["next", "uav", "reward"][:, :1].expand(-1, 3, -1))


def test_batched_copies_get_distinct_seeds():
    task = SwarmCBTask.SWARMCB.get_task()
    assert task.config == {"num_uavs": 4}
    obs = SerialEnv(2, task.get_env_fun(2, True, 7, "cpu")).reset()["uav", "observation"]
    assert not torch.equal(obs[0], obs[1])


def test_unknown_config_field_raises():
    with pytest.raises(ValueError, match="unknown field"):
        SwarmCBTask.SWARMCB.get_task({"num_drones": 3}).get_env_fun(1, True, 0, "cpu")


def test_two_iteration_mappo_experiment_runs(tmp_path):
    task = SwarmCBTask.SWARMCB.get_task({"num_uavs": 2, "episode_length": 10})
    config = ExperimentConfig.get_from_yaml()
    config.sampling_device = config.train_device = config.buffer_device = "cpu"
    config.max_n_iters, config.max_n_frames = 2, None
    config.on_policy_collected_frames_per_batch = 40
    config.on_policy_n_envs_per_worker = 2
    config.on_policy_minibatch_size = 20
    config.on_policy_n_minibatch_iters = 1
    config.evaluation, config.render, config.loggers, config.create_json = False, False, [], False
    config.checkpoint_interval, config.checkpoint_at_end = 0, False
    config.save_folder = str(tmp_path)
    model = MlpConfig.get_from_yaml()
    model.num_cells = [16]
    experiment = Experiment(
        task=task,
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=model,
        critic_model_config=model,
        seed=0,
        config=config,
    )
    experiment.run()
    assert experiment.n_iters_performed == 2 and experiment.total_frames == 80
