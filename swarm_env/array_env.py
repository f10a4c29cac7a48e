"""The per-UAV parallel env seen as arrays, for multi-agent trainers.

``SwarmArrayEnv`` groups the agents of :class:`SharedRewardWrapper` into
stacked arrays: observations ``(K, 4K + 6)``, actions ``(K, 4)``, rewards
``(K,)``, plus the global state ``(3K + 2,)``.  It changes neither the physics
nor the rewards; it only changes how the agents are grouped.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from swarm_env.config import SwarmConfig
from swarm_env.parallel_env import parallel_env
from swarm_env.wrappers import SharedRewardWrapper, swarm_info


class MultiAgentObs(NamedTuple):
    """What a multi-agent learner sees: ``state (3K + 2,)`` for centralised critics,
    ``obs (K, 4K + 6)`` for the decentralised actors (row k is UAV k's own observation)."""

    state: np.ndarray
    obs: np.ndarray


class SwarmArrayEnv:
    """Array view of ``SharedRewardWrapper(parallel_env(config), mode=reward_mode)``.

    ``reset(seed)`` -> ``(MultiAgentObs, info)``;
    ``step(actions (K, 4))`` -> ``(MultiAgentObs, rewards (K,), terminated, truncated, info)``
    where ``info`` holds the swarm figures (as :class:`FlatSwarmEnv`'s) and
    ``team_reward``, the paper's eq. (20) reward whatever ``reward_mode`` is.
    """

    def __init__(self, config: SwarmConfig, reward_mode: str = "shared") -> None:
        self._env = SharedRewardWrapper(parallel_env(config=config), mode=reward_mode)
        self.config = config
        self.agents = list(self._env.possible_agents)
        self.num_agents = len(self.agents)
        self.obs_dim = self._env.observation_space(self.agents[0]).shape[0]
        self.act_dim = self._env.action_space(self.agents[0]).shape[0]
        self.state_dim = self._env.state_space.shape[0]

    def _observe(self, obs: dict[str, np.ndarray]) -> MultiAgentObs:
        return MultiAgentObs(self._env.state(), np.stack([obs[a] for a in self.agents]))

    def reset(self, seed: int | None = None) -> tuple[MultiAgentObs, dict[str, float]]:
        obs, infos = self._env.reset(seed=seed)
        return self._observe(obs), swarm_info(infos)

    def step(self, actions: np.ndarray):
        actions = np.asarray(actions)
        if actions.shape != (self.num_agents, self.act_dim):
            raise ValueError(f"actions must have shape ({self.num_agents}, {self.act_dim}), got {actions.shape}")
        obs, rewards, terms, truncs, infos = self._env.step(dict(zip(self.agents, actions)))
        info = swarm_info(infos)
        cfg = self.config
        info["team_reward"] = (
            cfg.secrecy_weight * info["secrecy_rate"]
            - cfg.energy_weight * info["energy_j"] / cfg.energy_scale
            - info["penalty"]
        )
        reward_vec = np.array([rewards[a] for a in self.agents], dtype=np.float64)
        return (self._observe(obs), reward_vec, any(terms.values()), any(truncs.values()), info)

    def close(self) -> None:
        self._env.close()


__all__ = ["MultiAgentObs", "SwarmArrayEnv"]
