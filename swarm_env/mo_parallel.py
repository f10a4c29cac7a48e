"""The multi-agent env with vector rewards, in MOMAland's form (``pip install swarmcb[mo]``).

:class:`MOSwarmParallelEnv` is a ``momaland.utils.env.MOParallelEnv``: the UAVs of
:class:`swarm_env.parallel_env.UavSwarmParallelEnv` (the same spaces, observations, state and episodes), each
paid a float32 ``(3,)`` vector in :data:`swarm_env.objectives.OBJECTIVES` order, with ``reward_spaces`` and
``reward_space(agent)``:

- ``reward="shared"`` (default): every UAV gets the swarm's vector (the team reward's objectives; scalarised by
  :func:`swarm_env.objectives.linear_weights` it is eq. (20), what ``reward="shared"`` pays in the scalar env);
- ``reward="difference"``: UAV k gets ``(R_SE - R_SE^{-k}, -E_k / E_scale, -r_P,k)``, whose scalarisation is the
  scalar env's difference reward.

Use it through :mod:`swarm_env.mo_swarmcb_v0` (``parallel_env()``, and ``env()``: MOMAland's AEC conversion).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from swarm_env import objectives
from swarm_env.config import SwarmConfig
from swarm_env.objectives import OBJECTIVES, difference_objectives, team_objectives
from swarm_env.parallel_env import UavSwarmParallelEnv
from swarm_env.wrappers import REWARD_MODES

try:
    from momaland.utils.env import MOParallelEnv
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("swarm_env.mo_parallel needs MOMAland: pip install 'swarmcb[mo]' (momaland==0.2.0)") from exc


class MOSwarmParallelEnv(MOParallelEnv):
    """K UAV agents with vector rewards (module docstring); everything else is the wrapped
    :class:`UavSwarmParallelEnv`'s (``env.unwrapped`` is this env; ``swarm`` is the scalar one)."""

    def __init__(
        self, config: SwarmConfig | None = None, render_mode: str | None = None, reward: str = "shared"
    ) -> None:
        if reward not in REWARD_MODES:
            raise ValueError(f"MOSwarmParallelEnv: reward must be one of {REWARD_MODES}, got {reward!r}")
        self.swarm = UavSwarmParallelEnv(config, render_mode)
        if reward == "difference":
            self.swarm.enable_difference_rewards()
        self.reward_mode = reward
        self.config = self.swarm.config
        self.render_mode = render_mode
        self.metadata = {**self.swarm.metadata, "name": "mo_swarmcb_v0"}
        self.objectives = OBJECTIVES
        self.possible_agents = list(self.swarm.possible_agents)
        self.observation_spaces = self.swarm.observation_spaces
        self.action_spaces = self.swarm.action_spaces
        self.state_space = self.swarm.state_space
        space = objectives.reward_space(reward)  # the method reward_space(agent) below hands it out
        self.reward_spaces = {a: space for a in self.possible_agents}
        self._index = {a: i for i, a in enumerate(self.possible_agents)}

    @property
    def agents(self) -> list[str]:
        return self.swarm.agents

    def observation_space(self, agent: str) -> spaces.Box:
        return self.swarm.observation_space(agent)

    def action_space(self, agent: str) -> spaces.Box:
        return self.swarm.action_space(agent)

    def reward_space(self, agent: str) -> spaces.Box:
        """``Box((3,), float32)``: the vector of :data:`OBJECTIVES` (module docstring)."""
        self.swarm._check_known(agent)
        return self.reward_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        return self.swarm.reset(seed=seed, options=options)

    def step(self, actions: dict[str, Any]):
        obs, own, terms, truncs, infos = self.swarm.step(actions)
        outcome = self.swarm.last_outcome
        if self.reward_mode == "shared":
            team = team_objectives(outcome, self.config)[0].astype(np.float32)
            rewards = {a: team.copy() for a in own}
        else:
            per_uav = difference_objectives(outcome, self.config)[0].astype(np.float32)
            rewards = {a: per_uav[self._index[a]] for a in own}
        return obs, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        return self.swarm.state()

    def render(self):
        return self.swarm.render()

    def close(self) -> None:
        self.swarm.close()


__all__ = ["MOSwarmParallelEnv"]
