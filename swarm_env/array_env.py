"""The swarm seen as stacked per-UAV arrays, for multi-agent trainers.

``SwarmArrayEnv`` is one episode of the batched core (B = 1) with the agents of
the parallel env stacked into arrays: observations ``(K, 4K + 6)``, actions
``(K, 4)``, rewards ``(K,)``, plus the global state ``(3K + 2,)``.  It pays
what :class:`SharedRewardWrapper` pays, without the per-agent dicts.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from swarm_env.config import SwarmConfig
from swarm_env.episode import SingleEpisode, check_uav_actions
from swarm_env.simulator import action_dim, obs_dim, state_dim
from swarm_env.wrappers import REWARD_MODES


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
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"SwarmArrayEnv reward_mode must be one of {REWARD_MODES}, got {reward_mode!r}")
        self.config = config
        self.reward_mode = reward_mode
        self._episode = SingleEpisode(config, difference_rewards=reward_mode == "difference")
        k = config.num_uavs
        self.agents = [f"uav_{i}" for i in range(k)]
        self.num_agents, self.obs_dim, self.state_dim, self.act_dim = (
            k,
            obs_dim(self.config),
            state_dim(self.config),
            action_dim(self.config),
        )

    def _observe(self) -> MultiAgentObs:
        sim = self._episode.sim
        return MultiAgentObs(sim.states()[0], sim.observations()[0])

    def reset(self, seed: int | None = None) -> tuple[MultiAgentObs, dict[str, float]]:
        self._episode.reset(seed)
        return self._observe(), self._episode.swarm_info(None)

    def step(self, actions: np.ndarray):
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.num_agents, self.act_dim):
            raise ValueError(f"actions must have shape ({self.num_agents}, {self.act_dim}), got {actions.shape}")
        outcome = self._episode.step(check_uav_actions(actions, self.agents))
        info = self._episode.swarm_info(outcome)
        team = np.float64(outcome.team_reward[0])
        info["team_reward"] = team
        if self.reward_mode == "shared":
            rewards = np.full(self.num_agents, team)
        else:
            rewards = outcome.difference_rewards[0].copy()
        return self._observe(), rewards, False, self._episode.truncated, info

    def joint_state(self):
        """``(positions (K, 3) m, weights (K,), eve_position (3,) m)`` of the current slot (for reference
        controllers; no agent observes it)."""
        return self._episode.joint_state()

    def close(self) -> None:
        self._episode.close()


__all__ = ["MultiAgentObs", "SwarmArrayEnv"]
