"""Natively vectorised envs: B episodes stepped as one batch through the batched physics.

- :class:`SwarmVectorEnv`, a ``gymnasium.vector.VectorEnv`` of B :class:`FlatSwarmEnv` s.
- :class:`SwarmArrayVectorEnv`, B :class:`SwarmArrayEnv` s (per-UAV observations
  ``(B, K, 4K + 6)``, actions ``(B, K, 4)``, team rewards ``(B,)``, state ``(B, 3K + 2)``).

Both give exactly the observations, rewards and infos of B separate envs reset
with seeds ``seed + i`` (the noise is counter-based, see
:mod:`swarm_env.counter_rng`).  Autoreset follows Gymnasium's default
``NEXT_STEP`` mode: the step after an episode ends resets that env, ignores its
action and returns its first observation with reward 0.  :class:`SwarmVectorEnv` also takes
``autoreset_mode=SAME_STEP`` (an ending env is reset in the same step; its last observation and
infos go to ``infos["final_obs"]`` and ``infos["final_info"]``) and ``DISABLED`` (the caller
resets ended envs with ``reset(options={"reset_mask": mask})``), as Gymnasium 1.x's vector envs
define them.  Stepping has no Python loop over envs; resets loop over the envs being reset
(once per episode).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from swarm_env.array_env import MultiAgentObs
from swarm_env.config import SwarmConfig
from swarm_env.simulator import SWARM_INFO_KEYS, SwarmSimulator, action_dim, obs_dim, state_dim
from swarm_env.slot import StepOutcome

INFO_KEYS = SWARM_INFO_KEYS + ("penalty", "team_reward")
"""The infos' keys for one eavesdropper; with E > 1 also ``rate_eve_e`` / ``gain_eve_e`` (:func:`swarm_env.simulator.swarm_info_keys`)."""


class _BatchedSwarm:
    """Shared core: validation, infos and autoreset over a :class:`SwarmSimulator` (which computes
    the team reward)."""

    #: The infos entry paid as the reward: the team reward ``(B,)``; the multi-objective env pays its vector.
    reward_key = "team_reward"

    def __init__(self, config: SwarmConfig, num_envs: int) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.config = config
        self.num_envs = num_envs
        self.sim = SwarmSimulator(config, num_envs)
        self._needs_reset = np.ones(num_envs, dtype=bool)
        self.closed = False

    def _seeds(self, seed: int | Sequence[int] | None) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (int, np.integer)):
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"need {self.num_envs} seeds, got {len(seeds)}")
        return seeds

    def _reset_envs(self, indices: np.ndarray, seeds: Sequence[int | None]) -> None:
        for i, s in zip(indices, seeds):
            self.sim.reset(int(i), s)
        self._needs_reset[indices] = False

    def _validated(self, joint: np.ndarray) -> np.ndarray:
        k = self.config.num_uavs
        a = action_dim(self.config)
        if joint.shape != (self.num_envs, k, a):
            raise ValueError(
                f"actions must have shape ({self.num_envs}, {k * a}) or ({self.num_envs}, {k}, {a}), got {joint.shape}"
            )
        bad = ~np.all(np.isfinite(joint), axis=(1, 2))
        if np.any(bad):
            raise ValueError(f"actions of envs {np.flatnonzero(bad).tolist()} contain NaN or inf")
        return np.clip(joint, -1.0, 1.0)

    def _infos(self, outcome: StepOutcome | None) -> dict[str, np.ndarray]:
        infos = self.sim.swarm_figures(outcome)
        infos["team_reward"] = np.zeros(self.num_envs) if outcome is None else outcome.team_reward.copy()
        return infos

    def close(self, **kwargs: Any) -> None:
        """Nothing to release (no renderer, no subprocess); ``closed`` becomes True, as gymnasium's vector envs'."""
        self.closed = True

    def _reset(self, seed, mask: np.ndarray | None = None) -> dict[str, np.ndarray]:
        seeds = self._seeds(seed)
        idx = np.arange(self.num_envs) if mask is None else np.flatnonzero(mask)
        self._reset_envs(idx, [seeds[i] for i in idx])
        return self._infos(None)

    def _step(self, joint: np.ndarray):
        joint = self._validated(np.asarray(joint, dtype=np.float64))
        resetting = self._needs_reset.copy()
        outcome = self.sim.step(joint)
        infos = self._infos(outcome)
        rewards = infos[self.reward_key].copy()
        truncated = self.sim.slot >= self.config.episode_length
        if np.any(resetting):
            idx = np.flatnonzero(resetting)
            self._reset_envs(idx, [None] * len(idx))
            fresh = self._infos(None)
            for key in infos:
                infos[key][idx] = fresh[key][idx]
            rewards[idx] = 0.0
            truncated[idx] = False
        self._needs_reset = truncated.copy()
        return rewards, np.zeros(self.num_envs, dtype=bool), truncated, infos


class SwarmVectorEnv(_BatchedSwarm, VectorEnv):
    """``gymnasium.vector.VectorEnv`` of B flat envs (:class:`FlatSwarmEnv`), batched.

    observations ``(B, 3K + 2)``, actions ``(B, 4K)``, rewards ``(B,)`` (the team
    reward), infos: a dict of ``(B,)`` arrays with Gymnasium's ``_key`` masks.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        config: SwarmConfig | None = None,
        num_envs: int = 1,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **overrides: Any,
    ) -> None:
        config = config if config is not None else SwarmConfig()
        config = config.with_overrides(overrides, "SwarmVectorEnv.__init__")
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"SwarmVectorEnv: autoreset_mode must be one of "
                f"{[m.value for m in AutoresetMode]}, got {autoreset_mode!r}"
            ) from None
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        _BatchedSwarm.__init__(self, config, num_envs)
        k = config.num_uavs
        self.single_observation_space = spaces.Box(-1.0, 1.0, (state_dim(self.config),), np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (action_dim(config) * k,), np.float32)
        self.observation_space = spaces.Box(-1.0, 1.0, (num_envs, state_dim(self.config)), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (num_envs, action_dim(config) * k), np.float32)

    def _masked(self, infos: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        mask = np.ones(self.num_envs, dtype=bool)
        return {**infos, **{f"_{key}": mask for key in infos}}

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict | None = None):
        """Reset every env, or with ``options={"reset_mask": mask}`` (a ``(B,)`` bool array with a True) only
        the masked ones (their seeds from ``seed`` as usual; the others keep their state and get no infos)."""
        mask = None
        if options is not None and "reset_mask" in options:
            mask = options["reset_mask"]
            if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
                raise ValueError(
                    f"options['reset_mask'] must be a numpy bool array of shape ({self.num_envs},), got {mask!r}"
                )
            if not mask.any():
                raise ValueError(f"options['reset_mask'] must hold at least one True, got {mask!r}")
        infos = self._reset(seed, mask)
        masked = self._masked(infos)
        if mask is not None:
            masked.update({f"_{key}": mask.copy() for key in infos})
        return self.sim.states(), masked

    def step(self, actions):
        arr = np.asarray(actions, dtype=np.float64)
        a = action_dim(self.config)
        if arr.ndim == 2 and arr.shape[1] == a * self.config.num_uavs:
            arr = arr.reshape(self.num_envs, self.config.num_uavs, a)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            rewards, terms, truncs, infos = self._step(arr)
            return self.sim.states(), rewards, terms, truncs, self._masked(infos)
        if self.autoreset_mode == AutoresetMode.DISABLED and np.any(self._needs_reset):
            ended = np.flatnonzero(self._needs_reset).tolist()
            raise ValueError(
                f"SwarmVectorEnv (autoreset_mode=DISABLED): envs {ended} have ended; reset them with "
                f"reset(options={{'reset_mask': mask}}) before stepping"
            )
        joint = self._validated(arr)
        outcome = self.sim.step(joint)
        infos = self._infos(outcome)
        rewards = infos[self.reward_key].copy()
        truncated = self.sim.slot >= self.config.episode_length
        terminated = np.zeros(self.num_envs, dtype=bool)
        if self.autoreset_mode == AutoresetMode.DISABLED:
            self._needs_reset = truncated.copy()
            return self.sim.states(), rewards, terminated, truncated, self._masked(infos)
        # SAME_STEP: the ended envs' last observation and infos go to final_obs / final_info, then they reset.
        masked = self._masked(infos)
        if np.any(truncated):
            idx = np.flatnonzero(truncated)
            final_obs = np.full(self.num_envs, None, dtype=object)
            states = self.sim.states()
            for i in idx:
                final_obs[i] = states[i]
            masked["final_obs"], masked["_final_obs"] = final_obs, truncated.copy()
            masked["final_info"] = {
                **{k: v.copy() for k, v in infos.items()},
                **{f"_{k}": truncated.copy() for k in infos},
            }
            masked["_final_info"] = truncated.copy()
            self._reset_envs(idx, [None] * len(idx))
            fresh = self._infos(None)
            for key in infos:
                masked[key] = masked[key].copy()
                masked[key][idx] = fresh[key][idx]
        return self.sim.states(), rewards, terminated, truncated, masked


class SwarmArrayVectorEnv(_BatchedSwarm):
    """B per-UAV envs (:class:`SwarmArrayEnv`, shared reward), batched, for multi-agent trainers.

    ``reset(seed)`` -> ``(MultiAgentObs(state (B, S), obs (B, K, D)), infos)``;
    ``step(actions (B, K, 4))`` -> ``(MultiAgentObs, team rewards (B,), terminated (B,), truncated (B,), infos)``.
    """

    def __init__(self, config: SwarmConfig | None = None, num_envs: int = 1) -> None:
        super().__init__(config if config is not None else SwarmConfig(), num_envs)
        k = self.config.num_uavs
        self.num_agents, self.obs_dim, self.state_dim, self.act_dim = (
            k,
            obs_dim(self.config),
            state_dim(self.config),
            action_dim(self.config),
        )

    def _observe(self) -> MultiAgentObs:
        return MultiAgentObs(self.sim.states(), self.sim.observations())

    def reset(self, seed: int | Sequence[int] | None = None):
        infos = self._reset(seed)
        return self._observe(), infos

    def step(self, actions):
        rewards, terms, truncs, infos = self._step(np.asarray(actions, dtype=np.float64))
        return self._observe(), rewards, terms, truncs, infos


__all__ = ["INFO_KEYS", "SwarmArrayVectorEnv", "SwarmVectorEnv"]
