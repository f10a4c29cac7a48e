"""Conditional diffusion (DDPM reverse-process) actor for GDMTD3.

Implements Section V-C of the paper: a noise-prediction network
``eps_theta(x_t, t, s)`` (Fig. 3) and the reverse chain of Algorithm 1,
run with the reparameterisation trick so that ``dQ/dtheta`` flows through
every denoising step. There is no forward (noising) process at training
time: the chain is trained only by the critic, exactly like a TD3 actor.

Indexing: steps are ``t = 1..T``; arrays of length ``T`` store step ``t`` at
index ``t - 1``; ``abar_0 = 1`` by convention.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from agents.networks import Mish, mish

__all__ = [
    "OUTPUTS",
    "SCHEDULES",
    "TANH_X0_BOUND",
    "make_beta_schedule",
    "diffusion_coefficients",
    "SinusoidalTimeEmbedding",
    "NoisePredictor",
    "DiffusionActor",
]

SCHEDULES = ("vp", "linear", "cosine")
#: How the actor's chain meets the action bounds: ``"clamp"`` (the paper's: every ``x0`` estimate and the output
#: clamped to them, where every gradient is zero) or ``"tanh"`` (the chain in tanh's pre-image, the output squashed).
OUTPUTS = ("clamp", "tanh")
#: ``output="tanh"``: the bound on the chain's ``x0`` estimate in the pre-image (tanh(3) = 0.995).
TANH_X0_BOUND = 3.0


def make_beta_schedule(name: str, T: int, beta_min: float = 0.1, beta_max: float = 10.0) -> np.ndarray:
    """Noise variances ``beta_t`` for ``t = 1..T``, float64 array of shape (T,).

    * ``"vp"``: paper eq. (32), the discretised variance-preserving SDE
      ``beta_t = 1 - exp(-beta_min/T - (2t-1)/(2T^2) (beta_max - beta_min))``.
    * ``"linear"``: DDPM's ``linspace(1e-4, 2e-2)`` defined for T=1000,
      scaled by ``1000/T`` as in Nichol & Dhariwal so the total noise is
      independent of T -- but that scale is capped at ``0.999/2e-2`` so that
      ``beta_T <= 0.999``. Without the cap every T < 50 would push most
      betas past 1 and need clipping, collapsing ``abar_t`` to ~1e-9 and
      leaving the schedule no longer linear. For T >= 50 it is exactly the
      Nichol & Dhariwal schedule. ``beta_min``/``beta_max`` are ignored.
    * ``"cosine"``: Nichol & Dhariwal (2021), ``s = 0.008``, betas clipped at
      0.999. ``beta_min``/``beta_max`` are ignored.
    """
    if not isinstance(T, (int, np.integer)) or isinstance(T, bool) or T < 1:
        raise ValueError(f"denoising_steps (T) must be an integer >= 1, got {T!r}")
    if name == "vp":
        if not 0.0 <= beta_min <= beta_max:
            raise ValueError(f"need 0 <= beta_min <= beta_max, got beta_min={beta_min}, beta_max={beta_max}")
        t = np.arange(1, T + 1, dtype=np.float64)
        return 1.0 - np.exp(-beta_min / T - (2.0 * t - 1.0) / (2.0 * T**2) * (beta_max - beta_min))
    if name == "linear":
        scale = min(1000.0 / T, 0.999 / 2e-2)
        return np.linspace(scale * 1e-4, scale * 2e-2, T, dtype=np.float64)
    if name == "cosine":
        s = 0.008
        steps = np.arange(T + 1, dtype=np.float64) / T
        f = np.cos((steps + s) / (1.0 + s) * math.pi / 2.0) ** 2
        abar = f / f[0]
        return np.minimum(1.0 - abar[1:] / abar[:-1], 0.999)
    raise ValueError(f"schedule must be one of {SCHEDULES}, got {name!r}")


def diffusion_coefficients(betas: np.ndarray) -> dict[str, np.ndarray]:
    """Derived DDPM quantities, each float64 of shape (T,), index ``t-1``.

    ``alphas = 1 - beta``, ``alpha_bars = prod_{k<=t} alpha_k``,
    ``alpha_bars_prev = abar_{t-1}`` (with ``abar_0 = 1``) and the posterior
    variance ``posterior_variances = (1 - abar_{t-1}) / (1 - abar_t) * beta_t``
    (paper eq. 37), which is exactly 0 at ``t = 1``.
    """
    betas = np.asarray(betas, dtype=np.float64)
    if betas.ndim != 1 or not np.all((betas > 0) & (betas < 1)):
        raise ValueError(f"betas must be a 1-D array in (0, 1), got {betas!r}")
    alphas = 1.0 - betas
    alpha_bars = np.cumprod(alphas)
    alpha_bars_prev = np.concatenate(([1.0], alpha_bars[:-1]))
    posterior_variances = (1.0 - alpha_bars_prev) / (1.0 - alpha_bars) * betas
    return {
        "betas": betas,
        "alphas": alphas,
        "alpha_bars": alpha_bars,
        "alpha_bars_prev": alpha_bars_prev,
        "posterior_variances": posterior_variances,
    }


class SinusoidalTimeEmbedding(nn.Module):
    """Transformer-style sinusoidal embedding of the step index: (N,) -> (N, dim)."""

    def __init__(self, dim: int = 16) -> None:
        super().__init__()
        if dim % 2:
            raise ValueError(f"time embedding dim must be even, got {dim}")
        half = dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32) / max(half - 1, 1))
        self.register_buffer("freqs", freqs, persistent=False)

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        arg = t.to(self.freqs.dtype)[:, None] * self.freqs[None, :]
        return torch.cat((arg.sin(), arg.cos()), dim=-1)


class NoisePredictor(nn.Module):
    """``eps_theta(x_t, t, s)`` with the layer sizes of the paper's Fig. 3.

    time:  sinusoidal(16) -> Linear 32 -> Mish -> Linear 16
    state: Linear 256 -> Mish -> Linear 256 -> Mish
    mid:   [x_t | time | state] -> Linear 256 -> Mish -> Linear 256 -> Mish -> Linear act_dim

    The sampler calls :meth:`condition` once per chain and :meth:`step` once
    per denoising step; ``forward`` is the plain one-shot composition of the
    two, kept for clarity and testing.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: int = 256, time_dim: int = 16) -> None:
        super().__init__()
        self.act_dim, self.time_dim = act_dim, time_dim
        self.time_emb = SinusoidalTimeEmbedding(time_dim)
        self.time_mlp = nn.Sequential(nn.Linear(time_dim, 2 * time_dim), Mish(), nn.Linear(2 * time_dim, time_dim))
        self.state_mlp = nn.Sequential(nn.Linear(obs_dim, hidden), Mish(), nn.Linear(hidden, hidden), Mish())
        self.mid_in = nn.Linear(act_dim + time_dim + hidden, hidden)
        self.mid = nn.Sequential(Mish(), nn.Linear(hidden, hidden), Mish(), nn.Linear(hidden, act_dim))
        self._step_embedding: dict[tuple[int, torch.device], torch.Tensor] = {}

    def condition(self, obs: torch.Tensor, T: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Step-independent parts of ``mid_in``'s pre-activation.

        Returns ``(state_part (B, hidden), time_part (T, hidden), w_x (hidden, act_dim))``
        where ``time_part[t-1]`` is the contribution of step t and ``w_x`` the
        x_t block of ``mid_in.weight``. The state and time
        branches do not depend on x_t, so computing them once per chain (not
        once per step) and splitting ``mid_in``'s weight column-wise gives the
        same function as concatenating the inputs, with ~T-fold less work.
        The weight is cut by one ``split`` rather than three slices: each slice's
        backward zero-fills a full (hidden, act_dim + time_dim + hidden) gradient and
        the three are then summed, where split's backward is one concatenation of
        the same values (bit-identical gradients, fewer backward ops).
        """
        a, td = self.act_dim, self.time_dim
        w_x, w_t, w_s = torch.split(self.mid_in.weight, (a, td, self.mid_in.in_features - a - td), dim=1)
        key = (T, obs.device)
        if key not in self._step_embedding:  # sinusoids of the fixed steps 1..T: parameter-free, computed once
            # Made outside inference mode (the first call may be act()'s): a later update saves it for backward.
            with torch.inference_mode(False), torch.no_grad():
                self._step_embedding[key] = self.time_emb(torch.arange(1, T + 1, device=obs.device))
        time_feat = self.time_mlp(self._step_embedding[key])
        state_feat = self.state_mlp(obs)
        time_part = F.linear(time_feat, w_t)
        state_part = F.linear(state_feat, w_s, self.mid_in.bias)
        return state_part, time_part, w_x

    def step(self, x_t: torch.Tensor, cond_t: torch.Tensor, w_x: torch.Tensor) -> torch.Tensor:
        """Predicted noise (B, act_dim) for one step, given ``cond_t = state_part + time_part[t-1]``
        (:meth:`condition`'s outputs): ``mid(x_t w_x^T + cond_t)``, the add fused into the matmul.
        ``mid`` (Mish, Linear, Mish, Linear) is applied op by op, the same ops without four
        module calls per step: acting on one state is dispatch-bound. (So hooks on ``mid``'s
        layers do not see the sampler's calls.)"""
        lin1, lin2 = self.mid[1], self.mid[3]
        h = mish(torch.addmm(cond_t, x_t, w_x.t()))
        return F.linear(mish(F.linear(h, lin1.weight, lin1.bias)), lin2.weight, lin2.bias)

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """Reference composition: ``x_t (B, act_dim)``, ``t (B,)`` ints in 1..T, ``obs (B, obs_dim)``."""
        feats = torch.cat((x_t, self.time_mlp(self.time_emb(t)), self.state_mlp(obs)), dim=-1)
        return self.mid(self.mid_in(feats))


def _refresh_bounds_after_load(module: "DiffusionActor", _incompatible_keys: object) -> None:
    module._refresh_bounds()


class DiffusionActor(nn.Module):
    """Policy ``a = x_0`` produced by T reverse DDPM steps conditioned on the state.

    ``forward(obs (B, obs_dim), generator=None) -> action (B, act_dim)`` in
    ``[action_low, action_high]``. Stochastic: pass a ``torch.Generator`` (on
    obs's device) for reproducible samples. Fully differentiable w.r.t. the
    parameters via reparameterisation; gradients stop only where ``x0_hat``
    or the output hit the action bounds (clamp).  ``output="tanh"`` squashes
    the chain's output into the bounds instead (:data:`OUTPUTS`), so a
    saturated action still has a gradient.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        denoising_steps: int = 4,
        schedule: str = "vp",
        beta_min: float = 0.1,
        beta_max: float = 10.0,
        action_low: float | Sequence[float] = -1.0,
        action_high: float | Sequence[float] = 1.0,
        hidden: int = 256,
        output: str = "clamp",
    ) -> None:
        super().__init__()
        if schedule not in SCHEDULES:
            raise ValueError(f"schedule must be one of {SCHEDULES}, got {schedule!r}")
        if output not in OUTPUTS:
            raise ValueError(f"output must be one of {OUTPUTS}, got {output!r}")
        self.output = output
        T = denoising_steps
        if not isinstance(T, (int, np.integer)) or isinstance(T, bool) or T < 1:
            raise ValueError(f"denoising_steps must be an integer >= 1, got {T!r}")
        low = torch.as_tensor(action_low, dtype=torch.float32).expand(act_dim).clone()
        high = torch.as_tensor(action_high, dtype=torch.float32).expand(act_dim).clone()
        if not torch.all(low < high):
            raise ValueError(f"need action_low < action_high, got {action_low!r}, {action_high!r}")
        self.obs_dim, self.act_dim, self.T, self.schedule = obs_dim, act_dim, int(T), schedule
        self.register_buffer("action_low", low)
        self.register_buffer("action_high", high)

        c = diffusion_coefficients(make_beta_schedule(schedule, self.T, beta_min, beta_max))
        for k, v in c.items():
            self.register_buffer(k, torch.as_tensor(v, dtype=torch.float32))
        # The per-step coefficients are batch-independent scalars; keeping
        # them as Python floats (computed in float64) avoids a tensor index
        # and broadcast per step in the hot loop.
        abar, abar_prev, beta, alpha = c["alpha_bars"], c["alpha_bars_prev"], c["betas"], c["alphas"]
        self._sqrt_recip_abar = (1.0 / np.sqrt(abar)).tolist()
        self._sqrt_recipm1_abar = np.sqrt(1.0 / abar - 1.0).tolist()  # sqrt(1-abar)/sqrt(abar)
        self._coef_x0 = (np.sqrt(abar_prev) * beta / (1.0 - abar)).tolist()  # eq. (39)
        self._coef_xt = (np.sqrt(alpha) * (1.0 - abar_prev) / (1.0 - abar)).tolist()
        self._post_std = np.sqrt(c["posterior_variances"]).tolist()

        self.eps_net = NoisePredictor(obs_dim, act_dim, hidden=hidden)
        self._refresh_bounds()
        # Bounds are buffers, so a loaded state dict may replace them: re-derive the scalar form
        # (a module-level hook, not a lambda, so the actor still pickles).
        self.register_load_state_dict_post_hook(_refresh_bounds_after_load)

    def _refresh_bounds(self) -> None:
        """``(low, high)`` as Python floats when every dimension shares them (the usual [-1, 1]),
        else the buffers. A scalar clamp is the same function, cheaper forward and backward
        (no broadcast tensor compare), and the sampler clamps 2 T times per chain."""
        low, high = self.action_low, self.action_high
        uniform = bool(torch.all(low == low[0])) and bool(torch.all(high == high[0]))
        self._clamp_bounds = (float(low[0]), float(high[0])) if uniform else (low, high)

    def forward(self, obs: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        if self.output == "tanh":
            # The chain runs in the squashed action's pre-image, its x0 estimate bounded at +-TANH_X0_BOUND (the
            # bound keeps the chain stable; tanh there is 0.995 of the way), and the bounds are reached through
            # tanh: the gradient fades near them instead of vanishing at them.
            u = self._chain(obs, generator, -TANH_X0_BOUND, TANH_X0_BOUND)
            return self.action_low + (self.action_high - self.action_low) * (torch.tanh(u) + 1.0) / 2.0
        lo, hi = self._clamp_bounds
        return torch.clamp(self._chain(obs, generator, lo, hi), lo, hi)

    def _chain(self, obs: torch.Tensor, generator: torch.Generator | None, lo, hi) -> torch.Tensor:
        """The reverse chain's ``x_0`` (B, act_dim), every step's ``x0`` estimate clamped to ``[lo, hi]``."""
        b = obs.shape[0]
        state_part, time_part, w_x = self.eps_net.condition(obs, self.T)
        # Every step's condition in one broadcast add; unbind gives one backward node for all T.
        conds = (state_part.unsqueeze(0) + time_part.unsqueeze(1)).unbind(0)
        x = torch.randn(b, self.act_dim, generator=generator, device=obs.device, dtype=obs.dtype)
        # The chain's scalar affine updates as a * u + c * v in one op (torch.add's alpha) rather
        # than two multiplies and an add: the sampler is dispatch-bound on small tensors (one state
        # when acting), so fewer ops is faster forward and backward; the values are the same up to
        # rounding.
        for i in reversed(range(self.T)):  # i = t - 1
            eps = self.eps_net.step(x, conds[i], w_x)
            x0_hat = torch.clamp(
                torch.add(x * self._sqrt_recip_abar[i], eps, alpha=-self._sqrt_recipm1_abar[i]), lo, hi
            )
            mean = torch.add(x * self._coef_xt[i], x0_hat, alpha=self._coef_x0[i])  # eq. (39)
            if i > 0:
                # DDPM posterior std sqrt(beta_tilde_t); eq. (41)'s (beta_tilde/2)^2 is a misprint.
                z = torch.randn(b, self.act_dim, generator=generator, device=obs.device, dtype=obs.dtype)
                x = torch.add(mean, z, alpha=self._post_std[i])
            else:
                x = mean  # t = 1: beta_tilde_1 = 0, and mean == x0_hat exactly.
        return x
