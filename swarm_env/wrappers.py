"""Reward wrappers: what each UAV is rewarded for.  They never change the physics."""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import BaseParallelWrapper

REWARD_MODES = ("shared", "difference")


class SharedRewardWrapper(BaseParallelWrapper):
    """The paper's team reward, eq. (20), for every agent.

    ``r = w1 R_SE - w2 E / (K P_hover delta_t) - r_P``, with the collective
    secrecy rate R_SE of the joint array and the energy and penalty terms the
    sum of the base env's per-UAV rewards.  The base env's step computes it
    (:func:`swarm_env.slot.team_reward`); this wrapper only hands it out.  The energy unit is "the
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
        if not hasattr(base, "last_outcome") or not hasattr(base, "config"):
            raise ValueError(
                f"SharedRewardWrapper needs a swarm env exposing last_outcome and config, got {type(base).__name__}"
            )
        super().__init__(env)
        self.mode = mode
        if mode == "difference":
            base.enable_difference_rewards()
        self.metadata = env.metadata
        self.possible_agents = env.possible_agents
        self.render_mode = getattr(env, "render_mode", None)
        self._index = {a: i for i, a in enumerate(self.possible_agents)}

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
        # The base env's step computed the team reward (and the difference rewards) already.
        outcome = self.env.unwrapped.last_outcome
        if self.mode == "shared":
            team = float(outcome.team_reward[0])
            rewards = {a: team for a in own}
        else:
            difference = outcome.difference_rewards[0].tolist()
            rewards = {a: difference[self._index[a]] for a in own}
        return obs, rewards, terms, truncs, infos


__all__ = ["SharedRewardWrapper", "REWARD_MODES"]
