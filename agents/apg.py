"""APG: analytic policy gradients through the differentiable twin, fine-tuning a DAgger clone.

The first ``imitation_episodes`` of training are DAgger's (:class:`agents.dagger.DAgger`: the expert's labels
on the states the rollouts visit), which gives the policy the structure the gradient cannot find from scratch
(the end-fire formation).  From then on the network flies every episode and each update ascends the return of
a window of ``horizon`` slots flown through a differentiable world model from ``apg_batch`` stored states
(``model.rollout``: :meth:`swarm_env.reward_model.FormationRewardModel.rollout`, the eavesdropper's
Gauss-Markov future sampled as exogenous noise), backpropagated through every slot's move, next state and
reward, as Brax's APG and SHAC (Xu et al. 2022) do.  The imitation loss stays as a regulariser
(``bc_weight``, as Diffusion-QL keeps its behaviour-cloning term beside the Q term), so the gradient refines
the clone instead of leaving it:

``loss = bc_weight * MSE(pi(s), expert(s)) - mean_s R_H(s)``, ``R_H`` the discounted mean team reward
per slot of the window (bps/Hz-weighted units of eq. (20)).

Flat only: ``act(obs (N, obs_dim) | (obs_dim,))`` with the flat phase state
(``observation='phase'``, ``action_mode='formation'``).  The model and the expert are callables given at
construction; ``act`` calls neither.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from agents.dagger import DAgger, DAggerConfig

__all__ = ["APG", "APGConfig"]


@dataclass
class APGConfig(DAggerConfig):
    """Hyper-parameters of :class:`APG`: :class:`DAggerConfig`'s for the imitation phase, then

    imitation_episodes: DAgger episodes before the gradient phase.  horizon: slots per window.
    discount: per-slot discount inside the window.  apg_batch: start states per update (drawn from the
    stored rows).  apg_updates_per_step: gradient-phase updates per env step (a window costs ~2 orders of
    magnitude more than an imitation update).  apg_lr: Adam step size of the gradient phase.  bc_weight: weight of the standardised
    imitation loss in the gradient phase (0: pure analytic gradient).  grad_clip: max gradient norm.
    """

    imitation_episodes: int = 100
    horizon: int = 8
    discount: float = 0.95
    apg_batch: int = 32
    apg_lr: float = 3e-5
    bc_weight: float = 1.0
    grad_clip: float = 1.0
    apg_updates_per_step: float = 0.1

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("imitation_episodes",):
            if getattr(self, name) < 0:
                raise ValueError(f"APGConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("horizon", "apg_batch"):
            if getattr(self, name) < 1:
                raise ValueError(f"APGConfig.{name} must be >= 1, got {getattr(self, name)!r}")
        if not 0.0 < self.discount <= 1.0:
            raise ValueError(f"APGConfig.discount must lie in (0, 1], got {self.discount!r}")
        for name in ("apg_lr", "grad_clip", "apg_updates_per_step"):
            if not getattr(self, name) > 0:
                raise ValueError(f"APGConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if self.bc_weight < 0:
            raise ValueError(f"APGConfig.bc_weight must be >= 0, got {self.bc_weight!r}")


class APG(DAgger):
    """DAgger, then analytic policy gradients through ``model`` (module docstring)."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        expert: Callable[[np.ndarray], np.ndarray],
        model: Any,
        cfg: APGConfig | None = None,
        seed: int = 0,
    ) -> None:
        if not callable(getattr(model, "rollout", None)):
            raise ValueError(f"APG needs model= with rollout(policy, states, horizon, discount), got {model!r}")
        cfg = cfg or APGConfig()
        super().__init__(obs_dim, act_dim, expert, cfg, seed=seed)
        self.cfg: APGConfig = cfg
        self.window_model = model
        self.last_return: float | None = None

    @property
    def gradient_phase(self) -> bool:
        return self.episodes >= self.cfg.imitation_episodes

    def observe(
        self, obs: Any, action: Any, reward: Any, next_obs: Any, terminated: Any, truncated: Any
    ) -> dict[str, float]:
        metrics = super().observe(obs, action, reward, next_obs, terminated, truncated)
        if self.gradient_phase:
            self.expert_flies = False  # the clone flies; the expert only labels the imitation term
        if metrics and self.last_return is not None and self.gradient_phase:
            metrics["q_mean"] = self.last_return  # the window's mean team reward per slot under pi
        return metrics

    def _updates_per_step(self) -> float:
        return self.cfg.apg_updates_per_step if self.gradient_phase else self.cfg.updates_per_step

    def _policy_tensor(self, states: torch.Tensor) -> torch.Tensor:
        """Flat states (float32) -> actions, differentiable in the network's parameters."""
        mean, std = torch.as_tensor(self.obs_mean), torch.as_tensor(self.obs_std)
        out = self._forward(((states - mean) / std).unsqueeze(1))[:, 0]
        return out * torch.as_tensor(self.label_std) + torch.as_tensor(self.label_mean)

    def update(self) -> float:
        if not self.gradient_phase:
            return super().update()
        cfg = self.cfg
        for group in self.optimiser.param_groups:
            group["lr"] = cfg.apg_lr
        idx = self.rng.integers(0, self.size, min(cfg.batch_size, self.size))
        x = torch.as_tensor((self.data_obs[idx] - self.obs_mean) / self.obs_std)
        y = torch.as_tensor((self.data_label[idx] - self.label_mean) / self.label_std)
        imitation = ((self._forward(x) - y) ** 2).mean()
        starts = torch.as_tensor(self.data_obs[idx[: cfg.apg_batch], 0])
        window, _ = self.window_model.rollout(self._policy_tensor, starts, cfg.horizon, cfg.discount)
        window_return = window.mean()
        loss = cfg.bc_weight * imitation - window_return.to(imitation.dtype)
        self.optimiser.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.nets.parameters(), cfg.grad_clip)
        self.optimiser.step()
        self.num_updates += 1
        self.last_return = float(window_return.detach())
        return float(imitation.detach())

    def state_dict(self, include_buffer: bool = False) -> dict[str, Any]:
        """DAgger's, plus the model's eavesdropper-noise stream (a resumed run samples the same windows)."""
        sd = super().state_dict(include_buffer)
        sd["model_rng"] = self.window_model.generator.get_state()
        return sd

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        super().load_state_dict(sd)
        if "model_rng" in sd:  # absent in a DAgger checkpoint this run fine-tunes
            self.window_model.generator.set_state(sd["model_rng"])
