"""The one interface the training loop uses for every algorithm.

Off-policy learners (:class:`agents.td3.TD3`, :class:`agents.sac.SAC`) only
know how to act and update from a batch; :class:`OffPolicyAgent` adds the
replay buffer, the random warm-up and the update schedule around them.
:class:`agents.ppo.PPO` implements :class:`Agent` natively.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Iterable, Mapping
from fractions import Fraction
from typing import Any, Protocol, runtime_checkable

import numpy as np

from agents.buffer import ReplayBuffer
from agents.checkpoint import atomic_save, load_checkpoint

__all__ = [
    "Agent",
    "Learner",
    "MeanMetrics",
    "OffPolicyAgent",
    "UPDATE_METRICS",
    "UpdateSchedule",
    "evaluation_seed",
    "mean_metrics",
]

#: Every metric name a learner's update may report, one name per quantity across
#: algorithms, so the training log has one fixed column set (train.loop writes
#: these columns; a learner reporting another key still reaches TensorBoard).
UPDATE_METRICS = (
    "critic_loss",  # TD loss of the critics (TD3 family, SAC; summed over the twin critics)
    "q_mean",  # mean online Q1 of the batch's (state, action) pairs
    "actor_loss",  # TD3 family: -Q1(s, pi(s)), on the delayed actor updates; SAC: alpha log pi - min Q
    "alpha",  # SAC temperature (before the step)
    "alpha_loss",  # SAC temperature loss
    "entropy",  # SAC: -mean log pi of the batch; PPO: Gaussian entropy per state
    "kl",  # PPO: approximate KL(old || new), (ratio - 1) - log ratio
    "clip_fraction",  # PPO: fraction of samples whose ratio left [1 - clip, 1 + clip]
    "policy_loss",  # PPO clipped surrogate loss
    "value_loss",  # PPO value loss
    "std_mean",  # PPO policy std, mean over action dimensions
    "bc_loss",  # TD3 family with demonstrations: mean squared error of pi(s_d) to the demonstrated a_d
    "q_policy",  # TD3 family: mean Q1(s, pi(s)) on the batch, the critic's return of the policy (its model)
)


@runtime_checkable
class Agent(Protocol):
    """What a training loop needs.

    ``act``: obs ``(obs_dim,)`` or ``(N, obs_dim)`` -> action in [-1, 1] of
    shape ``(act_dim,)`` or ``(N, act_dim)``.
    ``observe``: store a transition (scalars / ``(obs_dim,)``) or a batch of N
    (leading dim N); run any updates due; return their mean metrics (``{}`` if
    none ran; names from :data:`UPDATE_METRICS`, a :class:`MeanMetrics` saying
    how many updates each mean is over). ``next_obs`` must be the true final
    observation on a terminated/truncated step, not the reset one.
    Optional ``seed_evaluation()``: restart the noise ``act(explore=False)`` draws
    (a diffusion chain's), which never comes from a training stream; the training
    loop calls it before every evaluation.
    """

    num_updates: int

    def act(self, obs: np.ndarray, explore: bool) -> np.ndarray: ...

    def observe(
        self, obs: Any, action: Any, reward: Any, next_obs: Any, terminated: Any, truncated: Any
    ) -> dict[str, float]: ...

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


class MeanMetrics(dict):
    """Mean update metrics (a plain ``{name: float}`` dict) that also carry, in
    ``counts``, how many updates each mean is over, so a caller can pool the means
    of several calls into the mean over all their updates (train.loop's per-episode
    figures) without every agent keeping per-update lists."""

    def __init__(self, means: Mapping[str, float] = (), counts: Mapping[str, int] | None = None) -> None:
        super().__init__(means)
        self.counts: dict[str, int] = dict(counts) if counts is not None else {k: 1 for k in self}


def mean_metrics(infos: Iterable[Mapping[str, float]]) -> MeanMetrics:
    """Per-key mean over ``infos``; a key absent from some (TD3's delayed
    ``actor_loss``) is averaged over the updates that reported it."""
    sums: dict[str, float] = {}
    counts: dict[str, int] = {}
    for info in infos:
        for k, v in info.items():
            sums[k] = sums.get(k, 0.0) + float(v)
            counts[k] = counts.get(k, 0) + 1
    return MeanMetrics({k: sums[k] / counts[k] for k in sums}, counts)


def evaluation_seed(seed: int) -> int:
    """Seed of a learner's evaluation noise (the diffusion chain of ``act(explore=False)``),
    derived from its seed but a stream of its own: evaluation must never draw from a
    training generator, or how often one evaluates would change the training run."""
    return int(np.random.SeedSequence([int(seed), 0xE7A1]).generate_state(1, np.uint64)[0] >> 1)


class UpdateSchedule:
    """How many updates the observed rows owe at the update-to-data ratio ``updates_per_step``.

    The ratio may be any finite number > 0: 2 runs two updates per env transition,
    0.25 one update per four transitions (trading updates for env steps when many
    envs collect at once). It is held as the fraction p/q nearest to it with
    q <= 10**6 (0.25 is 1/4, 0.1 is 1/10, 1/3 is 1/3) and the part of an update not
    yet run as an integer credit in units of 1/q, so after M rows exactly
    floor(M p / q) updates are due: the long-run ratio is exact, the same on every
    machine, and an integer ratio r gives r updates per row as before.
    """

    MAX_DENOMINATOR = 10**6

    def __init__(self, ratio: Any, owner: str) -> None:
        if isinstance(ratio, bool) or not isinstance(ratio, numbers.Real) or not math.isfinite(ratio) or not ratio > 0:
            raise ValueError(f"{owner}: updates_per_step={ratio!r} must be a finite number > 0")
        frac = Fraction(ratio).limit_denominator(self.MAX_DENOMINATOR)
        if frac == 0:
            raise ValueError(
                f"{owner}: updates_per_step={ratio!r} is below the smallest supported ratio, 1/{self.MAX_DENOMINATOR}"
            )
        self.ratio = ratio
        self.numerator, self.denominator = frac.numerator, frac.denominator
        self.credit = 0  # owed fraction of an update, in units of 1/denominator (0 <= credit < denominator)

    def due(self, rows: int) -> int:
        """Updates due for ``rows`` newly observed rows (the remainder carries over)."""
        updates, self.credit = divmod(self.credit + rows * self.numerator, self.denominator)
        return updates

    def state_dict(self) -> dict[str, int]:
        return {"credit": self.credit, "denominator": self.denominator}

    def load_state_dict(self, sd: Mapping[str, int] | None) -> None:
        """Restore the credit; ``None`` (a checkpoint from before fractional ratios) means none owed."""
        if sd is None:
            self.credit = 0
            return
        credit, denominator = int(sd["credit"]), int(sd["denominator"])
        self.credit = credit if denominator == self.denominator else credit * self.denominator // denominator


class OffPolicyAgent:
    """Replay-buffer driver around a TD3/SAC learner.

    * ``act(explore=True)`` returns uniform random actions in [-1, 1] (a learner with ``warm_up_action``, a
      residual one, maps them into its own reach) from its
      own seeded generator until ``learning_starts`` env transitions have been
      observed, then the learner's (exploring) action. ``explore=False``
      always uses the learner.
    * ``observe`` stores ``done = terminated`` (a truncated step still
      bootstraps from ``next_obs``), then -- once ``len(buffer) >=
      max(learning_starts, batch_size)`` -- runs ``updates_per_step`` learner
      updates per observed row: after M such rows, ``floor(M * updates_per_step)``
      updates (see :class:`UpdateSchedule`; a fraction such as 0.25 is one update
      per 4 rows), so the update-to-data ratio does not depend on the batch size N.
      (The one batch that crosses the threshold counts all its rows.)
    """

    def __init__(
        self, learner: Learner, buffer: ReplayBuffer, learning_starts: int, updates_per_step: float = 1, seed: int = 0
    ) -> None:
        if not isinstance(learning_starts, int) or learning_starts < 0:
            raise ValueError(f"OffPolicyAgent: learning_starts={learning_starts!r} must be an integer >= 0")
        self.schedule = UpdateSchedule(updates_per_step, "OffPolicyAgent")
        if buffer.act_dim != learner.act_dim:
            raise ValueError(f"OffPolicyAgent: buffer act_dim={buffer.act_dim} != learner act_dim={learner.act_dim}")
        self.learner, self.buffer = learner, buffer
        self.learning_starts, self.updates_per_step = learning_starts, updates_per_step
        self.batch_size = int(learner.cfg.batch_size)
        self.rng = np.random.default_rng(seed)
        self.env_steps = 0
        self.demos: ReplayBuffer | None = None
        self._demo_seed = seed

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
            uniform = self.rng.uniform(-1.0, 1.0, shape).astype(np.float32)
            within = getattr(self.learner, "warm_up_action", None)  # a residual learner's: within its reach
            return uniform if within is None else within(obs, uniform)
        return self.learner.act(obs, explore)

    def seed_evaluation(self) -> None:
        """Restart the evaluation noise stream (see :meth:`agents.td3.TD3.seed_evaluation`);
        learners whose evaluation draws no noise (SAC, MLP actors) have nothing to restart."""
        reseed = getattr(self.learner, "seed_evaluation", None)
        if reseed is not None:
            reseed()

    @property
    def has_demonstrations(self) -> bool:
        return self.demos is not None and len(self.demos) > 0

    def add_demonstrations(self, obs: Any, action: Any, reward: Any, next_obs: Any, terminated: Any) -> None:
        """Store demonstrated transitions ``(N, ...)`` (DDPGfD: in the replay buffer, so the critics learn
        from them; and in a buffer of their own, which a learner with a behaviour-cloning term,
        ``TD3Config.bc_weight > 0``, samples every update).  They are not the agent's env steps: the
        random warm-up still counts only ``observe``'s rows."""
        obs = np.asarray(obs, dtype=np.float32).reshape(-1, self.buffer.obs_dim)
        n = obs.shape[0]
        if n == 0:
            raise ValueError("OffPolicyAgent.add_demonstrations: no transitions given")
        self.buffer.add(obs, action, reward, next_obs, terminated)
        if self.demos is None:
            self.demos = ReplayBuffer(
                self.buffer.obs_dim,
                self.buffer.act_dim,
                n,
                seed=self._demo_seed + 7919,
                device=self.buffer.device,
                reward_dim=self.buffer.reward_dim,
            )
        self.demos.add(obs, action, reward, next_obs, terminated)

    def replace_demonstrations(self, obs: Any, action: Any, reward: Any, next_obs: Any, terminated: Any) -> None:
        """Make ``(N, ...)`` transitions the cloning term's whole set of demonstrations, in place of any before,
        and leave the replay buffer as it is: rows the agent flew itself and holds there already (self-imitation,
        Oh et al. 2018: the best of its own past rows as the demonstrations of TD3+BC's cloning term).  The new set's
        draws start again from the agent's demonstration seed, so the same row positions are drawn after every
        replacement (the positions, not the rows: those are the new ones)."""
        obs = np.asarray(obs, dtype=np.float32).reshape(-1, self.buffer.obs_dim)
        if obs.shape[0] == 0:
            raise ValueError("OffPolicyAgent.replace_demonstrations: no transitions given")
        self.demos = ReplayBuffer(
            self.buffer.obs_dim,
            self.buffer.act_dim,
            obs.shape[0],
            seed=self._demo_seed + 7919,
            device=self.buffer.device,
            reward_dim=self.buffer.reward_dim,
        )
        self.demos.add(obs, action, reward, next_obs, terminated)

    def _update(self) -> dict[str, float]:
        batch = self.buffer.sample_mixed(self.batch_size, self.demos, getattr(self.learner.cfg, "demo_fraction", 0.0))
        if self.demos is not None and getattr(self.learner.cfg, "bc_weight", 0.0) > 0:
            return self.learner.update(batch, demo=self.demos.sample(self.batch_size))
        return self.learner.update(batch)

    def observe(
        self, obs: Any, action: Any, reward: Any, next_obs: Any, terminated: Any, truncated: Any
    ) -> dict[str, float]:
        n = np.asarray(obs).reshape(-1, self.buffer.obs_dim).shape[0]
        # truncated is deliberately unused: only termination cuts the bootstrap.
        self.buffer.add(obs, action, reward, next_obs, terminated)
        self.env_steps += n
        if len(self.buffer) < max(self.learning_starts, self.batch_size):
            return {}
        return mean_metrics([self._update() for _ in range(self.schedule.due(n))])

    def state_dict(self, include_buffer: bool = False) -> dict[str, Any]:
        """Learner state, counters and RNG state; the replay buffer (large) only if asked."""
        sd: dict[str, Any] = {
            "learner": self.learner.state_dict(),
            "env_steps": self.env_steps,
            "num_updates": self.num_updates,
            "rng": self.rng.bit_generator.state,
            "update_schedule": self.schedule.state_dict(),
        }
        if include_buffer:
            sd["buffer"] = self.buffer.state_dict()
        if self.demos is not None:  # small (a few episodes), and what the BC term samples: always kept
            sd["demos"] = self.demos.state_dict()
        return sd

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Restore; without a saved buffer the current (e.g. empty) buffer is kept,
        so updates pause until it refills to ``max(learning_starts, batch_size)``."""
        self.learner.load_state_dict(sd["learner"])
        self.env_steps = int(sd["env_steps"])
        self.rng.bit_generator.state = sd["rng"]
        self.schedule.load_state_dict(sd.get("update_schedule"))
        if "buffer" in sd:
            self.buffer.load_state_dict(sd["buffer"])
        if "demos" in sd:
            self.demos = ReplayBuffer.from_state_dict(sd["demos"], self.buffer.device, self.buffer.reward_dim)
            if "buffer" not in sd:  # the replay buffer restarts empty: it starts with the demonstrations again
                self.buffer.add(*self.demos.rows())

    def save(self, path: str | os.PathLike[str], include_buffer: bool = False) -> None:
        atomic_save(self.state_dict(include_buffer), path)

    def load(self, path: str | os.PathLike[str]) -> None:
        self.load_state_dict(load_checkpoint(path, map_location=getattr(self.learner, "device", "cpu")))
