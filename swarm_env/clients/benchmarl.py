"""SwarmCB as a BenchMARL task: train the UAV swarm with any BenchMARL algorithm (MAPPO, IPPO, MADDPG, ...).

Needs the optional ``benchmarl`` extra (``pip install -e .[benchmarl]``); ``swarm_env`` itself never imports
this module, so the rest of the package works without BenchMARL.  Usage::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from swarm_env.clients.benchmarl import SwarmCBTask

    task = SwarmCBTask.SWARMCB.get_task()                       # SwarmConfig(num_uavs=4), the team reward
    task = SwarmCBTask.SWARMCB.get_task({"num_uavs": 8, "episode_length": 50, "reward_mode": "difference"})
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
               critic_model_config=MlpConfig.get_from_yaml(), seed=0, config=ExperimentConfig.get_from_yaml()).run()

The task's ``config`` holds :class:`~swarm_env.SwarmConfig` fields (unknown ones raise ``ValueError``) plus
``reward_mode``: ``"shared"`` (default, the paper's team reward eq. (20) for every UAV, via
:class:`~swarm_env.SharedRewardWrapper`), ``"difference"`` (team minus the team without UAV k) or ``"own"``
(the base env's per-UAV energy and penalty terms, no secrecy term).  The env is TorchRL's
``PettingZooWrapper`` of :func:`swarm_env.parallel_env` with the global state (``"state"``, for centralised
critics), one group ``"uav"`` of K agents with continuous ``Box(-1, 1, (4,))`` actions, and the env's
per-UAV info dict (``("uav", "info", "secrecy_rate")`` etc.) as BenchMARL's info.  Non-vectorised
envs are batched by BenchMARL in a ``SerialEnv``; the n-th env built by one ``get_env_fun`` closure gets
the seed ``seed + n``, so the batched copies do not replay the same episodes.
"""

from __future__ import annotations

import copy
import itertools
from typing import Callable, Dict, List, Optional

try:
    from benchmarl.environments.common import Task, TaskClass
    from torchrl.data import Composite
    from torchrl.envs import EnvBase
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
except ImportError as exc:  # pragma: no cover - only without the extra
    raise ImportError("swarm_env.clients.benchmarl needs BenchMARL: pip install -e '.[benchmarl]'") from exc

from swarm_env.config import SwarmConfig
from swarm_env.parallel_env import parallel_env
from swarm_env.wrappers import REWARD_MODES, SharedRewardWrapper

DEFAULT_CONFIG = {"num_uavs": 4}


def _split(config: Dict) -> tuple[SwarmConfig, str]:
    config = dict(config)
    reward_mode = config.pop("reward_mode", "shared")
    if reward_mode not in REWARD_MODES + ("own",):
        raise ValueError(f"reward_mode must be one of {REWARD_MODES + ('own',)}, got {reward_mode!r}")
    return SwarmConfig.from_dict(config), reward_mode


class SwarmCBClass(TaskClass):
    """BenchMARL's description of the SwarmCB env (see the module docstring)."""

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: Optional[int], device
    ) -> Callable[[], EnvBase]:
        swarm_config, reward_mode = _split(copy.deepcopy(self.config))
        counter = itertools.count()

        def make() -> EnvBase:
            env = parallel_env(swarm_config)
            if reward_mode != "own":
                env = SharedRewardWrapper(env, mode=reward_mode)
            n = next(counter)
            return PettingZooWrapper(env, return_state=True, seed=None if seed is None else seed + n, device=device)

        return make

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return _split(self.config)[0].episode_length

    def group_map(self, env: EnvBase) -> Dict[str, List[str]]:
        return env.group_map

    def _group_entries(self, env: EnvBase, keep: str) -> Composite:
        spec = env.observation_spec.clone()
        for group in self.group_map(env):
            for key in list(spec[group].keys()):
                if key != keep:
                    del spec[group][key]
        if "state" in spec.keys():
            del spec["state"]
        return spec

    def observation_spec(self, env: EnvBase) -> Composite:
        return self._group_entries(env, "observation")

    def info_spec(self, env: EnvBase) -> Optional[Composite]:
        return self._group_entries(env, "info")

    def state_spec(self, env: EnvBase) -> Optional[Composite]:
        return Composite({"state": env.observation_spec["state"].clone()})

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec

    def action_mask_spec(self, env: EnvBase) -> Optional[Composite]:
        return None

    @staticmethod
    def env_name() -> str:
        return "swarmcb"


class SwarmCBTask(Task):
    """The SwarmCB tasks; ``get_task()`` without a config gives :data:`DEFAULT_CONFIG` (no yaml file)."""

    SWARMCB = None

    @staticmethod
    def associated_class():
        return SwarmCBClass

    def get_task(self, config: Optional[Dict] = None) -> SwarmCBClass:
        return SwarmCBClass(name=self.name, config=dict(DEFAULT_CONFIG if config is None else config))


__all__ = ["DEFAULT_CONFIG", "SwarmCBClass", "SwarmCBTask"]
