"""PPO with clipped surrogate, GAE and running observation normalisation (Schulman et al., 2017).

Follows CleanRL's ``ppo_continuous_action.py``: a Gaussian policy with a
state-independent log-std, separate Tanh MLPs for policy and value with
orthogonal init, per-minibatch advantage normalisation, and global
grad-norm clipping. Differences, each for a reason:

* The env gets ``clip(a, -1, 1)`` but the stored action and its log-prob are
  those of the *unclipped* Gaussian sample, so the importance ratio is exact.
* Time-limit truncation bootstraps from ``V(final next_obs)``; termination
  does not bootstrap. Every transition stores ``V(next_obs)`` so this holds
  whatever autoreset convention the vector env uses (see :func:`compute_gae`).
* PPO implements the :class:`agents.base.Agent` protocol itself:
  :meth:`PPO.observe` stores a transition (or a batch from N parallel envs)
  and runs the update when the rollout of ``rollout_steps`` per env is full.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from agents.base import MeanMetrics
from agents.checkpoint import atomic_save, load_checkpoint, load_optimizer_state
from agents.networks import mlp

__all__ = ["PPOConfig", "PPO", "RunningMeanStd", "compute_gae"]


@dataclass(frozen=True)
class PPOConfig:
    """Hyper-parameters. ``rollout_steps`` is per environment: one update
    consumes ``rollout_steps * N`` transitions from N parallel envs."""

    gamma: float = 0.90
    gae_lambda: float = 0.95
    clip_coef: float = 0.2
    lr: float = 3e-4
    rollout_steps: int = 2048
    minibatch_size: int = 128
    update_epochs: int = 10
    entropy_coef: float = 0.0
    value_coef: float = 0.5
    max_grad_norm: float = 0.5
    actor_hidden: tuple[int, ...] = (256, 256)
    critic_hidden: tuple[int, ...] = (256, 256)
    init_log_std: float = 0.0
    normalize_obs: bool = True
    obs_clip: float = 10.0  # normalised observations are clipped to +-obs_clip (as gymnasium's wrapper)
    normalize_advantages: bool = True

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> ValueError:
            return ValueError(f"PPOConfig.{name}={getattr(self, name)!r}: {why}")

        for name in ("gamma", "gae_lambda"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise bad(name, "must be in [0, 1]")
        for name in ("clip_coef", "lr", "max_grad_norm", "obs_clip"):
            if not getattr(self, name) > 0.0:
                raise bad(name, "must be > 0")
        for name in ("entropy_coef", "value_coef"):
            if not getattr(self, name) >= 0.0:
                raise bad(name, "must be >= 0")
        if not math.isfinite(self.init_log_std):
            raise bad("init_log_std", "must be finite")
        for name in ("rollout_steps", "minibatch_size", "update_epochs"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise bad(name, "must be an integer >= 1")
        for name in ("normalize_obs", "normalize_advantages"):
            if not isinstance(getattr(self, name), bool):
                raise bad(name, "must be a bool")
        for name in ("actor_hidden", "critic_hidden"):
            v = getattr(self, name)
            if len(v) == 0 or any(not isinstance(h, int) or h < 1 for h in v):
                raise bad(name, "must be a non-empty tuple of positive ints")
            object.__setattr__(self, name, tuple(v))  # lists from YAML/JSON become tuples


# ------------------------------------------------------------------ helpers
class RunningMeanStd:
    """Running mean/variance over batches (Chan et al. parallel update), float64, shape ``(dim,)``."""

    def __init__(self, dim: int, epsilon: float = 1e-4) -> None:
        self.mean = np.zeros(dim, dtype=np.float64)
        self.var = np.ones(dim, dtype=np.float64)
        self.count = epsilon  # tiny pseudo-count so the first batch dominates immediately

    def update(self, x: np.ndarray) -> None:
        """Fold in a batch ``x`` of shape ``(B, dim)``."""
        b_mean, b_var, b = x.mean(0), x.var(0), x.shape[0]
        delta, tot = b_mean - self.mean, self.count + b
        self.mean = self.mean + delta * b / tot
        self.var = (self.var * self.count + b_var * b + delta**2 * self.count * b / tot) / tot
        self.count = tot

    def normalize(self, x: np.ndarray, clip: float) -> np.ndarray:
        return np.clip((x - self.mean) / np.sqrt(self.var + 1e-8), -clip, clip).astype(np.float32)

    def state_dict(self) -> dict[str, Any]:
        return {"mean": self.mean.copy(), "var": self.var.copy(), "count": float(self.count)}

    def load_state_dict(self, sd: Mapping[str, Any]) -> None:
        self.mean, self.var = np.array(sd["mean"], np.float64), np.array(sd["var"], np.float64)
        self.count = float(sd["count"])


def compute_gae(
    rewards: np.ndarray,
    values: np.ndarray,
    next_values: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
    gamma: float,
    lam: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimation over a ``(T, N)`` rollout.

    ``values[t] = V(obs_t)`` and ``next_values[t] = V(next_obs_t)``, where
    ``next_obs_t`` is the true successor of step t (the final observation on
    a terminated/truncated step, never the reset one)::

        delta_t = r_t + gamma (1 - terminated_t) next_values[t] - values[t]
        A_t     = delta_t + gamma lam (1 - (terminated_t | truncated_t)) A_{t+1}

    so a truncated step bootstraps from its final observation's value but the
    advantage recursion still stops at the episode boundary, and the last
    step of the rollout bootstraps from ``next_values[T-1]``. Returns
    ``(advantages, returns = advantages + values)``, both ``(T, N)`` float32.
    """
    term = terminated.astype(np.float64)
    not_done = 1.0 - np.maximum(term, truncated.astype(np.float64))
    deltas = rewards + gamma * (1.0 - term) * next_values - values
    adv = np.zeros(rewards.shape, dtype=np.float64)
    last = np.zeros(rewards.shape[1:], dtype=np.float64)
    for t in reversed(range(rewards.shape[0])):
        last = deltas[t] + gamma * lam * not_done[t] * last
        adv[t] = last
    return adv.astype(np.float32), (adv + values).astype(np.float32)


def _layer_init(layer: nn.Module, std: float) -> None:
    if isinstance(layer, nn.Linear):
        nn.init.orthogonal_(layer.weight, std)
        nn.init.zeros_(layer.bias)


def _tanh_mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, out_std: float) -> nn.Sequential:
    """Tanh MLP with orthogonal init (sqrt(2) hidden gain, ``out_std`` on the head), as in CleanRL."""
    net = mlp(in_dim, hidden, out_dim, nn.Tanh)
    for layer in net:
        _layer_init(layer, math.sqrt(2.0))
    _layer_init(net[-1], out_std)
    return net


class _Rollout:
    """Preallocated ``(rollout_steps, N, ...)`` float32 arrays for one rollout."""

    FIELDS = ("obs", "action", "logp", "reward", "value", "next_value", "terminated", "truncated")

    def __init__(self, steps: int, n_envs: int, obs_dim: int, act_dim: int) -> None:
        self.steps, self.n_envs = steps, n_envs
        self.obs = np.zeros((steps, n_envs, obs_dim), np.float32)  # normalised, as the policy saw it
        self.action = np.zeros((steps, n_envs, act_dim), np.float32)  # unclipped Gaussian sample
        for k in self.FIELDS[2:]:
            setattr(self, k, np.zeros((steps, n_envs), np.float32))
        self.t = 0  # next row to write

    def state_dict(self) -> dict[str, Any]:
        return {"t": self.t, **{k: getattr(self, k).copy() for k in self.FIELDS}}

    def load_state_dict(self, sd: Mapping[str, Any]) -> None:
        for k in self.FIELDS:
            getattr(self, k)[...] = sd[k]
        self.t = int(sd["t"])


# ------------------------------------------------------------------ agent
class PPO:
    """On-policy agent; implements :class:`agents.base.Agent`.

    Usage: ``a = ppo.act(obs, explore=True)``, step the env(s) with ``a``,
    then ``ppo.observe(obs, a, reward, next_obs, terminated, truncated)``
    with the same ``obs`` and ``a``. Shapes: single env ``obs (obs_dim,)``,
    scalars for the rest; N envs ``obs (N, obs_dim)``, ``action (N, act_dim)``,
    ``reward/terminated/truncated (N,)``. N is fixed by the first observe.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: PPOConfig | None = None,
        seed: int = 0,
        device: str | torch.device = "cpu",
    ) -> None:
        self.cfg = config if config is not None else PPOConfig()
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.device = torch.device(device)
        with torch.random.fork_rng(devices=[]):  # seeded init without touching the global RNG
            torch.manual_seed(seed)
            self.actor_mean = _tanh_mlp(obs_dim, self.cfg.actor_hidden, act_dim, 0.01).to(self.device)
            self.critic = _tanh_mlp(obs_dim, self.cfg.critic_hidden, 1, 1.0).to(self.device)
        self.actor_logstd = nn.Parameter(torch.full((act_dim,), self.cfg.init_log_std, device=self.device))
        self._params = [*self.actor_mean.parameters(), self.actor_logstd, *self.critic.parameters()]
        self.opt = torch.optim.Adam(self._params, lr=self.cfg.lr, eps=1e-5)
        self.obs_rms = RunningMeanStd(obs_dim)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)  # action noise
        self.rng = np.random.default_rng(seed)  # minibatch shuffling
        self.rollout: _Rollout | None = None  # allocated on the first observe, when N is known
        self._last_act: tuple[np.ndarray, np.ndarray] | None = None  # (raw obs, unclipped sample)
        self.num_updates = 0  # gradient (minibatch) steps
        self.num_iterations = 0  # completed rollouts
        self.env_steps = 0

    # ------------------------------------------------------------------ acting
    def _normalize(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32).reshape(-1, self.obs_dim)
        return self.obs_rms.normalize(obs, self.cfg.obs_clip) if self.cfg.normalize_obs else obs

    def _dist(self, obs_n: torch.Tensor) -> torch.distributions.Normal:
        mean = self.actor_mean(obs_n)
        return torch.distributions.Normal(mean, self.actor_logstd.exp().expand_as(mean))

    def act(self, obs: np.ndarray, explore: bool) -> np.ndarray:
        """``clip(sample, -1, 1)`` if ``explore`` else ``clip(mean, -1, 1)``;
        ``(obs_dim,) -> (act_dim,)`` or ``(N, obs_dim) -> (N, act_dim)``."""
        single = np.ndim(obs) == 1
        with torch.inference_mode():
            o = torch.as_tensor(self._normalize(obs), device=self.device)
            mean = self.actor_mean(o)
            if explore:
                noise = torch.randn(mean.shape, generator=self.generator, device=self.device)
                raw = (mean + self.actor_logstd.exp() * noise).cpu().numpy()
                self._last_act = (np.array(obs, dtype=np.float32).reshape(-1, self.obs_dim), raw)
            else:
                raw = mean.cpu().numpy()
        a = np.clip(raw, -1.0, 1.0)
        return a[0] if single else a

    # ---------------------------------------------------------------- collecting
    def observe(
        self, obs: Any, action: Any, reward: Any, next_obs: Any, terminated: Any, truncated: Any
    ) -> dict[str, float]:
        """Store one step from N envs (N=1 for unbatched input); when the rollout
        is full, run the PPO update and return its mean metrics, else ``{}``."""
        obs = np.asarray(obs, dtype=np.float32).reshape(-1, self.obs_dim)
        n = obs.shape[0]
        action = np.asarray(action, dtype=np.float32).reshape(n, self.act_dim)
        next_obs = np.asarray(next_obs, dtype=np.float32).reshape(n, self.obs_dim)
        if self.rollout is None:
            self.rollout = _Rollout(self.cfg.rollout_steps, n, self.obs_dim, self.act_dim)
        ro = self.rollout
        if n != ro.n_envs:
            raise ValueError(f"PPO.observe: got {n} envs but the rollout was started with {ro.n_envs}")
        # The log-prob must be that of the unclipped sample act() drew; if these are
        # not the obs/action of the last act() call, treat `action` itself as the sample.
        raw = action
        if self._last_act is not None:
            last_obs, last_raw = self._last_act
            if (
                last_obs.shape == obs.shape
                and np.array_equal(last_obs, obs)
                and np.array_equal(np.clip(last_raw, -1.0, 1.0), action)
            ):
                raw = last_raw
        self._last_act = None
        obs_n, next_n = self._normalize(obs), self._normalize(next_obs)  # stats as act() used them
        with torch.inference_mode():
            o = torch.as_tensor(obs_n, device=self.device)
            logp = self._dist(o).log_prob(torch.as_tensor(raw, device=self.device)).sum(-1)
            v = self.critic(torch.as_tensor(np.concatenate([obs_n, next_n]), device=self.device)).squeeze(-1)
        t = ro.t
        ro.obs[t], ro.action[t], ro.logp[t] = obs_n, raw, logp.cpu().numpy()
        ro.value[t], ro.next_value[t] = v[:n].cpu().numpy(), v[n:].cpu().numpy()
        ro.reward[t] = np.asarray(reward, dtype=np.float32).reshape(n)
        ro.terminated[t] = np.asarray(terminated, dtype=np.float32).reshape(n)
        ro.truncated[t] = np.asarray(truncated, dtype=np.float32).reshape(n)
        ro.t += 1
        self.env_steps += n
        if self.cfg.normalize_obs:  # after storing, so this step's logp/values used act()'s stats
            self.obs_rms.update(obs.astype(np.float64))
        if ro.t < ro.steps:
            return {}
        info = self._update()
        ro.t = 0
        return info

    def advantages(self) -> tuple[np.ndarray, np.ndarray]:
        """GAE ``(advantages, returns)`` of the stored rows ``(t, N)`` (see :func:`compute_gae`)."""
        ro = self.rollout
        if ro is None or ro.t == 0:
            raise RuntimeError("PPO.advantages: the rollout is empty")
        s = slice(0, ro.t)
        return compute_gae(
            ro.reward[s],
            ro.value[s],
            ro.next_value[s],
            ro.terminated[s],
            ro.truncated[s],
            self.cfg.gamma,
            self.cfg.gae_lambda,
        )

    # ---------------------------------------------------------------- learning
    def _update(self) -> dict[str, float]:
        cfg, ro = self.cfg, self.rollout
        assert ro is not None
        adv, ret = self.advantages()
        dev = self.device
        b_obs = torch.as_tensor(ro.obs.reshape(-1, self.obs_dim), device=dev)
        b_act = torch.as_tensor(ro.action.reshape(-1, self.act_dim), device=dev)
        b_logp, b_adv, b_ret = (torch.as_tensor(x.reshape(-1), device=dev) for x in (ro.logp, adv, ret))
        total = b_obs.shape[0]
        sums: dict[str, float] = {}
        steps = 0
        for _ in range(cfg.update_epochs):
            perm = self.rng.permutation(total)
            for start in range(0, total, cfg.minibatch_size):
                mb = torch.as_tensor(perm[start : start + cfg.minibatch_size], device=dev)
                dist = self._dist(b_obs[mb])
                new_logp = dist.log_prob(b_act[mb]).sum(-1)
                entropy = dist.entropy().sum(-1).mean()
                log_ratio = new_logp - b_logp[mb]
                ratio = log_ratio.exp()
                mb_adv = b_adv[mb]
                if cfg.normalize_advantages and mb_adv.numel() > 1:
                    mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
                pg_loss = torch.maximum(
                    -mb_adv * ratio, -mb_adv * ratio.clamp(1.0 - cfg.clip_coef, 1.0 + cfg.clip_coef)
                ).mean()
                v_loss = 0.5 * (self.critic(b_obs[mb]).squeeze(-1) - b_ret[mb]).pow(2).mean()
                loss = pg_loss - cfg.entropy_coef * entropy + cfg.value_coef * v_loss
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(self._params, cfg.max_grad_norm)
                self.opt.step()
                self.num_updates += 1
                steps += 1
                with torch.no_grad():  # diagnostics, as in CleanRL (names shared with the other learners)
                    m = {
                        "policy_loss": pg_loss.item(),
                        "value_loss": v_loss.item(),
                        "entropy": entropy.item(),
                        "kl": ((ratio - 1.0) - log_ratio).mean().item(),
                        "clip_fraction": ((ratio - 1.0).abs() > cfg.clip_coef).float().mean().item(),
                    }
                for k, val in m.items():
                    sums[k] = sums.get(k, 0.0) + val
        self.num_iterations += 1
        info = MeanMetrics({k: v / steps for k, v in sums.items()}, {k: steps for k in sums})
        info["std_mean"] = self.actor_logstd.detach().exp().mean().item()
        info.counts["std_mean"] = steps  # one value per rollout, weighted like the rollout's other means
        return info

    # ------------------------------------------------------------ checkpoints
    def state_dict(self, include_buffer: bool = False) -> dict[str, Any]:
        """Networks, optimiser, normalisers, counters and RNG states; the partial
        rollout only if ``include_buffer`` (otherwise a resumed run restarts it)."""
        sd: dict[str, Any] = {
            "actor_mean": self.actor_mean.state_dict(),
            "actor_logstd": self.actor_logstd.detach().clone(),
            "critic": self.critic.state_dict(),
            "opt": self.opt.state_dict(),
            "normalisers": {"obs": self.obs_rms.state_dict()},
            "num_updates": self.num_updates,
            "num_iterations": self.num_iterations,
            "env_steps": self.env_steps,
            "generator": self.generator.get_state(),
            "rng": self.rng.bit_generator.state,
            "config": dataclasses.asdict(self.cfg),
        }
        if include_buffer and self.rollout is not None:
            sd["rollout"] = {"n_envs": self.rollout.n_envs, **self.rollout.state_dict()}
        return sd

    def load_state_dict(self, sd: Mapping[str, Any]) -> None:
        self.actor_mean.load_state_dict(sd["actor_mean"])
        self.critic.load_state_dict(sd["critic"])
        with torch.no_grad():  # in place: the optimiser holds a reference to this parameter
            self.actor_logstd.copy_(sd["actor_logstd"])
        load_optimizer_state(self.opt, sd["opt"])
        self.obs_rms.load_state_dict(sd["normalisers"]["obs"])
        self.num_updates, self.num_iterations = int(sd["num_updates"]), int(sd["num_iterations"])
        self.env_steps = int(sd["env_steps"])
        self.generator.set_state(sd["generator"].cpu())
        self.rng.bit_generator.state = sd["rng"]
        self._last_act = None
        self.rollout = None
        if "rollout" in sd:
            r = sd["rollout"]
            self.rollout = _Rollout(self.cfg.rollout_steps, int(r["n_envs"]), self.obs_dim, self.act_dim)
            self.rollout.load_state_dict(r)

    def save(self, path: str | os.PathLike[str], include_buffer: bool = False) -> None:
        atomic_save(self.state_dict(include_buffer), path)

    def load(self, path: str | os.PathLike[str]) -> None:
        self.load_state_dict(load_checkpoint(path, map_location=self.device))
