"""PettingZoo parallel env: each UAV is an agent owning its position and excitation weight.

Rewards here are each UAV's own terms (its normalised flight energy and its
penalties); wrap with :class:`swarm_env.wrappers.SharedRewardWrapper` for the
paper's team reward with the collective secrecy rate.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from swarm_env.config import SwarmConfig
from swarm_env.episode import RENDER_MODES, SingleEpisode, check_uav_actions
from swarm_env.simulator import action_dim, obs_dim, state_dim
from swarm_env.slot import StepOutcome
from swarm_env.wrappers import REWARD_MODES, SharedRewardWrapper


class UavSwarmParallelEnv(ParallelEnv):
    """K UAVs ``uav_0 .. uav_{K-1}`` forming a virtual antenna array.

    Action per agent ``Box(-1, 1, (A,), float32)``, ``A = 4`` in the paper's modes (11 in
    ``action_mode="formation"``, :func:`swarm_env.slot.formation_targets`):

    - ``action_mode="velocity"`` (default): ``(v_x, v_y, v_z)`` scaled by
      (V_h, V_h, V_v) with the horizontal norm clipped to V_h, then the weight
      ``I = (a_3 + 1) / 2``.  Moves that leave the area are clipped to it and penalised.
    - ``action_mode="position"``: the paper's literal action, a target position
      within the area bounds (affine map of [-1, 1]) and the weight; a move faster
      than the speed limit is flown but penalised (r_P).

    Finite actions outside [-1, 1] are clipped to the Box; a wrong shape, NaN or
    inf, or an agent that is not alive raises ``ValueError``.

    Observation per agent: ``Box(-1, 1, (4K + 6,), float32)``, layout in
    :meth:`SwarmSimulator.observations`.  ``state()``: ``Box(-1, 1, (3K + 2,))``,
    the paper's s = (q, q_E^xy) normalised.  Episodes truncate after
    ``config.episode_length`` slots and never terminate early.
    """

    metadata = {
        "render_modes": list(RENDER_MODES),
        "name": "swarmcb_v0",
        "is_parallelizable": True,
        "render_fps": 5,
    }

    def __init__(self, config: SwarmConfig | None = None, render_mode: str | None = None) -> None:
        if config is None:
            config = SwarmConfig()
        if not isinstance(config, SwarmConfig):
            raise ValueError(f"config must be a SwarmConfig, got {type(config).__name__}")
        self._episode = SingleEpisode(config, render_mode)
        self.config = config
        self.render_mode = render_mode
        self.possible_agents = [f"uav_{i}" for i in range(config.num_uavs)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._obs_space = spaces.Box(-1.0, 1.0, (obs_dim(config),), np.float32)
        self._act_space = spaces.Box(-1.0, 1.0, (action_dim(config),), np.float32)
        self.state_space = spaces.Box(-1.0, 1.0, (state_dim(config),), np.float32)
        # The dicts ParallelEnv declares (libraries such as RLlib's PettingZoo wrappers read them from
        # env.unwrapped): the same objects the methods return.
        self.observation_spaces = {a: self._obs_space for a in self.possible_agents}
        self.action_spaces = {a: self._act_space for a in self.possible_agents}

    @property
    def last_outcome(self) -> StepOutcome | None:
        """Everything the last ``step`` produced (team reward, difference rewards, figures), batch
        of one; ``None`` after ``reset``.  Wrappers read the team reward here instead of recomputing it."""
        return self._episode.last_outcome

    def enable_difference_rewards(self) -> None:
        """Make ``step`` also compute the difference rewards (``last_outcome.difference_rewards``)."""
        self._episode.sim.difference_rewards = True

    # ------------------------------------------------------------------ spaces
    # The same space object for every call (PettingZoo requires it), without an lru_cache
    # that would keep every env instance alive.
    def observation_space(self, agent: str) -> spaces.Box:
        self._check_known(agent)
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Box:
        self._check_known(agent)
        return self._act_space

    def _check_known(self, agent: str) -> None:
        if agent not in self._index:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")

    # -------------------------------------------------------------------- API
    def reset(self, seed: int | None = None, options: dict | None = None):
        self._episode.reset(seed)
        self.agents = list(self.possible_agents)
        obs = self._observations()
        infos = dict(zip(self.agents, self._episode.sim.infos(0, None)))
        if self.render_mode == "human":
            self.render()
        return obs, infos

    def step(self, actions: dict[str, Any]):
        joint = self._validate_actions(actions)
        outcome = self._episode.step(joint)
        truncated = self._episode.truncated
        agents = self.agents
        obs = self._observations()
        own = outcome.rewards[0].tolist()
        rewards = {a: own[self._index[a]] for a in agents}
        terminations = {a: False for a in agents}
        truncations = {a: truncated for a in agents}
        infos = dict(zip(agents, self._episode.sim.infos(0, outcome)))
        if truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _validate_actions(self, actions: dict[str, Any]) -> np.ndarray:
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict agent -> array, got {type(actions).__name__}")
        if not self.agents:
            raise ValueError("no agent is alive: the episode is over (or reset() was not called); call reset()")
        if len(actions) != len(self.agents) or any(agent not in self._index for agent in actions):
            for agent in actions:
                if agent not in self.agents:
                    raise ValueError(
                        f"action given for agent {agent!r}, which is not alive; alive agents: {self.agents}"
                    )
            missing = [a for a in self.agents if a not in actions]
            if missing:
                raise ValueError(f"missing actions for alive agents {missing}")
        dim = action_dim(self.config)
        joint = np.empty((self.config.num_uavs, dim))
        for agent in self.agents:
            try:
                arr = np.asarray(actions[agent], dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"action for agent {agent!r} is not numeric: {actions[agent]!r}") from exc
            if arr.shape != (dim,):
                raise ValueError(f"action for agent {agent!r} must have shape ({dim},), got {arr.shape}")
            joint[self._index[agent]] = arr
        return check_uav_actions(joint, self.possible_agents)

    def _observations(self) -> dict[str, np.ndarray]:
        obs = self._episode.sim.observations()[0]
        return dict(zip(self.possible_agents, obs))

    def state(self) -> np.ndarray:
        """Global state ``(3K + 2,)`` float32 in [-1, 1] for centralised critics."""
        return self._episode.sim.states()[0]

    def joint_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Physical joint state ``(positions (K, 3) m, weights (K,), eve_position (3,) m)`` (copies)."""
        return self._episode.joint_state()

    def next_eve_position(self) -> np.ndarray:
        """``(3,)`` m: the eavesdropper's position in the slot the next ``step`` rewards.

        An oracle for the reference optimiser only; no agent observes it.
        """
        return self._episode.next_eve_position()

    @property
    def slot(self) -> int:
        """Slots elapsed in the current episode."""
        return self._episode.slot

    # ----------------------------------------------------------------- render
    def render(self):
        return self._episode.render()

    def close(self) -> None:
        self._episode.close()


def factory_config(config: SwarmConfig | None, max_cycles: int | None, overrides: dict[str, Any]) -> SwarmConfig:
    """The config an env factory builds: ``config`` (default :class:`SwarmConfig`) with ``max_cycles`` as its
    ``episode_length`` and ``overrides`` applied (unknown or bad fields raise ``ValueError``)."""
    config = config if config is not None else SwarmConfig()
    if max_cycles is not None:
        overrides = {**overrides, "episode_length": max_cycles}
    return SwarmConfig.from_dict({**config.to_dict(), **overrides}) if overrides else config


def parallel_env(
    config: SwarmConfig | None = None,
    render_mode: str | None = None,
    max_cycles: int | None = None,
    reward: str = "own",
    **overrides: Any,
):
    """Make the parallel env.  ``max_cycles`` sets ``episode_length``; other keyword
    arguments override :class:`SwarmConfig` fields (unknown ones raise ``ValueError``).

    reward: ``"own"`` (default: each UAV's own energy and penalty terms, the raw env), ``"shared"`` (the
    paper's team reward eq. (20) for every UAV) or ``"difference"`` (the team reward minus the team's without
    the UAV): the latter two are the raw env inside :class:`swarm_env.wrappers.SharedRewardWrapper`."""
    if reward != "own" and reward not in REWARD_MODES:
        raise ValueError(f"reward must be 'own' or one of {REWARD_MODES}, got {reward!r}")
    raw = UavSwarmParallelEnv(config=factory_config(config, max_cycles, overrides), render_mode=render_mode)
    return raw if reward == "own" else SharedRewardWrapper(raw, mode=reward)


def env(**kwargs: Any):
    """The AEC version (``parallel_to_aec``) of :func:`parallel_env`, with the same options (``reward="shared"``:
    the team reward for every UAV, for AEC-only libraries)."""
    return parallel_to_aec(parallel_env(**kwargs))


raw_env = UavSwarmParallelEnv

__all__ = ["UavSwarmParallelEnv", "parallel_env", "env", "raw_env"]
