"""The one interface the training loop uses for every algorithm.

Off-policy learners (:class:`agents.td3.TD3`, :class:`agents.sac.SAC`) only
know how to act and update from a batch; :class:`OffPolicyAgent` adds the
replay buffer, the random warm-up and the update schedule around them.
:class:`agents.ppo.PPO` implements :class:`Agent` natively.
"""
from __future__ import annotations

import os
from typing import Any, Protocol, runtime_checkable

import numpy as np

from agents.buffer import ReplayBuffer
from agents.checkpoint import atomic_save, load_checkpoint

__all__ = ["Agent", "Learner", "OffPolicyAgent"]


@runtime_checkable
class Agent(Protocol):
    """What a training loop needs.

    ``act``: obs ``(obs_dim,)`` or ``(N, obs_dim)`` -> action in [-1, 1] of
    shape ``(act_dim,)`` or ``(N, act_dim)``.
    ``observe``: store a transition (scalars / ``(obs_dim,)``) or a batch of N
    (leading dim N); run any updates due; return their mean metrics (``{}`` if
    none ran). ``next_obs`` must be the true final observation on a
    terminated/truncated step, not the reset one.
    """

    num_updates: int

    def act(self, obs: np.ndarray, explore: bool) -> np.ndarray: ...

    def observe(self, obs: Any, action: Any, reward: Any, next_obs: Any, terminated: Any,
                truncated: Any) -> dict[str, float]: ...

    def state_dict(self, include_buffer: bool = False) -> dict[str, Any]: ...

    def load_state_dict(self, sd: dict[str, Any]) -> None: ...


class Learner(Protocol):
    """The batch-update surface shared by TD3 and SAC."""

    act_dim: int
    num_updates: int
    cfg: Any  # has .batch_size

    def act(self, obs: np.ndarray, explore: bool) -> np.ndarray: ...

    def update(self, batch: Any) -> dict[str, float]: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, sd: Any) -> None: ...


def mean_metrics(infos: list[dict[str, float]]) -> dict[str, float]:
    """Per-key mean over ``infos``; a key absent from some (TD3's delayed
    ``actor_loss``) is averaged over the updates that reported it."""
    sums: dict[str, float] = {}
    counts: dict[str, int] = {}
    for info in infos:
        for k, v in info.items():
            sums[k] = sums.get(k, 0.0) + float(v)
            counts[k] = counts.get(k, 0) + 1
    return {k: sums[k] / counts[k] for k in sums}


class OffPolicyAgent:
    """Replay-buffer driver around a TD3/SAC learner.

    * ``act(explore=True)`` returns uniform random actions in [-1, 1] from its
      own seeded generator until ``learning_starts`` env transitions have been
      observed, then the learner's (exploring) action. ``explore=False``
      always uses the learner.
    * ``observe`` stores ``done = terminated`` (a truncated step still
      bootstraps from ``next_obs``), then -- once ``len(buffer) >=
      max(learning_starts, batch_size)`` -- runs ``updates_per_step`` learner
      updates per observed row: a batch of N rows gives ``N * updates_per_step``
      updates, so the update-to-data ratio does not depend on N. (The one
      batch that crosses the threshold runs updates for all its rows.)
    """

    def __init__(self, learner: Learner, buffer: ReplayBuffer, learning_starts: int,
                 updates_per_step: int = 1, seed: int = 0) -> None:
        if not isinstance(learning_starts, int) or learning_starts < 0:
            raise ValueError(f"OffPolicyAgent: learning_starts={learning_starts!r} must be an integer >= 0")
        if not isinstance(updates_per_step, int) or isinstance(updates_per_step, bool) or updates_per_step < 1:
            raise ValueError(f"OffPolicyAgent: updates_per_step={updates_per_step!r} must be an integer >= 1")
        if buffer.act_dim != learner.act_dim:
            raise ValueError(f"OffPolicyAgent: buffer act_dim={buffer.act_dim} != learner act_dim={learner.act_dim}")
        self.learner, self.buffer = learner, buffer
        self.learning_starts, self.updates_per_step = learning_starts, updates_per_step
        self.batch_size = int(learner.cfg.batch_size)
        self.rng = np.random.default_rng(seed)
        self.env_steps = 0

    @property
    def num_updates(self) -> int:
        """Learner updates so far (the learner's counter: one source of truth)."""
        return self.learner.num_updates

    @property
    def warming_up(self) -> bool:
        return self.env_steps < self.learning_starts

    def act(self, obs: np.ndarray, explore: bool) -> np.ndarray:
        if explore and self.warming_up:
            shape = (self.learner.act_dim,) if np.ndim(obs) == 1 else (np.shape(obs)[0], self.learner.act_dim)
            return self.rng.uniform(-1.0, 1.0, shape).astype(np.float32)
        return self.learner.act(obs, explore)

    def observe(self, obs: Any, action: Any, reward: Any, next_obs: Any, terminated: Any,
                truncated: Any) -> dict[str, float]:
        n = np.asarray(obs).reshape(-1, self.buffer.obs_dim).shape[0]
        # truncated is deliberately unused: only termination cuts the bootstrap.
        self.buffer.add(obs, action, reward, next_obs, terminated)
        self.env_steps += n
        if len(self.buffer) < max(self.learning_starts, self.batch_size):
            return {}
        return mean_metrics([self.learner.update(self.buffer.sample(self.batch_size))
                             for _ in range(n * self.updates_per_step)])

    def state_dict(self, include_buffer: bool = False) -> dict[str, Any]:
        """Learner state, counters and RNG state; the replay buffer (large) only if asked."""
        sd: dict[str, Any] = {"learner": self.learner.state_dict(), "env_steps": self.env_steps,
                              "num_updates": self.num_updates, "rng": self.rng.bit_generator.state}
        if include_buffer:
            sd["buffer"] = self.buffer.state_dict()
        return sd

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Restore; without a saved buffer the current (e.g. empty) buffer is kept,
        so updates pause until it refills to ``max(learning_starts, batch_size)``."""
        self.learner.load_state_dict(sd["learner"])
        self.env_steps = int(sd["env_steps"])
        self.rng.bit_generator.state = sd["rng"]
        if "buffer" in sd:
            self.buffer.load_state_dict(sd["buffer"])

    def save(self, path: str | os.PathLike[str], include_buffer: bool = False) -> None:
        atomic_save(self.state_dict(include_buffer), path)

    def load(self, path: str | os.PathLike[str]) -> None:
        self.load_state_dict(load_checkpoint(path, map_location=getattr(self.learner, "device", "cpu")))
