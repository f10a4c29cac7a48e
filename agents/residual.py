"""Learning from a clone: a bounded residual on a frozen base policy (Policy Decorator, Yuan et al. 2025; ResFiT),
and the offline-to-online terms of the TD3 family that go with it (:class:`agents.td3.TD3Config`'s
``noise_scale``, ``bc_decay_updates``, ``bc_in_reach``, ``residual_ramp_updates``).

``ResidualActor(base, residual, scale)`` acts ``clamp(base(x) + scale * residual(x), -1, 1)``: ``base`` is a
frozen policy (a DAgger clone, :class:`FrozenPolicy`), ``residual`` any actor in [-1, 1] (the diffusion actor
or an MLP), ``scale (A,)`` the residual's reach per action channel in action units.  Only the residual learns,
so a fresh critic cannot wash the base out: the policy stays within ``scale`` of the clone wherever the critic
is wrong, and a channel with scale 0 is the clone's exactly.  ``shift (A,)`` centres each channel's reach
(``base + shift + scale * residual``: the reach ``[shift - scale, shift + scale]``, one-sided where
``|shift| = scale``).  ``ramp`` (0 at the start) multiplies the residual so that a learner can bring it in
gradually (:meth:`set_ramp`).
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import nn

if TYPE_CHECKING:
    from agents.td3 import TD3Config


def _takes_generator(module: nn.Module) -> bool:
    """Whether ``module.forward`` draws its noise from a ``generator`` keyword (the diffusion actor)."""
    return "generator" in inspect.signature(module.forward).parameters


class FrozenPolicy(nn.Module):
    """A DAgger network as a frozen actor: ``clamp(net((x - obs_mean) / obs_std) * label_std + label_mean, -1, 1)``.

    ``net`` maps standardised ``(B, in_dim)`` inputs to standardised ``(B, act_dim)`` actions
    (:class:`agents.dagger.DAgger`'s MLP and its standardisation)."""

    def __init__(self, net: nn.Module, obs_mean, obs_std, label_mean, label_std) -> None:
        super().__init__()
        self.net = net.requires_grad_(False)
        for name, value in (
            ("obs_mean", obs_mean),
            ("obs_std", obs_std),
            ("label_mean", label_mean),
            ("label_std", label_std),
        ):
            self.register_buffer(name, torch.as_tensor(np.asarray(value, dtype=np.float32).reshape(-1)))

    @classmethod
    def from_dagger_state(cls, state: dict[str, Any], hidden: Sequence[int]) -> "FrozenPolicy":
        """From a :meth:`agents.dagger.DAgger.state_dict` (one shared network); ``hidden`` its layer sizes."""
        from agents.dagger import _mlp

        obs_mean, obs_std, label_mean, label_std = state["standardisation"]
        if obs_mean is None:
            raise ValueError("FrozenPolicy: the DAgger state has no standardisation (it never trained)")
        nets = state["nets"]
        if any(key.startswith("1.") for key in nets):
            raise ValueError("FrozenPolicy: the DAgger state holds one network per UAV; a shared one is needed")
        in_dim, act_dim = np.asarray(obs_mean).reshape(-1).size, np.asarray(label_mean).reshape(-1).size
        net = _mlp(in_dim, act_dim, tuple(hidden))
        net.load_state_dict({key[2:]: value for key, value in nets.items()})
        return cls(net, obs_mean, obs_std, label_mean, label_std)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.net((x - self.obs_mean) / self.obs_std) * self.label_std + self.label_mean
        return y.clamp(-1.0, 1.0)


class ZeroPolicy(nn.Module):
    """The zero action ``(B, act_dim)`` whatever the observation: a base for a learner with no clone."""

    def __init__(self, act_dim: int) -> None:
        super().__init__()
        self.act_dim = act_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x.new_zeros((*x.shape[:-1], self.act_dim))


class FixedPolicy(nn.Module):
    """A fixed policy given as a function ``fn(x (B, obs_dim)) -> (B, act_dim)`` of the observation tensor (the
    env's hold action, :func:`swarm_env.flat.hold_action`): a base for a learner with no clone."""

    def __init__(self, fn) -> None:
        super().__init__()
        self.fn = fn

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fn(x).clamp(-1.0, 1.0)


class ResidualActor(nn.Module):
    """``forward(x (B, in_dim), generator=None) -> clamp(base(x) + ramp * (shift + scale * residual(x)), -1, 1)``
    (wrapped instead of clamped on the channels of ``wrap``, :func:`bound`)."""

    def __init__(
        self,
        base: nn.Module,
        residual: nn.Module,
        scale: Sequence[float],
        shift: Sequence[float] | None = None,
        wrap: torch.Tensor | None = None,
    ) -> None:
        super().__init__()
        self.base = base.requires_grad_(False)
        self.residual = residual
        scale = np.asarray(scale, dtype=np.float32)
        self.register_buffer("scale", torch.as_tensor(scale))
        self.register_buffer(
            "shift", torch.as_tensor(np.zeros_like(scale) if shift is None else np.asarray(shift, np.float32))
        )
        self.register_buffer("ramp", torch.ones(()))
        self.wrap = wrap  # bool (A,): the channels that wrap (:func:`bound`); not state, the config sets it
        self._gen_kw = _takes_generator(residual)

    def set_ramp(self, value: float) -> None:
        """The residual's share in [0, 1]."""
        self.ramp.fill_(float(value))

    def forward(self, x: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        with torch.no_grad():
            base = self.base(x)
        r = self.residual(x, generator=generator) if self._gen_kw else self.residual(x)
        return bound(base + self.ramp * (self.shift + self.scale * r), self.wrap)


def bound(action: torch.Tensor, wrap: torch.Tensor | None) -> torch.Tensor:
    """``action`` into the Box [-1, 1]: clamped, except on the channels where the bool mask ``wrap`` (broadcast over
    the last dimension) is set, which wrap around (``(a + 1) mod 2 - 1``): an angle's channel, where -1 and 1 are
    one phase, so a clamp would pile every saturated UAV onto that one phase."""
    clamped = action.clamp(-1.0, 1.0)
    if wrap is None:
        return clamped
    return torch.where(wrap, torch.remainder(action + 1.0, 2.0) - 1.0, clamped)


def channel_mask(values: tuple[float, ...], act_dim: int, device: torch.device) -> torch.Tensor | None:
    """``(act_dim,)`` bool: where ``values`` (tiled like :func:`channel_scale`) are non-zero; None where empty."""
    tiled = channel_scale(values, act_dim, device)
    return None if tiled is None else tiled != 0


def channel_scale(values: tuple[float, ...], act_dim: int, device: torch.device) -> torch.Tensor | None:
    """``(act_dim,)`` float32: ``values`` tiled to the action's length (None where ``values`` is empty);
    ValueError where their number does not divide ``act_dim``."""
    if not values:
        return None
    if act_dim % len(values):
        raise ValueError(f"{len(values)} per-channel values do not divide the action's {act_dim} channels")
    return torch.as_tensor(values * (act_dim // len(values)), dtype=torch.float32, device=device)


def bc_error(pi: torch.Tensor, target: torch.Tensor, reach: torch.Tensor | None) -> torch.Tensor:
    """Mean squared behaviour-cloning error of ``pi`` to ``target`` (broadcast), each channel divided by its
    ``reach`` where given (:func:`bc_reach`)."""
    return ((pi - target) ** 2).mean() if reach is None else (((pi - target) / reach) ** 2).mean()


def bc_reach(cfg: "TD3Config", act_dim: int, device: torch.device) -> torch.Tensor | None:
    """``(act_dim,)``: the channels' residual reach where ``cfg.bc_in_reach`` (1 where it is 0), else None; inf on
    the channels of ``cfg.bc_free_channels`` (their cloning error is then 0: the Q term alone moves them)."""
    reach = channel_scale(cfg.residual_scale, act_dim, device) if cfg.bc_in_reach else None
    reach = None if reach is None else torch.where(reach > 0, reach, torch.ones_like(reach))
    if cfg.bc_free_channels:
        width = len(cfg.residual_scale)
        free = torch.zeros(width, dtype=torch.bool, device=device)
        free[list(cfg.bc_free_channels)] = True
        reach = torch.ones(act_dim, device=device) if reach is None else reach
        reach = torch.where(free.repeat(act_dim // width), torch.full_like(reach, math.inf), reach)
    return reach


def bc_weight_at(cfg: "TD3Config", updates: int) -> float:
    """The behaviour-cloning weight after ``updates`` updates (``bc_decay_updates``: linear to 0)."""
    if cfg.bc_decay_updates <= 0:
        return cfg.bc_weight
    return cfg.bc_weight * max(0.0, 1.0 - updates / cfg.bc_decay_updates)


def set_residual_ramp(modules: tuple[nn.Module, ...], cfg: "TD3Config", updates: int) -> None:
    """Bring every :class:`agents.residual.ResidualActor` in ``modules`` to its share after ``updates``."""
    if cfg.residual_ramp_updates <= 0:
        return
    share = min(1.0, max(0.0, updates - cfg.critic_warmup) / cfg.residual_ramp_updates)
    for module in modules:
        for sub in module.modules():
            if hasattr(sub, "set_ramp"):
                sub.set_ramp(share)


def on_base(actor: nn.Module, base: nn.Module | None, cfg: "TD3Config", act_dim: int) -> nn.Module:
    """``actor`` itself, or with a frozen ``base`` policy the bounded residual on it
    (:class:`agents.residual.ResidualActor`, reach ``cfg.residual_scale`` per channel)."""
    if base is None:
        return actor
    scale = channel_scale(cfg.residual_scale, act_dim, torch.device("cpu"))
    shift = channel_scale(cfg.residual_shift, act_dim, torch.device("cpu"))
    wrap = channel_mask(cfg.wrap_channels, act_dim, torch.device("cpu"))
    return ResidualActor(base, actor, torch.ones(act_dim) if scale is None else scale, shift, wrap)


__all__ = [
    "FixedPolicy",
    "FrozenPolicy",
    "ResidualActor",
    "ZeroPolicy",
    "bc_error",
    "bc_reach",
    "bc_weight_at",
    "bound",
    "channel_mask",
    "channel_scale",
    "on_base",
    "set_residual_ramp",
]
