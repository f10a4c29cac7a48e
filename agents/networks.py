"""Actor and critic networks shared by the TD3-family learners.

All modules take float32 observations of shape ``(B, obs_dim)`` and, where
relevant, actions of shape ``(B, act_dim)`` in the normalised box ``[-1, 1]``.
Rescaling to physical units is the environment wrapper's job, so nothing here
knows about UAVs beyond the token split of :class:`TransformerActor` and the index
arrays a :class:`SetCritic` is given.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["mish", "Mish", "mlp", "MLPActor", "SetCritic", "TwinCritic", "TransformerActor", "twin_critic"]


# Below this many elements the three-op form wins: per-op dispatch, not arithmetic, is the cost.
_RATIONAL_MISH_MIN_NUMEL = 4096
_EXP_CLAMP = 20.0  # tanh(softplus(x)) is 1.0f from x ~ 9 on; clamping e^x here keeps n finite


def _mish_rational(x: torch.Tensor) -> torch.Tensor:
    """``x * tanh(softplus(x))`` as ``x * n / (n + 2)`` with ``n = e^x (e^x + 2)``: since
    ``tanh(log(1 + u)) = ((1 + u)^2 - 1) / ((1 + u)^2 + 1)``, the same function with no
    log1p, which is what makes softplus slow on CPU (~45 of its ~50 us at 128x256, one
    thread: ATen's log1p is not vectorised). No cancellation anywhere (n ~ 2 e^x for very
    negative x), relative error ~2.5e-7 against float64 (the composed form: ~1.8e-7)."""
    u = torch.exp(torch.clamp(x, max=_EXP_CLAMP))
    n = (u + 2.0).mul_(u)
    return n.div_(n + 2.0).mul_(x)


def mish(x: torch.Tensor) -> torch.Tensor:
    """Mish activation ``x * tanh(softplus(x))`` (Misra, 2020), elementwise.

    Matches ``F.mish`` to ~1e-7 relative, no overflow (softplus is linear
    above its threshold and tanh saturates). Composed from primitives because
    the fused ``F.mish`` kernel on the CPU builds we profiled (torch 2.13,
    2 threads, 128x256, forward+backward) took ~630 us vs ~200 us for this
    form; the rational form under autograd and a custom autograd.Function were
    both slower with gradients (~470 us / ~340 us; a Function with the
    derivative saved in forward still lost once inside the actor's graph).
    Without gradients (target actor, acting) and on large inputs, the rational
    form (``_mish_rational``) is faster, 48 vs 76 us at 128x256; there the
    two agree to ~2.5e-7 relative, so the no-grad path takes it. See
    benchmarks/profile_update.py.
    """
    if x.numel() >= _RATIONAL_MISH_MIN_NUMEL and not (x.requires_grad and torch.is_grad_enabled()):
        return _mish_rational(x)
    return x * torch.tanh(F.softplus(x))


class Mish(nn.Module):
    """Module wrapper around :func:`mish` so it can sit in ``nn.Sequential``."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return mish(x)


def mlp(
    in_dim: int,
    hidden: Sequence[int],
    out_dim: int,
    activation: type[nn.Module] = nn.ReLU,
    output_activation: type[nn.Module] | None = None,
    layer_norm: bool = False,
) -> nn.Sequential:
    """Fully connected stack ``in_dim -> hidden[0] -> ... -> out_dim``.

    ``activation`` follows every hidden layer (after a LayerNorm with ``layer_norm``); ``output_activation``
    (if any) follows the last one. ``len(hidden) + 1`` Linear layers in total.
    """
    if in_dim <= 0 or out_dim <= 0 or any(h <= 0 for h in hidden):
        raise ValueError(
            f"mlp: all sizes must be positive, got in_dim={in_dim}, hidden={tuple(hidden)}, out_dim={out_dim}"
        )
    layers: list[nn.Module] = []
    prev = in_dim
    for h in hidden:
        layers += [nn.Linear(prev, h), *([nn.LayerNorm(h)] if layer_norm else []), activation()]
        prev = h
    layers.append(nn.Linear(prev, out_dim))
    if output_activation is not None:
        layers.append(output_activation())
    return nn.Sequential(*layers)


class MLPActor(nn.Module):
    """Deterministic MLP policy ``mu(s)``: ``(B, obs_dim) -> (B, act_dim)`` in [-1, 1]."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (256, 256)) -> None:
        super().__init__()
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.net = mlp(obs_dim, hidden, act_dim, nn.ReLU, nn.Tanh)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)


class TwinCritic(nn.Module):
    """Two independent Q-networks ``Q_i(s, a)``, each a 3-layer ReLU MLP.

    ``forward(obs (B, obs_dim), act (B, act_dim)) -> (q1 (B,), q2 (B,))``.
    With ``twin=False`` (DDPG) the second network is never built and ``q2`` is
    ``None``, so no parameters, optimiser state or compute are spent on it.
    ``layer_norm``: a LayerNorm before every hidden activation (RLPD, Ball et al. 2023: it bounds how far
    the critic extrapolates to actions no transition shows).
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (256, 256),
        twin: bool = True,
        layer_norm: bool = False,
    ) -> None:
        super().__init__()
        self.twin = twin
        self.q1_net = mlp(obs_dim + act_dim, hidden, 1, layer_norm=layer_norm)
        self.q2_net = mlp(obs_dim + act_dim, hidden, 1, layer_norm=layer_norm) if twin else None

    def q1(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """First critic only, shape (B,): the one the actor ascends (TD3 eq. 30)."""
        return self.q1_net(torch.cat((obs, act), dim=-1)).squeeze(-1)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        sa = torch.cat((obs, act), dim=-1)
        q1 = self.q1_net(sa).squeeze(-1)
        q2 = self.q2_net(sa).squeeze(-1) if self.q2_net is not None else None
        return q1, q2


class SetCritic(nn.Module):
    """Twin Q-networks that pool over the UAVs (deep sets, Zaheer et al. 2017; the mean-field critics of
    multi-agent RL): ``Q(s, a) = rho(mean_k phi(s_k, a_k), s_g)``.

    ``uav_index (K, d) int`` picks UAV k's features ``s_k`` out of the flat state and ``global_index (G,) int`` the
    rest (``swarm_env.simulator.state_layout``); the action is K blocks of ``act_dim // K`` channels, UAV k's
    ``a_k``.  ``angle_channels`` (one UAV's channels, 1 where the channel is an angle ``pi a``) enter ``phi`` as
    ``cos, sin``: the array factor at a receiver is a sum over the UAVs of such phasors, which one pooled ``phi``
    carries exactly, where an MLP on the concatenated ``(s, a)`` must find every pair's interaction itself.
    Renaming the UAVs (their features and actions together) leaves Q unchanged.  The interface is
    :class:`TwinCritic`'s: ``forward(obs (B, obs_dim), act (B, act_dim)) -> (q1 (B,), q2 (B,) or None)``, ``q1``.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        uav_index,
        global_index,
        angle_channels: Sequence[float] = (),
        hidden: Sequence[int] = (256, 256),
        width: int = 128,
        twin: bool = True,
        layer_norm: bool = False,
    ) -> None:
        super().__init__()
        uav = torch.as_tensor(uav_index, dtype=torch.long)
        glob = torch.as_tensor(global_index, dtype=torch.long).reshape(-1)
        if uav.ndim != 2 or uav.shape[0] < 1:
            raise ValueError(f"SetCritic: uav_index must be (K, d) with K >= 1, got shape {tuple(uav.shape)}")
        used = torch.cat((uav.reshape(-1), glob))
        if used.numel() and (used.min() < 0 or used.max() >= obs_dim):
            raise ValueError(f"SetCritic: uav_index and global_index must lie in [0, obs_dim={obs_dim})")
        k = uav.shape[0]
        if act_dim % k:
            raise ValueError(f"SetCritic: act_dim={act_dim} must be K={k} blocks of one UAV's channels")
        channels = act_dim // k
        angles = torch.zeros(channels, dtype=torch.bool)
        if len(angle_channels):
            tiled = [bool(angle_channels[i % len(angle_channels)]) for i in range(channels)]
            angles = torch.as_tensor(tiled, dtype=torch.bool)
        self.register_buffer("uav_index", uav, persistent=False)
        self.register_buffer("global_index", glob, persistent=False)
        self.register_buffer("angles", angles, persistent=False)
        self.num_uavs, self.channels, self.twin = k, channels, twin
        token = uav.shape[1] + channels + int(angles.sum())  # an angle channel enters as cos and sin
        self.towers = nn.ModuleList(
            nn.ModuleDict(
                {
                    "phi": mlp(token, (width,), width, layer_norm=layer_norm),
                    "rho": mlp(width + glob.numel(), hidden, 1, layer_norm=layer_norm),
                }
            )
            for _ in range(2 if twin else 1)
        )

    def _inputs(self, obs: torch.Tensor, act: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        a = act.reshape(act.shape[0], self.num_uavs, self.channels)
        turn = torch.pi * a[..., self.angles]
        plain = a[..., ~self.angles]
        tokens = torch.cat((obs[:, self.uav_index], plain, torch.cos(turn), torch.sin(turn)), dim=-1)
        return tokens, obs[:, self.global_index]

    @staticmethod
    def _q(tower: nn.ModuleDict, tokens: torch.Tensor, glob: torch.Tensor) -> torch.Tensor:
        pooled = F.relu(tower["phi"](tokens)).mean(dim=1)
        return tower["rho"](torch.cat((pooled, glob), dim=-1)).squeeze(-1)

    def q1(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """First critic only, shape (B,)."""
        return self._q(self.towers[0], *self._inputs(obs, act))

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        tokens, glob = self._inputs(obs, act)
        q1 = self._q(self.towers[0], tokens, glob)
        return q1, (self._q(self.towers[1], tokens, glob) if self.twin else None)


def twin_critic(
    arch: str,
    obs_dim: int,
    act_dim: int,
    hidden: Sequence[int],
    twin: bool,
    layer_norm: bool,
    layout=None,
    angle_channels: Sequence[float] = (),
) -> nn.Module:
    """The TD3-family critic ``arch`` names: ``'mlp'`` (:class:`TwinCritic`) or ``'set'`` (:class:`SetCritic`,
    which needs ``layout = (uav_index, global_index)`` of the flat state)."""
    if arch == "mlp":
        return TwinCritic(obs_dim, act_dim, hidden, twin=twin, layer_norm=layer_norm)
    if arch == "set":
        if layout is None:
            raise ValueError(
                "critic_arch='set' needs the state's UAV layout (uav_index, global_index): "
                "swarm_env.simulator.state_layout, passed as critic_layout"
            )
        uav_index, global_index = layout
        return SetCritic(
            obs_dim, act_dim, uav_index, global_index, angle_channels, hidden, twin=twin, layer_norm=layer_norm
        )
    raise ValueError(f"critic_arch must be 'mlp' or 'set', got {arch!r}")


class TransformerActor(nn.Module):
    """Transformer-encoder policy with one token per UAV.

    Observation layout (must match the environment's flattening)::

        obs = [uav_0 (token_dim) | uav_1 | ... | uav_{N-1} | global (global_dim)]

    with ``N = num_tokens`` and ``obs_dim = N * token_dim + global_dim``. Each
    token is its UAV slice with the global features appended, embedded to
    ``d_model``, passed through a ``num_layers`` encoder with ``nhead`` heads,
    and decoded to ``act_dim // N`` actions; the per-token slices are
    concatenated in UAV order, so ``action[k*m:(k+1)*m]`` belongs to UAV k.
    No positional encoding is used on purpose: tokens carry their own
    coordinates, and omitting it keeps the policy permutation-equivariant
    over UAVs. Dropout defaults to 0 so the target actor is deterministic.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        num_tokens: int,
        token_dim: int,
        global_dim: int,
        d_model: int = 64,
        nhead: int = 2,
        num_layers: int = 2,
        dim_feedforward: int = 128,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        if num_tokens <= 0 or token_dim <= 0 or global_dim < 0:
            raise ValueError(
                f"TransformerActor: need num_tokens>0, token_dim>0, global_dim>=0; "
                f"got num_tokens={num_tokens}, token_dim={token_dim}, global_dim={global_dim}"
            )
        if obs_dim != num_tokens * token_dim + global_dim:
            raise ValueError(
                f"TransformerActor: obs_dim={obs_dim} must equal num_tokens*token_dim+global_dim "
                f"= {num_tokens}*{token_dim}+{global_dim} = {num_tokens * token_dim + global_dim}"
            )
        if act_dim % num_tokens != 0:
            raise ValueError(f"TransformerActor: act_dim={act_dim} must be divisible by num_tokens={num_tokens}")
        if d_model % nhead != 0:
            raise ValueError(f"TransformerActor: d_model={d_model} must be divisible by nhead={nhead}")
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.num_tokens, self.token_dim, self.global_dim = num_tokens, token_dim, global_dim
        self.embed = nn.Linear(token_dim + global_dim, d_model)
        layer = nn.TransformerEncoderLayer(d_model, nhead, dim_feedforward, dropout, batch_first=True, norm_first=True)
        # enable_nested_tensor only matters for padding masks, which we never use.
        self.encoder = nn.TransformerEncoder(layer, num_layers, enable_nested_tensor=False)
        self.head = nn.Linear(d_model, act_dim // num_tokens)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        b, n = obs.shape[0], self.num_tokens
        tokens = obs[:, : n * self.token_dim].reshape(b, n, self.token_dim)
        glob = obs[:, n * self.token_dim :].unsqueeze(1).expand(b, n, self.global_dim)
        h = self.encoder(self.embed(torch.cat((tokens, glob), dim=-1)))
        return torch.tanh(self.head(h)).reshape(b, self.act_dim)
