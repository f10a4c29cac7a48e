"""One policy for any swarm size: DAgger with a permutation-invariant deep-sets actor over the other UAVs.

The per-UAV MLP of :class:`agents.dagger.DAgger` reads the other UAVs in a fixed order and a one-hot id, so a
policy trained at one K does not run at another.  :class:`SetDAgger` reads each UAV's observation as a set
(Zaheer et al. 2017, deep sets; the graph-network policies of VMAS and BenchMARL read their neighbours the same
way): its own features ``own (own_dim,)`` and one token per other UAV ``(token_dim,)``, as a ``split`` callable
cuts them out of the observation (for SwarmCB :func:`swarm_env.entities.split_observation`).
:class:`DeepSetActor` encodes every token together with the UAV's own features,
``h_j = phi(token_j, own)``, and pools them both ways, the mean (the swarm's centre, a K-free figure) and the
sum over a fixed scale (a count: a UAV's place in a line is how many others lie ahead of it), beside the raw
tokens' mean (the swarm's centre, linear in them), then
``action = rho(own, mean_j token_j, mean_j h_j, sum_j h_j / SUM_SCALE)``.  No id enters, so renaming the UAVs permutes the
actions, and the same weights act at any K up to ``max_agents``.

Rows are padded to ``max_agents - 1`` tokens with a validity mask (``[own, tokens, mask]``), so the aggregated
data of several swarm sizes share one buffer and one batch.  The expert is a callable ``(N, K, obs_dim) ->
(N, K, act_dim)`` as for :class:`~agents.dagger.DAgger`.  With ``set_place='none'`` the policy is blind to the UAVs'
names, so only a teacher blind to them too can be copied (for SwarmCB the end-fire demonstrator with
``order='projection'``, which DAgger nevertheless does not learn: docs "performance"); a teacher that gives the
places by name needs the place code (``set_place='binary'``, k's binary digits: within 10 % of a per-K policy at
K = 4-32 there).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch import nn

from agents.dagger import DAgger, DAggerConfig, _mlp

__all__ = ["DeepSetActor", "SUM_SCALE", "SetDAgger"]

#: The sum pool is divided by this (a UAV count of the size the project trains at), so that its inputs to rho are
#: of the mean pool's order at K = 8 and grow linearly with K, as a count should.
SUM_SCALE = 8.0


class DeepSetActor(nn.Module):
    """``rows (N, 1, own_dim + T token_dim + T) -> actions (N, 1, act_dim)``: the rows laid out as
    ``[own, T padded tokens, T mask entries (1: a UAV, 0: padding)]`` (module docstring)."""

    def __init__(
        self, own_dim: int, token_dim: int, max_tokens: int, act_dim: int, width: int, hidden: tuple[int, ...]
    ) -> None:
        super().__init__()
        self.own_dim, self.token_dim, self.max_tokens = own_dim, token_dim, max_tokens
        self.phi = nn.Sequential(_mlp(token_dim + own_dim, width, (width,)), nn.SiLU())
        self.rho = _mlp(own_dim + token_dim + 2 * width, act_dim, hidden)

    def forward(self, rows: torch.Tensor) -> torch.Tensor:
        lead = rows.shape[:-1]
        x = rows.reshape(-1, rows.shape[-1])
        t, d = self.max_tokens, self.token_dim
        own = x[:, : self.own_dim]
        tokens = x[:, self.own_dim : self.own_dim + t * d].reshape(-1, t, d)
        mask = x[:, self.own_dim + t * d :, None]
        h = self.phi(torch.cat([tokens, own[:, None, :].expand(-1, t, -1)], dim=-1)) * mask
        count = mask.sum(dim=1).clamp(min=1.0)
        total = h.sum(dim=1)
        # the tokens' own mean as well: the swarm's centre is linear in them, and a formation's fine offsets need it
        # to the millimetre, which a mean of SiLU features gives only after long training
        centre = (tokens * mask).sum(dim=1) / count
        out = self.rho(torch.cat([own, centre, total / count, total / SUM_SCALE], dim=-1))
        return out.reshape(lead + (out.shape[-1],))


class SetDAgger(DAgger):
    """DAgger whose shared policy is a :class:`DeepSetActor`: one network for every UAV of any swarm size.

    own_dim, token_dim: the lengths of the parts ``split(obs (..., obs_dim)) -> (own (..., own_dim), others
    (..., K - 1, token_dim))`` returns.  act_dim: one UAV's action.  expert: ``(N, K, obs_dim) -> (N, K,
    act_dim)`` for any K the run meets.  cfg: :class:`~agents.dagger.DAggerConfig` (``hidden`` is rho's,
    ``set_width`` phi's, ``max_agents`` the largest swarm; ``network`` must be 'set').  Observations are
    :class:`swarm_env.array_env.MultiAgentObs` (its ``obs (K, obs_dim)`` or ``(B, K, obs_dim)``) or those arrays.
    """

    #: A checkpoint of this agent loads for any swarm size (``train.loop.load_agent_checkpoint``).
    takes_any_size = True

    def __init__(
        self,
        own_dim: int,
        token_dim: int,
        act_dim: int,
        expert: Callable[[np.ndarray], np.ndarray],
        split: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
        cfg: DAggerConfig | None = None,
        seed: int = 0,
    ) -> None:
        cfg = cfg or DAggerConfig(network="set")
        if cfg.network != "set":
            raise ValueError(f"SetDAgger needs DAggerConfig.network='set', got {cfg.network!r}")
        if cfg.model_weight > 0:
            raise ValueError("SetDAgger: model_weight > 0 (the flat reward model's gradient) is the flat DAgger's")
        if not callable(split):
            raise ValueError(f"SetDAgger needs split, a callable observations -> (own, others), got {split!r}")
        self.max_tokens = cfg.max_agents - 1
        # the place code's width (DAggerConfig.set_place), appended to the own features
        self.place_bits = max(1, math.ceil(math.log2(cfg.max_agents)))
        width = {"none": 0, "fraction": 1, "binary": self.place_bits}[cfg.set_place]
        self.split, self.own_dim, self.token_dim = split, int(own_dim) + width, int(token_dim)
        super().__init__(self.own_dim + self.max_tokens * (self.token_dim + 1), act_dim, expert, cfg, seed)

    def _networks(self, in_dim: int, count: int) -> nn.ModuleList:
        return nn.ModuleList(
            [
                DeepSetActor(
                    self.own_dim, self.token_dim, self.max_tokens, self.act_dim, self.cfg.set_width, self.cfg.hidden
                )
            ]
        )

    @staticmethod
    def _uav_obs(observation: Any) -> np.ndarray:
        return np.asarray(getattr(observation, "obs", observation), dtype=np.float32)

    def _rows(self, observation: Any) -> tuple[np.ndarray, tuple[int, ...]]:
        obs = self._uav_obs(observation)
        lead = obs.shape[:-1]
        own, others = self.split(obs.reshape(-1, obs.shape[-1]))
        n, count = own.shape[0], others.shape[-2]
        if self.cfg.set_place != "none":
            if obs.ndim < 2 or obs.shape[-2] != count + 1:
                raise ValueError(
                    f"SetDAgger with set_place={self.cfg.set_place!r} reads each UAV's place from its row: "
                    f"observations (..., K, obs_dim) with every UAV's row are needed, got shape {obs.shape}"
                )
            own = np.concatenate([own, self._place_code(count + 1, obs.shape[:-2])], axis=-1)
        if own.shape[-1] != self.own_dim or others.shape[-1] != self.token_dim:
            raise ValueError(
                f"SetDAgger: split gave own features {own.shape[-1]} and tokens {others.shape[-1]} long, "
                f"built for {self.own_dim} and {self.token_dim}"
            )
        if count > self.max_tokens:
            raise ValueError(
                f"SetDAgger: a swarm of {count + 1} UAVs exceeds DAggerConfig.max_agents={self.max_tokens + 1}"
            )
        tokens = np.zeros((n, self.max_tokens, self.token_dim), dtype=np.float32)
        tokens[:, :count] = others
        mask = np.zeros((n, self.max_tokens), dtype=np.float32)
        mask[:, :count] = 1.0
        rows = np.concatenate([own, tokens.reshape(n, -1), mask], axis=-1)
        return rows[:, None, :], lead

    def _place_code(self, k: int, lead: tuple[int, ...]) -> np.ndarray:
        """``(prod(lead) K, width)``: each UAV's place code (``DAggerConfig.set_place``) in row order."""
        places = np.arange(k)
        if self.cfg.set_place == "fraction":
            code = (places / (k - 1))[:, None]
        else:
            code = (places[:, None] >> np.arange(self.place_bits)) & 1
        code = np.broadcast_to(code.astype(np.float32), lead + code.shape)
        return code.reshape(-1, code.shape[-1])

    def _labels(self, observation: Any) -> np.ndarray:
        obs = self._uav_obs(observation)
        obs = obs.reshape((-1,) + obs.shape[-2:])
        return np.asarray(self.expert(obs), dtype=np.float32).reshape(-1, 1, self.act_dim)

    def _fix_standardisation(self) -> None:
        """Own features per feature, tokens per channel over the real (unpadded) tokens, the mask left as it is."""
        rows = self.data_obs[: self.size, 0]
        t, d = self.max_tokens, self.token_dim
        own = rows[:, : self.own_dim]
        tokens = rows[:, self.own_dim : self.own_dim + t * d].reshape(-1, d)
        real = tokens[rows[:, self.own_dim + t * d :].reshape(-1) > 0]
        token_mean, token_std = real.mean(axis=0), np.maximum(real.std(axis=0), 1e-3)
        self.obs_mean = np.concatenate([own.mean(axis=0), np.tile(token_mean, t), np.zeros(t)]).astype(np.float32)
        self.obs_std = np.concatenate([np.maximum(own.std(axis=0), 1e-3), np.tile(token_std, t), np.ones(t)]).astype(
            np.float32
        )
        labels = self.data_label[: self.size].reshape(-1, self.act_dim)
        self.label_mean, self.label_std = labels.mean(axis=0), np.maximum(labels.std(axis=0), 1e-2)
