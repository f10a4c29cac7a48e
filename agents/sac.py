"""Soft Actor-Critic with automatic entropy tuning (Haarnoja et al., 2018b).

Same method surface as :class:`agents.td3.TD3` (``act``, ``update``,
``state_dict``/``load_state_dict``, ``save``/``load``, ``num_updates``) so
that :class:`agents.base.OffPolicyAgent` can drive either. All sampling uses
the learner's own seeded ``torch.Generator``, never the global RNG.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from agents.checkpoint import atomic_save, load_checkpoint, load_optimizer_state
from agents.networks import TwinCritic, mlp
from agents.td3 import _adam

__all__ = ["SACConfig", "SAC", "SquashedGaussianActor"]

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0  # CleanRL / SpinningUp bounds: keeps std in [0.0067, 7.4]


@dataclass(frozen=True)
class SACConfig:
    """Hyper-parameters. ``target_entropy=None`` means ``-act_dim`` (the usual heuristic)."""

    gamma: float = 0.90
    tau: float = 0.005
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    alpha_lr: float = 3e-4
    batch_size: int = 128
    buffer_capacity: int = 2_000_000
    learning_starts: int = 10_000  # env steps of uniform random actions (OffPolicyAgent's job)
    actor_hidden: tuple[int, ...] = (256, 256)
    critic_hidden: tuple[int, ...] = (256, 256)
    target_entropy: float | None = None
    init_alpha: float = 1.0

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> ValueError:
            return ValueError(f"SACConfig.{name}={getattr(self, name)!r}: {why}")

        if not 0.0 <= self.gamma <= 1.0:
            raise bad("gamma", "must be in [0, 1]")
        if not 0.0 < self.tau <= 1.0:
            raise bad("tau", "must be in (0, 1]")
        for name in ("actor_lr", "critic_lr", "alpha_lr", "init_alpha"):
            if not getattr(self, name) > 0.0:
                raise bad(name, "must be > 0")
        for name in ("batch_size", "buffer_capacity"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise bad(name, "must be an integer >= 1")
        if not isinstance(self.learning_starts, int) or self.learning_starts < 0:
            raise bad("learning_starts", "must be an integer >= 0")
        if self.target_entropy is not None and not math.isfinite(self.target_entropy):
            raise bad("target_entropy", "must be finite or None")
        for name in ("actor_hidden", "critic_hidden"):
            v = getattr(self, name)
            if len(v) == 0 or any(not isinstance(h, int) or h < 1 for h in v):
                raise bad(name, "must be a non-empty tuple of positive ints")
            object.__setattr__(self, name, tuple(v))  # lists from YAML/JSON become tuples


class SquashedGaussianActor(nn.Module):
    """``a = tanh(u)``, ``u ~ N(mu(s), sigma(s)^2)``: ``(B, obs_dim) -> (B, act_dim)`` in (-1, 1)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (256, 256)) -> None:
        super().__init__()
        self.act_dim = act_dim
        self.net = mlp(obs_dim, hidden, 2 * act_dim)  # [mean | log_std]

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Pre-squash ``mean`` and ``log_std``, each ``(B, act_dim)``."""
        mean, log_std = self.net(obs).chunk(2, dim=-1)
        # Smooth squash into the bounds (CleanRL) rather than a hard clamp, which has zero gradient outside.
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(log_std) + 1.0)
        return mean, log_std

    def sample(self, obs: torch.Tensor, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised sample ``a (B, act_dim)`` and its log-density ``log pi(a|s) (B,)``."""
        mean, log_std = self(obs)
        std = log_std.exp()
        eps = torch.randn(mean.shape, generator=generator, device=mean.device, dtype=mean.dtype)
        u = mean + std * eps
        # log N(u; mean, std) with (u - mean)/std == eps exactly.
        logp = (-0.5 * eps.pow(2) - log_std - 0.5 * math.log(2.0 * math.pi)).sum(-1)
        # Change of variables for tanh: log|da/du| = log(1 - tanh(u)^2)
        # = 2 (log 2 - u - softplus(-2u)), stable where tanh saturates.
        logp = logp - (2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)
        return torch.tanh(u), logp


class SAC:
    """Twin-critic SAC learner with a learned temperature ``alpha = exp(log_alpha)``.

    ``update`` expects the :meth:`agents.buffer.ReplayBuffer.sample` batch
    format: ``obs``/``next_obs`` ``(B, obs_dim)``, ``action`` ``(B, act_dim)``,
    ``reward``/``done`` ``(B,)`` with ``done`` = terminated only.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: SACConfig | None = None,
        seed: int = 0,
        device: str | torch.device = "cpu",
    ) -> None:
        self.cfg = config if config is not None else SACConfig()
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.device = torch.device(device)
        self.target_entropy = float(-act_dim if self.cfg.target_entropy is None else self.cfg.target_entropy)
        with torch.random.fork_rng(devices=[]):  # seeded init without touching the global RNG
            torch.manual_seed(seed)
            self.critic = TwinCritic(obs_dim, act_dim, self.cfg.critic_hidden).to(self.device)
            torch.manual_seed(seed + 1)  # actor init stream distinct from the critic's (as in TD3)
            self.actor = SquashedGaussianActor(obs_dim, act_dim, self.cfg.actor_hidden).to(self.device)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha = torch.tensor(math.log(self.cfg.init_alpha), device=self.device, requires_grad=True)
        self.actor_opt = _adam(self.actor.parameters(), self.cfg.actor_lr)
        self.critic_opt = _adam(self.critic.parameters(), self.cfg.critic_lr)
        self.alpha_opt = _adam([self.log_alpha], self.cfg.alpha_lr)
        self._actor_params = list(self.actor.parameters())
        self._critic_params = list(self.critic.parameters())
        self._target_params = list(self.critic_target.parameters())
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.num_updates = 0

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    # ------------------------------------------------------------------ acting
    def act(self, obs: np.ndarray, explore: bool) -> np.ndarray:
        """Action(s) in [-1, 1] for ``obs`` ``(obs_dim,)`` or ``(N, obs_dim)``:
        a policy sample if ``explore`` else the deterministic ``tanh(mean)``."""
        single = np.ndim(obs) == 1
        with torch.inference_mode():
            o = torch.as_tensor(obs, dtype=torch.float32, device=self.device).reshape(-1, self.obs_dim)
            a = self.actor.sample(o, self.generator)[0] if explore else torch.tanh(self.actor(o)[0])
            a = a.cpu().numpy()
        return a[0] if single else a

    # ---------------------------------------------------------------- learning
    def update(self, batch: Mapping[str, torch.Tensor]) -> dict[str, float]:
        """One critic, actor and temperature step plus a soft target update.

        Returns ``critic_loss``, ``actor_loss``, ``alpha_loss``, ``alpha``
        (before this step), ``entropy`` (``-mean log pi`` on the batch) and
        ``q_mean`` (online Q1 on the batch actions).
        """
        cfg = self.cfg
        obs, act, rew, next_obs, done = (
            batch[k].to(self.device) for k in ("obs", "action", "reward", "next_obs", "done")
        )
        alpha = self.log_alpha.detach().exp()
        with torch.no_grad():  # soft Bellman target with the entropy bonus of the next action
            next_act, next_logp = self.actor.sample(next_obs, self.generator)
            tq1, tq2 = self.critic_target(next_obs, next_act)
            y = rew + cfg.gamma * (1.0 - done) * (torch.minimum(tq1, tq2) - alpha * next_logp)

        q1, q2 = self.critic(obs, act)
        critic_loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        new_act, logp = self.actor.sample(obs, self.generator)
        pq1, pq2 = self.critic(obs, new_act)
        actor_loss = (alpha * logp - torch.minimum(pq1, pq2)).mean()
        # autograd.grad (not backward) so no critic weight gradients are computed or left behind.
        grads = torch.autograd.grad(actor_loss, self._actor_params)
        for p, g in zip(self._actor_params, grads):
            p.grad = g
        self.actor_opt.step()

        # Temperature: raise alpha when entropy (-logp) is below target, lower it when above.
        alpha_loss = -(self.log_alpha.exp() * (logp.detach() + self.target_entropy)).mean()
        self.alpha_opt.zero_grad(set_to_none=True)
        alpha_loss.backward()
        self.alpha_opt.step()

        with torch.no_grad():  # theta' <- tau theta + (1 - tau) theta'
            torch._foreach_lerp_(self._target_params, self._critic_params, cfg.tau)
        self.num_updates += 1
        return {
            "critic_loss": critic_loss.item(),
            "actor_loss": actor_loss.item(),
            "alpha_loss": alpha_loss.item(),
            "alpha": alpha.item(),
            "entropy": -logp.detach().mean().item(),
            "q_mean": q1.detach().mean().item(),
        }

    # ------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "alpha_opt": self.alpha_opt.state_dict(),
            "num_updates": self.num_updates,
            "generator": self.generator.get_state(),
            "config": dataclasses.asdict(self.cfg),
        }

    def load_state_dict(self, sd: Mapping[str, Any]) -> None:
        for k in ("actor", "critic", "critic_target"):
            getattr(self, k).load_state_dict(sd[k])
        with torch.no_grad():  # in place: alpha_opt holds a reference to this tensor
            self.log_alpha.copy_(sd["log_alpha"])
        for k in ("actor_opt", "critic_opt", "alpha_opt"):
            load_optimizer_state(getattr(self, k), sd[k])
        self.num_updates = int(sd["num_updates"])
        self.generator.set_state(sd["generator"].cpu())

    def save(self, path: str | os.PathLike[str]) -> None:
        """Atomically write :meth:`state_dict` (see :func:`agents.checkpoint.atomic_save`)."""
        atomic_save(self.state_dict(), path)

    def load(self, path: str | os.PathLike[str]) -> None:
        self.load_state_dict(load_checkpoint(path, map_location=self.device))
