"""Uniform experience replay as a preallocated float32 ring buffer."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

__all__ = ["EpisodeReturns", "ReplayBuffer"]


class ReplayBuffer:
    """Fixed-capacity FIFO of transitions ``(obs, action, reward, next_obs, done)``.

    Storage is five float32 numpy arrays allocated once (obs/next_obs
    ``(capacity, obs_dim)``, action ``(capacity, act_dim)``, reward/done
    ``(capacity,)``); the oldest transitions are overwritten when full.

    ``done`` must be the gymnasium ``terminated`` flag only. A time-limit
    ``truncated`` step is not terminal: store ``done=0`` for it so the target
    still bootstraps from ``next_obs`` (which must be the real final
    observation, not the reset one).

    ``return_floor (capacity,)`` holds, where :class:`EpisodeReturns` wrote it, the discounted return-to-go the
    transition's own episode went on to earn; ``-inf`` (no floor) elsewhere.  With an ``n_step`` tracker,
    ``nstep_return``, ``nstep_discount`` and ``nstep_tail`` hold each closed episode's row's n-step return
    ``sum_{j<m} gamma^j r_{t+j}``, ``gamma^m`` and the row ``t + m - 1`` whose ``next_obs`` it bootstraps from (``m =
    min(n, slots left)``); discount 0 (no n-step return) elsewhere.  :meth:`sample` returns these too, the tail's
    ``next_obs`` and ``done`` as ``nstep_next_obs`` and ``nstep_done``.
    """

    _FIELDS = ("obs", "action", "reward", "next_obs", "done")
    _STORED = ("return_floor", "nstep_return", "nstep_discount", "nstep_tail")
    _SAMPLED = _FIELDS + ("return_floor", "nstep_return", "nstep_discount", "nstep_next_obs", "nstep_done")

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
        self.return_floor = np.full((capacity,), -np.inf, dtype=np.float32)
        self.nstep_return = np.zeros((capacity,), dtype=np.float32)
        self.nstep_discount = np.zeros((capacity,), dtype=np.float32)
        self.nstep_tail = np.zeros((capacity,), dtype=np.int64)
        self.ptr = 0  # next write position
        self.size = 0
        self.total = 0  # rows ever added: a row added as number n was overwritten once total - n >= capacity
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def add(self, obs: Any, action: Any, reward: Any, next_obs: Any, done: Any) -> np.ndarray:
        """Store one transition (obs ``(obs_dim,)``) or a batch (obs ``(N, obs_dim)``); returns the rows' indices
        ``(N,)`` (the newest ``capacity`` where N exceeds it), their return floors reset to ``-inf``."""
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
        self.return_floor[idx] = -np.inf
        self.nstep_discount[idx] = 0.0
        self.total += n
        self.ptr = int((self.ptr + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)
        return idx

    def sample(self, batch_size: int) -> dict[str, torch.Tensor]:
        """Uniform sample with replacement: obs/next_obs/nstep_next_obs ``(B, obs_dim)``, action ``(B, act_dim)``,
        reward/done/return_floor/nstep_return/nstep_discount/nstep_done ``(B,)``; float32 on ``device``."""
        if self.size == 0:
            raise RuntimeError("ReplayBuffer.sample called on an empty buffer")
        idx = self.rng.integers(0, self.size, size=batch_size)
        tail = self.nstep_tail[idx]
        arrays = {k: getattr(self, k)[idx] for k in self._FIELDS + ("return_floor", "nstep_return", "nstep_discount")}
        arrays.update(nstep_next_obs=self.next_obs[tail], nstep_done=self.done[tail])
        return {k: torch.from_numpy(arrays[k]).to(self.device) for k in self._SAMPLED}

    def sample_mixed(self, batch_size: int, demos: "ReplayBuffer | None", fraction: float) -> dict[str, torch.Tensor]:
        """:meth:`sample` with ``round(fraction * batch_size)`` of the rows drawn from ``demos`` instead (RLPD's
        symmetric sampling at 0.5); this buffer alone where ``demos`` is None or empty, or ``fraction`` is 0."""
        n_demo = int(round(fraction * batch_size)) if demos is not None and len(demos) else 0
        if n_demo == 0:
            return self.sample(batch_size)
        online, demo = self.sample(batch_size - n_demo), demos.sample(n_demo)
        return {k: torch.cat([online[k], demo[k]]) for k in self._SAMPLED}

    def rows(self) -> tuple[np.ndarray, ...]:
        """The filled rows ``(obs, action, reward, next_obs, done)``, in storage order, as ``add`` takes them."""
        return tuple(getattr(self, k)[: self.size] for k in self._FIELDS)

    def state_dict(self) -> dict[str, Any]:
        """Filled rows, write pointer, size and RNG state (numpy arrays / plain types)."""
        sd: dict[str, Any] = {k: getattr(self, k)[: self.size].copy() for k in self._FIELDS + self._STORED}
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
        # a checkpoint from before the floors and n-step returns holds none: no floor, no n-step return
        self.return_floor[:size] = sd["return_floor"] if "return_floor" in sd else -np.inf
        self.nstep_return[:size] = sd.get("nstep_return", 0.0)
        self.nstep_discount[:size] = sd.get("nstep_discount", 0.0)
        self.nstep_tail[:size] = sd.get("nstep_tail", 0)
        self.ptr, self.size = int(sd["ptr"]), size
        self.rng.bit_generator.state = sd["rng_state"]


class EpisodeReturns:
    """Writes every stored transition's discounted return-to-go into its buffer's ``return_floor`` once its episode
    ends: ``G_t = r_t + gamma G_{t+1}`` backwards from the episode's last slot (``G = r`` there: a time-limited
    episode's return is cut at its end, so it undercounts the value by the discounted tail, and is a floor of it
    where the rewards that tail would pay are >= 0).  Cal-QL (Nakamoto et al. 2023) calibrates a critic with the
    returns of the policy that collected the data; a TD target floored at them cannot undercut what that
    episode, from that state and action, was seen to earn.

    With ``n_step`` > 0 it also writes each row's n-step return (:class:`ReplayBuffer`'s ``nstep_*``): the sum of
    the next ``m = min(n_step, slots left)`` rewards discounted, ``gamma^m`` and the row to bootstrap from, so a
    target ``R + gamma^m (1 - done) Q'(s_{t+m}, pi'(s_{t+m}))`` reads m slots of measured reward (the time limit is
    not terminal: the last rows bootstrap from the episode's final observation).

    ``track(idx (N,), reward (N,), ended (N,))`` after each :meth:`ReplayBuffer.add` of N parallel envs' rows, in the
    same env order every call.  An episode open at a checkpoint is not resumed (its rows keep neither).
    """

    def __init__(self, buffer: ReplayBuffer, gamma: float, n_step: int = 0) -> None:
        if isinstance(n_step, bool) or not isinstance(n_step, int) or n_step < 0:
            raise ValueError(f"EpisodeReturns.n_step must be an integer >= 0, got {n_step!r}")
        self.buffer, self.gamma, self.n_step = buffer, float(gamma), n_step
        self._open: list[tuple[list[int], list[float], int]] = []

    def track(self, idx: np.ndarray, reward: np.ndarray, ended: np.ndarray) -> None:
        idx, reward = np.asarray(idx).reshape(-1), np.asarray(reward, dtype=np.float64).reshape(-1)
        ended = np.asarray(ended, dtype=bool).reshape(-1)
        if not len(idx) == len(reward) == len(ended):
            raise ValueError(
                f"EpisodeReturns.track: idx, reward and ended must have one entry per env, got {len(idx)}, "
                f"{len(reward)}, {len(ended)}"
            )
        if not self._open:
            self._open = [([], [], self.buffer.total - len(idx) + j) for j in range(len(idx))]
        if len(self._open) != len(idx):
            raise ValueError(f"EpisodeReturns.track: {len(idx)} envs, tracking {len(self._open)}")
        for j, (row, r, end) in enumerate(zip(idx, reward, ended)):
            rows, rewards, first = self._open[j]
            rows.append(int(row))
            rewards.append(float(r))
            if end:
                returns, g = np.empty(len(rewards)), 0.0
                for t in range(len(rewards) - 1, -1, -1):
                    g = rewards[t] + self.gamma * g
                    returns[t] = g
                # rows the ring has since overwritten (an episode longer than what is left of it) keep no floor
                if self.buffer.total - first <= self.buffer.capacity:
                    self.buffer.return_floor[rows] = returns
                    if self.n_step:
                        self._write_n_step(rows, rewards)
                self._open[j] = ([], [], self.buffer.total)

    def _write_n_step(self, rows: list[int], rewards: list[float]) -> None:
        end = len(rows)
        for t in range(end):
            m = min(self.n_step, end - t)
            self.buffer.nstep_return[rows[t]] = sum(self.gamma**j * rewards[t + j] for j in range(m))
            self.buffer.nstep_discount[rows[t]] = self.gamma**m
            self.buffer.nstep_tail[rows[t]] = rows[t + m - 1]
