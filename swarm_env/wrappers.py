"""Reward wrappers: what each UAV is rewarded for.  They never change the physics."""

from __future__ import annotations

from typing import Any

import numpy as np
from pettingzoo.utils import BaseParallelWrapper

from swarm_env import physics
from swarm_env.simulator import SWARM_INFO_KEYS

REWARD_MODES = ("shared", "difference")


def swarm_info(infos: dict[str, dict[str, float]]) -> dict[str, float]:
    """The swarm-level figures of one slot from the per-agent infos: the swarm keys
    (equal in every agent's info) and ``penalty``, the sum of the UAVs' r_P."""
    first = next(iter(infos.values()))
    info = {key: first[key] for key in SWARM_INFO_KEYS}
    info["penalty"] = float(sum(i["uav_penalty"] for i in infos.values()))
    return info


class SharedRewardWrapper(BaseParallelWrapper):
    """The paper's team reward, eq. (20), for every agent.

    ``r = w1 R_SE - w2 E / (K P_hover delta_t) - r_P``, where the collective
    secrecy rate R_SE is computed here from the joint state through
    :func:`swarm_env.physics.secrecy_metrics`, and the energy and penalty terms
    are the sum of the base env's per-UAV rewards.  The energy unit is "the
    whole swarm hovering for one slot", so with w1 = w2 = 1 one bps/Hz of
    secrecy weighs as much as one swarm-hover slot of energy.

    ``mode="difference"`` gives each agent the team reward minus the team reward
    of the counterfactual swarm in which UAV k is absent: its excitation weight
    is zero (it does not radiate) and its own energy and penalty terms are
    gone.  That is ``w1 (R_SE - R_SE^{-k}) + r_k^own``; keeping only the weight
    change would cancel every energy and penalty term from the signal.
    """

    def __init__(self, env, mode: str = "shared") -> None:
        if mode not in REWARD_MODES:
            raise ValueError(f"SharedRewardWrapper mode must be one of {REWARD_MODES}, got {mode!r}")
        base = env.unwrapped
        if not hasattr(base, "joint_state") or not hasattr(base, "config"):
            raise ValueError(
                f"SharedRewardWrapper needs a swarm env exposing joint_state() and config, got {type(base).__name__}"
            )
        super().__init__(env)
        self.mode = mode
        self.metadata = env.metadata
        self.possible_agents = env.possible_agents
        self.render_mode = getattr(env, "render_mode", None)

    def __getattr__(self, name: str):
        # During unpickling ``env`` is not yet set; forwarding would recurse.
        if name == "env":
            raise AttributeError(name)
        return super().__getattr__(name)

    @property
    def agents(self) -> list[str]:
        return self.env.agents

    @property
    def state_space(self):
        return self.env.state_space

    def step(self, actions: dict[str, Any]):
        obs, own, terms, truncs, infos = self.env.step(actions)
        config = self.env.unwrapped.config
        positions, weights, eve = self.env.unwrapped.joint_state()
        agents = list(own)
        own_total = float(sum(own.values()))
        if self.mode == "shared":
            secrecy = float(physics.secrecy_metrics(positions, weights, eve, config).secrecy_rate)
            team = config.secrecy_weight * secrecy + own_total
            rewards = {a: team for a in agents}
        else:
            k = config.num_uavs
            # Row 0: the actual array; row i + 1: UAV i silenced.  One batched physics call.
            batch_w = np.repeat(weights[None], k + 1, axis=0)
            batch_w[np.arange(1, k + 1), np.arange(k)] = 0.0
            secrecy = physics.secrecy_metrics(
                np.broadcast_to(positions, (k + 1, k, 3)), batch_w, eve, config
            ).secrecy_rate
            index = {a: i for i, a in enumerate(self.possible_agents)}
            rewards = {
                a: float(config.secrecy_weight * (secrecy[0] - secrecy[index[a] + 1]) + own[a])
                for a in agents
            }
        return obs, rewards, terms, truncs, infos


__all__ = ["SharedRewardWrapper", "REWARD_MODES", "swarm_info"]
