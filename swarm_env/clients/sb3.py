"""Stable-Baselines3 on the multi-agent env, seeded: one call instead of SuperSuit's wrappers by hand.

SuperSuit's ``concat_vec_envs_v1(..., base_class="stable_baselines3")`` makes every UAV of the PettingZoo
parallel env one slot of an SB3 ``VecEnv`` (parameter sharing: one policy acts for every UAV), but its
wrapper has no working ``seed`` (SB3's ``PPO(..., seed=0)`` raises ``AttributeError: 'ConcatVecEnv' object
has no attribute 'seed'``) and its ``reset`` drops the seed.  :func:`sb3_vec_env` builds the same stack
with a wrapper that keeps SB3's seed for the next reset and hands it down (copy ``i`` of the env gets
``seed + i``; later episodes continue each copy's seeded stream), so a seeded SB3 run repeats exactly.
Needs ``pip install stable-baselines3`` (in the ``dev`` extra).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swarm_env.config import SwarmConfig


def sb3_vec_env(
    config: SwarmConfig | None = None, num_vec_envs: int = 1, reward_mode: str = "shared", agent_index: bool = False
) -> Any:
    """An SB3 ``VecEnv`` with ``num_vec_envs * K`` slots: ``num_vec_envs`` copies of
    ``SharedRewardWrapper(parallel_env(config), mode=reward_mode)``, each UAV a slot (observation ``(4K + 6,)``,
    action ``(4,)``, its agent's reward).  Seed it the SB3 way: ``PPO(..., env, seed=s)`` or ``env.seed(s)``
    before ``reset()``, or ``reset(seed=s)``.  The episode end (the only one: the env truncates at
    ``episode_length`` and never terminates) is marked ``TimeLimit.truncated``, so SB3 bootstraps there,
    and its infos are that last slot's (reset infos are left empty, as SB3 ignores them).
    ``agent_index=True`` appends each slot's one-hot UAV index (slot i is UAV ``i % K``), ``(5K + 6,)``:
    the observation carries no identity, and a shared deterministic policy without it flies every UAV to
    the same spot (measured: about 0.1 bps/Hz against 1.1 with it, ``examples/sb3_ppo_multiagent.py``)."""
    import supersuit as ss
    from gymnasium import spaces
    from pettingzoo.utils import BaseParallelWrapper
    from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper

    from swarm_env.parallel_env import parallel_env
    from swarm_env.wrappers import SharedRewardWrapper

    if isinstance(num_vec_envs, bool) or not isinstance(num_vec_envs, int) or num_vec_envs < 1:
        raise ValueError(f"sb3_vec_env: num_vec_envs must be an integer >= 1, got {num_vec_envs!r}")

    class SeededSB3VecEnv(SB3VecEnvWrapper):
        """SuperSuit's SB3 wrapper whose ``seed`` takes effect at the next ``reset``, as SB3's own VecEnvs',
        with time-limit ends marked and, optionally, the UAV index in the observation."""

        def __init__(self, venv: Any, num_uavs: int) -> None:
            super().__init__(venv)
            self._next_seed: int | None = None
            self._index = None
            if agent_index:
                self._index = np.eye(num_uavs, dtype=np.float32)[np.arange(self.num_envs) % num_uavs]
                box = self.observation_space
                self.observation_space = spaces.Box(
                    np.concatenate([box.low, np.zeros(num_uavs, np.float32)]),
                    np.concatenate([box.high, np.ones(num_uavs, np.float32)]),
                    dtype=np.float32,
                )

        def _with_index(self, observations: np.ndarray) -> np.ndarray:
            return observations if self._index is None else np.concatenate([observations, self._index], axis=1)

        def seed(self, seed: int | None = None) -> list[int | None]:
            self._next_seed = seed
            return [None if seed is None else seed + i for i in range(self.num_envs)]

        def reset(self, seed: int | None = None, options: dict | None = None):
            seed = self._next_seed if seed is None else seed
            self._next_seed = None
            observations, self.reset_infos = self.venv.reset(seed=seed, options=options)
            return self._with_index(observations)

        def step_wait(self):
            observations, rewards, dones, infos = super().step_wait()
            for i in np.flatnonzero(dones):
                infos[i]["TimeLimit.truncated"] = True
                if self._index is not None and "terminal_observation" in infos[i]:
                    infos[i]["terminal_observation"] = np.concatenate(
                        [infos[i]["terminal_observation"], self._index[i]]
                    )
            return self._with_index(observations), rewards, dones, infos

    class LastStepInfos(BaseParallelWrapper):
        """Reset infos as empty dicts: SuperSuit's vector env merges the next episode's reset infos over the
        done step's infos, which would hand SB3 the reset slot's figures (``energy_j`` 0) for the last slot."""

        def reset(self, seed: int | None = None, options: dict | None = None):
            observations, infos = self.env.reset(seed=seed, options=options)
            return observations, {agent: {} for agent in infos}

    config = config if config is not None else SwarmConfig()
    env = LastStepInfos(SharedRewardWrapper(parallel_env(config), mode=reward_mode))
    vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), num_vec_envs, num_cpus=0, base_class="gymnasium")
    return SeededSB3VecEnv(vec, config.num_uavs)


__all__ = ["sb3_vec_env"]
