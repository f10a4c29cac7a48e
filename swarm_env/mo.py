"""Multi-objective single-agent envs in MO-Gymnasium's form: ``gymnasium.make("SwarmCB-MO-Flat-v0")`` and
``gymnasium.make_vec("SwarmCB-MO-Flat-v0", num_envs=B)``.

The same episodes as ``SwarmCB-Flat-v0`` (:class:`swarm_env.flat.FlatSwarmEnv`, :class:`swarm_env.vector.SwarmVectorEnv`),
paying the vector of :mod:`swarm_env.objectives` in place of eq. (20)'s scalar: ``reward_space`` a ``Box`` of shape
``(3,)``, ``reward_dim = 3``, and ``step`` returns a float32 ``(3,)`` vector (``(B, 3)`` batched), in
:data:`swarm_env.objectives.OBJECTIVES` order (secrecy rate, minus the normalised energy, minus the penalty).
MO-Gymnasium's ``LinearReward`` with :func:`swarm_env.objectives.linear_weights` gives the scalar env's reward back.
Nothing here imports mo-gymnasium: these are plain Gymnasium envs with the attributes its wrappers read.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from swarm_env.flat import FlatSwarmEnv
from swarm_env.objectives import OBJECTIVES, REWARD_DIM, reward_space, team_objectives
from swarm_env.slot import StepOutcome
from swarm_env.vector import SwarmVectorEnv


class MOFlatSwarmEnv(FlatSwarmEnv):
    """:class:`FlatSwarmEnv` with the vector reward (module docstring).  ``info["team_reward"]`` is eq. (20)'s
    scalar of the same slot."""

    objectives = OBJECTIVES

    def __init__(self, config=None, render_mode: str | None = None, **overrides: Any) -> None:
        super().__init__(config, render_mode, **overrides)
        self.reward_space = reward_space()
        self.reward_dim = REWARD_DIM

    def step(self, action):
        obs, team, terminated, truncated, info = super().step(action)
        vector = team_objectives(self._episode.last_outcome, self.config)[0].astype(np.float32)
        return obs, vector, terminated, truncated, {**info, "team_reward": team}


class MOSwarmVectorEnv(SwarmVectorEnv):
    """:class:`SwarmVectorEnv` with the vector reward: ``rewards (B, 3)`` float32, also in ``infos["objectives"]``;
    ``infos["team_reward"] (B,)`` is eq. (20)'s scalar.  Autoreset modes as the scalar env's (a resetting env's
    reward is the zero vector)."""

    objectives = OBJECTIVES
    reward_key = "objectives"

    def __init__(
        self,
        config=None,
        num_envs: int = 1,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **overrides: Any,
    ) -> None:
        super().__init__(config, num_envs, autoreset_mode, **overrides)
        self.reward_space = reward_space()
        self.reward_dim = REWARD_DIM

    def _infos(self, outcome: StepOutcome | None) -> dict[str, np.ndarray]:
        infos = super()._infos(outcome)
        infos["objectives"] = (
            np.zeros((self.num_envs, REWARD_DIM), np.float32)
            if outcome is None
            else team_objectives(outcome, self.config).astype(np.float32)
        )
        return infos


__all__ = ["MOFlatSwarmEnv", "MOSwarmVectorEnv"]
