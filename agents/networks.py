"""Actor and critic networks shared by the TD3-family learners.

All modules take float32 observations of shape ``(B, obs_dim)`` and, where
relevant, actions of shape ``(B, act_dim)`` in the normalised box ``[-1, 1]``.
Rescaling to physical units is the environment wrapper's job, so nothing here
knows about UAVs beyond the token split of :class:`TransformerActor`.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["mish", "Mish", "mlp", "MLPActor", "TwinCritic", "TransformerActor"]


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
