"""The paper's single-agent setting: the whole UAV virtual antenna array as one agent."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from swarm_env.config import SwarmConfig
from swarm_env.parallel_env import parallel_env
from swarm_env.simulator import ACTION_DIM
from swarm_env.wrappers import SharedRewardWrapper, swarm_info


class FlatSwarmEnv(gymnasium.Env):
    """A ``gymnasium.Env`` over the parallel env and its team reward.

    Observation: the state s = (q, q_E^xy), ``Box(-1, 1, (3K + 2,), float32)``.
    Action: all UAVs' actions concatenated in agent order,
    ``Box(-1, 1, (4K,), float32)`` (UAV k's action is ``a[4k:4k + 4]``).
    Reward: the team reward of :class:`SharedRewardWrapper` (eq. (20)).
    Info: the swarm-level figures (``secrecy_rate``, ``rate_bs``, ``rate_eve``,
    ``gain_bs``, ``gain_eve``, ``energy_j``, ``collisions``, ``out_of_area``)
    and ``penalty`` (the swarm's r_P), plain floats.
    Keyword arguments other than ``config`` and ``render_mode`` override
    :class:`SwarmConfig` fields, so ``gymnasium.make("SwarmCB-Flat-v0", num_uavs=4)`` works.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 5}

    def __init__(self, config: SwarmConfig | None = None, render_mode: str | None = None, **overrides: Any):
        super().__init__()
        self._env = SharedRewardWrapper(parallel_env(config=config, render_mode=render_mode, **overrides))
        self.config: SwarmConfig = self._env.unwrapped.config
        self.render_mode = render_mode
        self._agents = list(self._env.possible_agents)
        k = self.config.num_uavs
        self.observation_space = self._env.state_space
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM * k,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        _, infos = self._env.reset(seed=seed, options=options)
        return self._env.state(), swarm_info(infos)

    def step(self, action):
        arr = np.asarray(action, dtype=np.float64)
        if arr.shape != self.action_space.shape:
            raise ValueError(f"FlatSwarmEnv action must have shape {self.action_space.shape}, got {arr.shape}")
        per_uav = arr.reshape(self.config.num_uavs, ACTION_DIM)
        _, rewards, terms, truncs, infos = self._env.step(dict(zip(self._agents, per_uav)))
        reward = rewards[self._agents[0]]
        return (
            self._env.state(),
            reward,
            any(terms.values()),
            any(truncs.values()),
            swarm_info(infos),
        )

    def joint_state(self):
        """``(positions (K, 3) m, weights (K,), eve_position (3,) m)`` of the current slot."""
        return self._env.unwrapped.joint_state()

    def next_eve_position(self):
        """``(3,)`` m: the eavesdropper's position in the slot the next ``step`` rewards (an oracle
        for the reference optimiser only)."""
        return self._env.unwrapped.next_eve_position()

    def render(self):
        return self._env.render()

    def close(self) -> None:
        self._env.close()
