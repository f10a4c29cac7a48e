"""The paper's single-agent setting: the whole UAV virtual antenna array as one agent."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from swarm_env.config import SwarmConfig
from swarm_env.eavesdropper import EveState
from swarm_env.episode import RENDER_MODES, SingleEpisode, check_uav_actions
from swarm_env.links import target_index
from swarm_env.simulator import SwarmSimulator, action_dim, state_dim


def check_hold_config(config: SwarmConfig) -> None:
    """ValueError naming the field unless :func:`hold_action` can read ``config``'s flat state: the formation mode
    with relative offsets, the phase observation, one eavesdropper."""
    wanted = {"action_mode": "formation", "formation_offsets": "relative", "observation": "phase"}
    for name, value in wanted.items():
        if getattr(config, name) != value:
            raise ValueError(f"hold_action needs SwarmConfig.{name}={value!r}, got {getattr(config, name)!r}")
    if config.num_eavesdroppers != 1:
        raise ValueError(f"hold_action needs SwarmConfig.num_eavesdroppers=1, got {config.num_eavesdroppers}")


def hold_action(state, config: SwarmConfig):
    """The flat action ``(..., 11 K)`` that holds the formation, from the flat state ``(..., 5K + 6)`` (numpy
    array or torch tensor; :func:`check_hold_config`): no translation, no offset change, each UAV's phase at the
    eavesdropper the one it has (``atan2(sin psi_k, cos psi_k) / pi`` from the state, so the phase channel moves
    nobody) and the full excitation weight.  The base of a from-scratch learner that starts by holding the
    formation it finds (``TrainConfig(residual_base='hold')``)."""
    k = config.num_uavs
    cos_psi, sin_psi = state[..., 3 * k + 2 : 4 * k + 2], state[..., 4 * k + 2 : 5 * k + 2]
    if isinstance(state, np.ndarray):
        phase, zeros, ones, stack = np.arctan2(sin_psi, cos_psi) / np.pi, np.zeros_like, np.ones_like, np.stack
    else:
        import torch

        phase, zeros, ones, stack = (
            torch.atan2(sin_psi, cos_psi) / torch.pi,
            torch.zeros_like,
            torch.ones_like,
            torch.stack,
        )
    channels = [zeros(phase)] * 9 + [phase, ones(phase)]
    return stack(channels, -1).reshape(*state.shape[:-1], k * len(channels))


class FlatSwarmEnv(gymnasium.Env):
    """A ``gymnasium.Env``: one episode of the batched core (B = 1) with the team reward.

    Observation: the state s = (q, q_E^xy), ``Box(-1, 1, (3K + 2,), float32)``.
    Action: all UAVs' actions concatenated in agent order,
    ``Box(-1, 1, (4K,), float32)`` (UAV k's action is ``a[4k:4k + 4]``).
    Reward: the team reward of eq. (20), exactly what :class:`SharedRewardWrapper`
    pays every agent of the parallel env.
    Info: the swarm-level figures (``secrecy_rate``, ``rate_bs``, ``rate_eve``,
    ``gain_bs``, ``gain_eve``, ``energy_j``, ``collisions``, ``out_of_area``)
    and ``penalty`` (the swarm's r_P), numpy float64 scalars.
    Keyword arguments other than ``config`` and ``render_mode`` override
    :class:`SwarmConfig` fields, so ``gymnasium.make("SwarmCB-Flat-v0", num_uavs=4)`` works; an unknown
    name raises ``TypeError`` (``got an unexpected keyword argument``), a bad value ``ValueError``.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 5}

    def __init__(self, config: SwarmConfig | None = None, render_mode: str | None = None, **overrides: Any):
        super().__init__()
        config = config if config is not None else SwarmConfig()
        config = config.with_overrides(overrides, "FlatSwarmEnv.__init__")
        self._episode = SingleEpisode(config, render_mode)
        self.config: SwarmConfig = config
        self.render_mode = render_mode
        self._agents = [f"uav_{i}" for i in range(config.num_uavs)]
        k = config.num_uavs
        self.observation_space = spaces.Box(-1.0, 1.0, (state_dim(config),), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (action_dim(config) * k,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._episode.reset(seed)
        return self._episode.sim.states()[0], self._episode.swarm_info(None)

    def step(self, action):
        arr = np.asarray(action, dtype=np.float64)
        if arr.shape != self.action_space.shape:
            raise ValueError(f"FlatSwarmEnv action must have shape {self.action_space.shape}, got {arr.shape}")
        joint = check_uav_actions(arr.reshape(self.config.num_uavs, action_dim(self.config)), self._agents)
        outcome = self._episode.step(joint)
        return (
            self._episode.sim.states()[0],
            float(outcome.team_reward[0]),
            False,
            self._episode.truncated,
            self._episode.swarm_info(outcome),
        )

    def joint_state(self):
        """``(positions (K, 3) m, weights (K,), eve_position (3,) m)`` of the current slot."""
        return self._episode.joint_state()

    def next_eve_position(self):
        """``(3,)`` m: the eavesdropper's position in the slot the next ``step`` rewards (an oracle
        for the reference optimiser only)."""
        return self._episode.next_eve_position()

    def render(self):
        return self._episode.render()

    def close(self) -> None:
        self._episode.close()


class TargetEavesdropperView(gymnasium.ObservationWrapper):
    """A :class:`FlatSwarmEnv` with E > 1 eavesdroppers observed as the one-eavesdropper env it extends: the
    state of the same swarm with only the eavesdropper whose channel is strongest
    (:func:`swarm_env.links.target_index`; her last step included in the phase observation).
    Rewards and infos stay those of all E eavesdroppers.  For running a policy trained with one
    eavesdropper against several (the robustness experiment); with E = 1 it changes nothing."""

    def __init__(self, env: FlatSwarmEnv) -> None:
        super().__init__(env)
        cfg = env.unwrapped.config
        self._single = SwarmSimulator(cfg.replace(num_eavesdroppers=1, eavesdropper_counts=()), 1)
        k = cfg.num_uavs
        self.observation_space = spaces.Box(-1.0, 1.0, (state_dim(k, cfg.observation),), np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        sim, view = self.env.unwrapped._episode.sim, self._single
        e = target_index(sim.positions[0], sim.eve_positions()[0].reshape(-1, 3), view.config)
        view.positions, view.weights, view.slot = sim.positions, sim.weights, sim.slot
        view.eve = EveState(*(np.asarray(f)[:, e : e + 1] for f in sim.eve))
        view.prev_eve_xy = sim.prev_eve_xy[:, e : e + 1]
        return view.states()[0]
