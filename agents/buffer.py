"""Uniform experience replay as a preallocated float32 ring buffer."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

__all__ = ["ReplayBuffer"]


class ReplayBuffer:
    """Fixed-capacity FIFO of transitions ``(obs, action, reward, next_obs, done)``.

    Storage is five float32 numpy arrays allocated once (obs/next_obs
    ``(capacity, obs_dim)``, action ``(capacity, act_dim)``, reward/done
    ``(capacity,)``); the oldest transitions are overwritten when full.

    ``done`` must be the gymnasium ``terminated`` flag only. A time-limit
    ``truncated`` step is not terminal: store ``done=0`` for it so the target
    still bootstraps from ``next_obs`` (which must be the real final
    observation, not the reset one).
    """

    _FIELDS = ("obs", "action", "reward", "next_obs", "done")

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        capacity: int,
        seed: int = 0,
        device: str | torch.device = "cpu",
        reward_dim: int = 1,
    ) -> None:
        if obs_dim <= 0 or act_dim <= 0 or capacity <= 0:
            raise ValueError(
                f"ReplayBuffer: obs_dim, act_dim, capacity must be > 0, got {obs_dim}, {act_dim}, {capacity}"
            )
        if reward_dim < 1:
            raise ValueError(f"ReplayBuffer: reward_dim must be >= 1, got {reward_dim}")
        self.obs_dim, self.act_dim, self.capacity = obs_dim, act_dim, capacity
        # reward_dim > 1 stores one reward per agent (e.g. difference rewards): (capacity, reward_dim).
        self.reward_dim = reward_dim
        self._reward_shape: tuple[int, ...] = () if reward_dim == 1 else (reward_dim,)
        self.device = torch.device(device)
        # np.zeros maps pages lazily, so a 2e6 capacity costs RAM only as it fills.
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.action = np.zeros((capacity, act_dim), dtype=np.float32)
        self.reward = np.zeros((capacity, *self._reward_shape), dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.done = np.zeros((capacity,), dtype=np.float32)
        self.ptr = 0  # next write position
        self.size = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def add(self, obs: Any, action: Any, reward: Any, next_obs: Any, done: Any) -> None:
        """Store one transition (obs ``(obs_dim,)``) or a batch (obs ``(N, obs_dim)``)."""
        obs = np.asarray(obs, dtype=np.float32).reshape(-1, self.obs_dim)
        n = obs.shape[0]
        action = np.asarray(action, dtype=np.float32).reshape(n, self.act_dim)
        next_obs = np.asarray(next_obs, dtype=np.float32).reshape(n, self.obs_dim)
        reward = np.asarray(reward, dtype=np.float32).reshape(n, *self._reward_shape)
        done = np.asarray(done, dtype=np.float32).reshape(n)
        if n > self.capacity:  # only the newest `capacity` rows would survive anyway
            obs, action, reward, next_obs, done = (x[-self.capacity :] for x in (obs, action, reward, next_obs, done))
            n = self.capacity
        idx = (self.ptr + np.arange(n)) % self.capacity
        self.obs[idx], self.action[idx], self.reward[idx] = obs, action, reward
        self.next_obs[idx], self.done[idx] = next_obs, done
        self.ptr = int((self.ptr + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int) -> dict[str, torch.Tensor]:
        """Uniform sample with replacement: obs/next_obs ``(B, obs_dim)``,
        action ``(B, act_dim)``, reward/done ``(B,)``; float32 on ``device``."""
        if self.size == 0:
            raise RuntimeError("ReplayBuffer.sample called on an empty buffer")
        idx = self.rng.integers(0, self.size, size=batch_size)
        return {k: torch.from_numpy(getattr(self, k)[idx]).to(self.device) for k in self._FIELDS}

    def sample_mixed(self, batch_size: int, demos: "ReplayBuffer | None", fraction: float) -> dict[str, torch.Tensor]:
        """:meth:`sample` with ``round(fraction * batch_size)`` of the rows drawn from ``demos`` instead (RLPD's
        symmetric sampling at 0.5); this buffer alone where ``demos`` is None or empty, or ``fraction`` is 0."""
        n_demo = int(round(fraction * batch_size)) if demos is not None and len(demos) else 0
        if n_demo == 0:
            return self.sample(batch_size)
        online, demo = self.sample(batch_size - n_demo), demos.sample(n_demo)
        return {k: torch.cat([online[k], demo[k]]) for k in self._FIELDS}

    def rows(self) -> tuple[np.ndarray, ...]:
        """The filled rows ``(obs, action, reward, next_obs, done)``, in storage order, as ``add`` takes them."""
        return tuple(getattr(self, k)[: self.size] for k in self._FIELDS)

    def state_dict(self) -> dict[str, Any]:
        """Filled rows, write pointer, size and RNG state (numpy arrays / plain types)."""
        sd: dict[str, Any] = {k: getattr(self, k)[: self.size].copy() for k in self._FIELDS}
        sd.update(
            obs_dim=self.obs_dim,
            act_dim=self.act_dim,
            capacity=self.capacity,
            ptr=self.ptr,
            size=self.size,
            rng_state=self.rng.bit_generator.state,
        )
        return sd

    @classmethod
    def from_state_dict(
        cls, sd: dict[str, Any], device: str | torch.device = "cpu", reward_dim: int = 1
    ) -> "ReplayBuffer":
        """A buffer of ``sd``'s dimensions and capacity holding its rows and RNG state (:meth:`state_dict`)."""
        buffer = cls(int(sd["obs_dim"]), int(sd["act_dim"]), int(sd["capacity"]), device=device, reward_dim=reward_dim)
        buffer.load_state_dict(sd)
        return buffer

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        for k in ("obs_dim", "act_dim", "capacity"):
            if sd[k] != getattr(self, k):
                raise ValueError(f"ReplayBuffer.load_state_dict: {k}={sd[k]} does not match {getattr(self, k)}")
        size = int(sd["size"])
        for k in self._FIELDS:
            getattr(self, k)[:size] = sd[k]
        self.ptr, self.size = int(sd["ptr"]), size
        self.rng.bit_generator.state = sd["rng_state"]
