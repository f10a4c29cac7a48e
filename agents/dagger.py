"""DAgger: a policy network trained to imitate an expert on the states its own rollouts visit.

Ross, Gordon and Bagnell (2011).  Every transition the loop feeds is stored with the expert's action for
its observation (the expert is a function of the observation alone, given at construction, so a label exists
for any state the learner reaches: the states of behaviour cloning's covariate shift are exactly the ones it
aggregates).  Episode ``i`` of training is flown by the expert with probability ``beta_i = beta_decay ** i``
(``beta_0 = 1``: the first episode is pure demonstration), otherwise by the network (plus per-channel
exploration noise, when set).  Between rollouts the network regresses the aggregated labels: mean squared
error in standardised label units (each channel's label divided by its spread over the first episode's labels),
so a channel whose labels span 5 cm (a formation offset in an area of 40 m) is fitted as tightly, relative to
its spread, as one that spans the whole range.

Flat: ``act(obs (N, obs_dim) | (obs_dim,))``.  Multi-agent (``num_agents=K``): observations are
:class:`~swarm_env.array_env.MultiAgentObs` (the UAVs' own ``obs (K, obs_dim)`` or ``(B, K, obs_dim)``); one
network shared by every UAV takes its own observation with a one-hot agent id appended (or, with
``share=False``, one network per UAV) and outputs its own action: no UAV reads another's observation.

The agents see arrays only: the expert is a callable ``observations -> actions`` that ``train`` builds (for
SwarmCB :class:`swarm_env.controllers.demonstrator.EndfireDemonstrator`'s ``act_on_states`` /
``act_on_observations``); it is never called by ``act(explore=False)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from agents.base import mean_metrics
from agents.checkpoint import load_optimizer_state
from agents.planner import is_step_size
from swarm_env.slot import FORMATION_ACTION_DIM

__all__ = ["DAgger", "DAggerConfig", "NETWORKS", "PLACE_CODES"]

NETWORKS = ("mlp", "set")
PLACE_CODES = ("none", "fraction", "binary")


@dataclass
class DAggerConfig:
    """Hyper-parameters of :class:`DAgger`.

    hidden: units of the policy MLP's hidden layers (SiLU).  lr: Adam step size.  batch_size: rows per update.
    updates_per_step: gradient updates per stored transition row-batch (the loop's step), a number > 0.
    beta_decay: the expert flies training episode i with probability ``beta_decay ** i``.
    exploration_noise: std of the Gaussian noise added to each channel of the network's action when it flies
    a training episode, in units of that channel's label spread (0: none); capacity: the most (observation, label) rows kept (oldest dropped).
    lr_final, lr_decay_updates: the step size decays geometrically to ``lr_final`` over that many updates.
    model_weight: > 0 adds the analytic policy gradient through a differentiable reward model (flat only):
    the loss becomes ``MSE - model_weight * mean model(obs, pi(obs))`` on ``model_batch`` of the rows, the
    imitation term keeping the policy where the model's gradient is informative (BC-regularised, as
    Diffusion-QL regularises its Q loss).
    network: the multi-agent policy, 'mlp' (an MLP of the UAV's observation and its one-hot id) or 'set' (a
    permutation-invariant deep-sets actor over the other UAVs, no id: :class:`agents.set_policy.SetDAgger`, one
    network for any swarm size up to ``max_agents``); set_width: its per-UAV encoder's units; set_place: what the
    'set' policy reads of the UAV's place k in the agent order, for a teacher that assigns the places by name:
    'none', 'fraction' (``k / (K - 1)`` in [0, 1]) or 'binary' (k's ``ceil(log2(max_agents))`` binary digits);
    either is the same width at any K, unlike a one-hot id.
    label_weights: the squared error's weight per action channel of one UAV (in the formation mode: 3 translation,
    3 coarse offset, 3 fine offset, the phase, the weight), repeated over the UAVs of a flat row and normalised to a
    mean of 1; empty (default): equal.  For channels whose precision the reward needs more than the standardised
    error says (a clone's phase error of 0.013, 1.3 % of its label spread, costs 1.4 bps/Hz at K = 16).
    plan_candidates, plan_refine_steps: > 0 candidates put :class:`agents.planner.SlotPlanner` between the
    network and the env: every action the network flies, in training and in evaluation, is the best of its
    proposal and that many translations of it on the slot's reward model (``planner=``); the expert's labels are
    unchanged, so the network learns the teacher's formation in the states the planned swarm visits.  In the
    multi-agent settings the planner reads the global state and plans the swarm's joint action (centralised
    planning over decentralised proposals).
    plan_eval_refine_steps: the planner's refinement steps when the policy is evaluated (deployed); -1: as in
    training (``plan_refine_steps``).  plan_refine_lr: the refinement's Adam step size in action units
    (``SlotPlannerConfig.refine_lr``); plan_eval_refine_lr: the deployed policy's, None: ``plan_refine_lr``.
    plan_refine_vertical: False: the refinement, in training and deployed, never moves the swarm's vertical vote
    (``SlotPlannerConfig.refine_vertical``: the refined swarm otherwise ratchets down to the floor).
    plan_clip_vertical: the plan's vertical vote keeps the commanded formation inside the altitude range
    (``SlotPlannerConfig.clip_vertical``).
    plan_labels: the label of a state the network flew through the planner is the planner's plan, the action
    flown, instead of the expert's (expert iteration, Anthony et al. 2017: the planner, which reads the team
    reward of eq. (20) on the reward model, is the teacher, and the network learns to propose what it finds),
    except each UAV's horizontal translation (its first two channels), which keeps the expert's label: the
    planner draws it afresh every slot, and in units of a hovering teacher's spread its draws are noise that
    outweighs every other channel (a standardised error of 1.2-4.6 against the teacher's 0.01 when they were
    labels).  The states the expert flies keep the expert's labels.  It needs ``plan_candidates > 0`` and the
    formation mode; with ``plan_refine_steps`` the labels are the refined plans.  A run started from a clone
    keeps the clone's rows up to ``capacity`` (the newest), so a smaller ``capacity`` lets the plans' labels
    outweigh the teacher's.
    """

    hidden: tuple[int, ...] = (512, 512, 512)
    lr: float = 1e-3
    lr_final: float = 1e-4
    batch_size: int = 512
    updates_per_step: float = 1.0
    beta_decay: float = 0.5
    exploration_noise: float = 0.0
    capacity: int = 400_000
    lr_decay_updates: int = 20_000
    model_weight: float = 0.0
    model_batch: int = 64
    network: str = "mlp"
    set_width: int = 128
    max_agents: int = 32
    set_place: str = "none"
    label_weights: tuple[float, ...] = ()
    plan_candidates: int = 0
    plan_refine_steps: int = 0
    plan_eval_refine_steps: int = -1
    plan_labels: bool = False
    plan_refine_lr: float = 1e-2
    plan_eval_refine_lr: float | None = None
    plan_refine_vertical: bool = True
    plan_clip_vertical: bool = False

    def __post_init__(self) -> None:
        for name in ("plan_refine_vertical", "plan_clip_vertical"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"DAggerConfig.{name} must be a bool, got {getattr(self, name)!r}")
        for name in ("plan_candidates", "plan_refine_steps", "plan_eval_refine_steps"):
            value, floor = getattr(self, name), -1 if name == "plan_eval_refine_steps" else 0
            if isinstance(value, bool) or not isinstance(value, int) or value < floor:
                raise ValueError(f"DAggerConfig.{name} must be an integer >= {floor}, got {value!r}")
        if self.plan_candidates == 0 and (self.plan_refine_steps > 0 or self.plan_eval_refine_steps >= 0):
            raise ValueError(
                "DAggerConfig.plan_refine_steps / plan_eval_refine_steps refine the slot planner's plan: they need "
                f"plan_candidates > 0, got plan_candidates=0 with {self.plan_refine_steps} / {self.plan_eval_refine_steps}"
            )
        for name in ("plan_refine_lr", "plan_eval_refine_lr"):
            value = getattr(self, name)
            if not (value is None and name == "plan_eval_refine_lr") and not is_step_size(value):
                raise ValueError(f"DAggerConfig.{name} must be a finite number > 0, got {value!r}")
        if self.plan_labels and self.plan_candidates == 0:
            raise ValueError(
                "DAggerConfig.plan_labels labels states with the slot planner's plan: it needs plan_candidates > 0"
            )
        if any(not (isinstance(w, (int, float)) and math.isfinite(w) and w > 0) for w in self.label_weights):
            raise ValueError(f"DAggerConfig.label_weights must be finite numbers > 0, got {list(self.label_weights)}")
        if self.set_place not in PLACE_CODES:
            raise ValueError(f"DAggerConfig.set_place must be one of {PLACE_CODES}, got {self.set_place!r}")
        if self.network not in NETWORKS:
            raise ValueError(f"DAggerConfig.network must be one of {NETWORKS}, got {self.network!r}")
        if not self.hidden or any(h < 1 for h in self.hidden):
            raise ValueError(f"DAggerConfig.hidden must be positive layer sizes, got {self.hidden!r}")
        for name in ("lr", "lr_final", "updates_per_step"):
            if not getattr(self, name) > 0:
                raise ValueError(f"DAggerConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if not 0.0 <= self.beta_decay <= 1.0:
            raise ValueError(f"DAggerConfig.beta_decay must lie in [0, 1], got {self.beta_decay!r}")
        if self.exploration_noise < 0:
            raise ValueError(f"DAggerConfig.exploration_noise must be >= 0, got {self.exploration_noise!r}")
        if self.model_weight < 0:
            raise ValueError(f"DAggerConfig.model_weight must be >= 0, got {self.model_weight!r}")
        if isinstance(self.max_agents, bool) or not isinstance(self.max_agents, int) or self.max_agents < 2:
            raise ValueError(f"DAggerConfig.max_agents must be an integer >= 2, got {self.max_agents!r}")
        for name in ("batch_size", "capacity", "lr_decay_updates", "model_batch", "set_width"):
            if getattr(self, name) < 1:
                raise ValueError(f"DAggerConfig.{name} must be >= 1, got {getattr(self, name)!r}")


def _mlp(in_dim: int, out_dim: int, hidden: tuple[int, ...]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(in_dim, h), nn.SiLU()]
        in_dim = h
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class DAgger:
    """DAgger with an MLP policy (module docstring); the :class:`agents.base.Agent` interface."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        expert: Callable[[np.ndarray], np.ndarray],
        cfg: DAggerConfig | None = None,
        seed: int = 0,
        num_agents: int | None = None,
        share: bool = True,
        model: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None,
        planner: Any = None,
    ) -> None:
        if not callable(expert):
            raise ValueError(f"DAgger needs an expert callable observations -> actions, got {expert!r}")
        self.cfg = cfg = cfg or DAggerConfig()
        if cfg.model_weight > 0 and (model is None or num_agents is not None):
            raise ValueError(
                "DAgger: model_weight > 0 needs model=, a differentiable reward model of the flat "
                "observation and action (the flat setting)"
            )
        self.model = model
        if cfg.plan_candidates > 0 and planner is None:
            raise ValueError("DAgger: plan_candidates > 0 needs planner=, an agents.planner.SlotPlanner")
        self.planner = planner if cfg.plan_candidates > 0 else None
        self.eval_planner = None if self.planner is None else self.planner.evaluation_copy()
        self.obs_dim, self.act_dim, self.expert = obs_dim, act_dim, expert
        self.num_agents, self.share = num_agents, share
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        in_dim = obs_dim + (num_agents if (num_agents and share) else 0)
        count = num_agents if (num_agents and not share) else 1
        self.nets = self._networks(in_dim, count)
        self.optimiser = torch.optim.Adam(self.nets.parameters(), lr=cfg.lr)
        self.in_dim = in_dim
        weights = np.asarray(cfg.label_weights, dtype=np.float32)
        if len(weights) and act_dim % len(weights):
            raise ValueError(
                f"DAggerConfig.label_weights has {len(weights)} entries, which does not divide the action's "
                f"{act_dim} channels (give one per channel of a UAV's action)"
            )
        weights = np.tile(weights, act_dim // len(weights)) if len(weights) else np.ones(act_dim, dtype=np.float32)
        self.label_weights = torch.as_tensor(weights / weights.mean())
        # Standardisation of inputs and labels, fixed from the first episode's rows.
        self.obs_mean = self.obs_std = self.label_mean = self.label_std = None
        self.data_obs = np.zeros((cfg.capacity, count, in_dim), dtype=np.float32)
        self.data_label = np.zeros((cfg.capacity, count, act_dim), dtype=np.float32)
        self.size = self.pointer = 0
        self.num_updates = 0
        self.last_model_reward: float | None = None
        self.episodes = 0
        self._update_credit = 0.0
        self.expert_flies = True  # episode 0

    def _networks(self, in_dim: int, count: int) -> nn.ModuleList:
        """The policy networks: ``count`` MLPs of rows ``in_dim`` long."""
        return nn.ModuleList([_mlp(in_dim, self.act_dim, self.cfg.hidden) for _ in range(count)])

    # --------------------------------------------------------------------- inputs
    def _rows(self, observation: Any) -> tuple[np.ndarray, tuple[int, ...]]:
        """``(rows (N, count, in_dim), leading shape of the action)`` from an observation."""
        if self.num_agents is None:
            obs = np.asarray(observation, dtype=np.float32)
            lead = obs.shape[:-1]
            return obs.reshape(-1, 1, self.obs_dim), lead
        obs = np.asarray(observation.obs, dtype=np.float32)
        lead = obs.shape[:-1]  # (K,) or (B, K)
        obs = obs.reshape(-1, self.num_agents, self.obs_dim)
        if self.share:
            ids = np.broadcast_to(np.eye(self.num_agents, dtype=np.float32), obs.shape[:1] + (self.num_agents,) * 2)
            return np.concatenate([obs, ids], axis=-1).reshape(-1, 1, self.in_dim), lead
        return obs, lead

    def _labels(self, observation: Any) -> np.ndarray:
        """The expert's actions as rows ``(N, count, act_dim)``."""
        if self.num_agents is None:
            obs = np.asarray(observation, dtype=np.float32).reshape(-1, self.obs_dim)
            return np.asarray(self.expert(obs), dtype=np.float32).reshape(-1, 1, self.act_dim)
        obs = np.asarray(observation.obs, dtype=np.float32).reshape(-1, self.num_agents, self.obs_dim)
        labels = np.asarray(self.expert(obs), dtype=np.float32)
        return labels.reshape(-1, 1, self.act_dim) if self.share else labels

    def _forward(self, rows: torch.Tensor) -> torch.Tensor:
        """Standardised rows ``(N, count, in_dim)`` -> standardised outputs ``(N, count, act_dim)``."""
        if len(self.nets) == 1:
            return self.nets[0](rows)
        return torch.stack([net(rows[:, i]) for i, net in enumerate(self.nets)], dim=1)

    def seed_evaluation(self) -> None:
        """Restart the evaluation planner's streams (the deterministic network draws no noise; the Agent
        protocol's optional hook)."""
        if self.eval_planner is not None:
            self.eval_planner.restart()

    # ------------------------------------------------------------------------ act
    def act(self, observation: Any, explore: bool) -> np.ndarray:
        """Actions in [-1, 1] shaped like the observation's leading dimensions (module docstring)."""
        rows, lead = self._rows(observation)
        if explore and self.expert_flies:
            actions = self._labels(observation)
        else:
            actions = self.policy(rows)
            if explore and self.cfg.exploration_noise > 0 and self.label_std is not None:
                # per channel, in units of each channel's label spread: 0.1 moves a formation offset by
                # millimetres and the swarm translation by metres, each by a tenth of what it varies by
                actions = actions + self.rng.normal(0.0, self.cfg.exploration_noise, actions.shape) * self.label_std
            if self.planner is not None:  # the planner clips its proposals itself
                actions = self._plan(self.planner if explore else self.eval_planner, observation, rows, actions)
        return np.clip(actions, -1.0, 1.0).astype(np.float32).reshape(lead + (self.act_dim,))

    def _plan(self, planner: Any, observation: Any, rows: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``actions`` (shaped like :meth:`policy`'s) planned on the flat state: the observation in the flat
        setting, the global state of a multi-agent one (the joint action, UAV by UAV)."""
        if self.num_agents is None:
            states = rows.reshape(len(rows), -1)
        else:
            states = np.asarray(observation.state, dtype=np.float64).reshape(-1, np.shape(observation.state)[-1])
        joint = actions.reshape(len(states), -1)
        return planner.plan(states, joint).reshape(actions.shape)

    def policy(self, rows: np.ndarray) -> np.ndarray:
        """The network's actions ``(N, count, act_dim)`` for rows ``(N, count, in_dim)`` (no noise)."""
        if self.obs_mean is None:
            return np.zeros(rows.shape[:2] + (self.act_dim,), dtype=np.float32)
        with torch.no_grad():
            x = torch.as_tensor((rows - self.obs_mean) / self.obs_std)
            y = self._forward(x).numpy() * self.label_std + self.label_mean
        return y

    # -------------------------------------------------------------------- observe
    def observe(
        self, obs: Any, action: Any, reward: Any, next_obs: Any, terminated: Any, truncated: Any
    ) -> dict[str, float]:
        """Store ``obs`` with the expert's label; at the end of an episode pick who flies the next one;
        run the updates due.  Returns the mean ``bc_loss`` of the updates run (``{}`` if none)."""
        rows, _ = self._rows(obs)
        labels = self._labels(obs)
        if self.cfg.plan_labels and not self.expert_flies:  # the action flown is the planner's plan
            plan = np.asarray(action, dtype=np.float32).reshape(labels.shape[:2] + (-1, FORMATION_ACTION_DIM))
            plan[..., :2] = labels.reshape(plan.shape)[..., :2]
            labels = plan.reshape(labels.shape)
        idx = (self.pointer + np.arange(len(rows))) % self.cfg.capacity  # a ring: the oldest rows go first
        self.data_obs[idx], self.data_label[idx] = rows, labels
        self.pointer = int((self.pointer + len(rows)) % self.cfg.capacity)
        self.size = min(self.size + len(rows), self.cfg.capacity)
        if bool(np.all(np.logical_or(terminated, truncated))):
            self.episodes += 1
            self.expert_flies = bool(self.rng.random() < self.cfg.beta_decay**self.episodes)
            if self.obs_mean is None:
                self._fix_standardisation()
        if self.obs_mean is None:
            return {}
        self._update_credit += self._updates_per_step()
        losses = []
        while self._update_credit >= 1.0:
            self._update_credit -= 1.0
            losses.append({"bc_loss": self.update()})
            if self.last_model_reward is not None:
                losses[-1]["q_mean"] = self.last_model_reward  # the model's expected team reward of pi
        return mean_metrics(losses) if losses else {}

    def _updates_per_step(self) -> float:
        return self.cfg.updates_per_step

    def _fix_standardisation(self) -> None:
        obs = self.data_obs[: self.size].reshape(-1, self.in_dim)
        labels = self.data_label[: self.size].reshape(-1, self.act_dim)
        self.obs_mean, self.obs_std = obs.mean(axis=0), np.maximum(obs.std(axis=0), 1e-3)
        self.label_mean, self.label_std = labels.mean(axis=0), np.maximum(labels.std(axis=0), 1e-2)

    def update(self) -> float:
        """One Adam step of the standardised squared error on a random batch of the aggregated rows."""
        cfg = self.cfg
        frac = min(self.num_updates / cfg.lr_decay_updates, 1.0)
        for group in self.optimiser.param_groups:  # geometric decay lr -> lr_final: fine last digits
            group["lr"] = cfg.lr * (cfg.lr_final / cfg.lr) ** frac
        idx = self.rng.integers(0, self.size, min(cfg.batch_size, self.size))
        x = torch.as_tensor((self.data_obs[idx] - self.obs_mean) / self.obs_std)
        y = torch.as_tensor((self.data_label[idx] - self.label_mean) / self.label_std)
        loss = (((self._forward(x) - y) ** 2) * self.label_weights).mean()
        model_reward = None
        if cfg.model_weight > 0:
            rows = x[: cfg.model_batch]
            actions = self._forward(rows) * torch.as_tensor(self.label_std) + torch.as_tensor(self.label_mean)
            obs = rows * torch.as_tensor(self.obs_std) + torch.as_tensor(self.obs_mean)
            model_reward = self.model(
                obs.reshape(len(rows), -1), torch.clamp(actions, -1.0, 1.0).reshape(len(rows), -1)
            ).mean()
            loss = loss - cfg.model_weight * model_reward.to(loss.dtype)
        self.optimiser.zero_grad()
        loss.backward()
        self.optimiser.step()
        self.num_updates += 1
        self.last_model_reward = None if model_reward is None else float(model_reward.detach())
        return float(loss.detach())

    # --------------------------------------------------------------- checkpoints
    def state_dict(self, include_buffer: bool = False) -> dict[str, Any]:
        """Networks, optimiser, standardisation, counters and RNG states; the aggregated rows with
        ``include_buffer`` (DAgger's data set is its memory: without it a resumed run re-aggregates)."""
        sd: dict[str, Any] = {
            "nets": self.nets.state_dict(),
            "optimiser": self.optimiser.state_dict(),
            "standardisation": [self.obs_mean, self.obs_std, self.label_mean, self.label_std],
            "num_updates": self.num_updates,
            "episodes": self.episodes,
            "expert_flies": self.expert_flies,
            "update_credit": self._update_credit,
            "rng": self.rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
        }
        if include_buffer:
            sd["data"] = (self.data_obs[: self.size], self.data_label[: self.size], self.pointer)
        if self.planner is not None:
            sd["planner"] = self.planner.state_dict()
        if self.model is not None:
            sd["model_generator"] = self.model.generator.get_state()
        return sd

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        self.nets.load_state_dict(sd["nets"])
        load_optimizer_state(self.optimiser, sd["optimiser"])
        self.obs_mean, self.obs_std, self.label_mean, self.label_std = sd["standardisation"]
        self.num_updates, self.episodes = int(sd["num_updates"]), int(sd["episodes"])
        self.expert_flies, self._update_credit = bool(sd["expert_flies"]), float(sd["update_credit"])
        self.rng.bit_generator.state = sd["rng"]
        torch.set_rng_state(sd["torch_rng"])
        # a run started from a clone (init_from) that had no planner or model starts their streams at its seed
        if self.planner is not None and "planner" in sd:
            self.planner.load_state_dict(sd["planner"])
        if self.model is not None and "model_generator" in sd:
            self.model.generator.set_state(sd["model_generator"])
        if "data" in sd:
            obs, labels, pointer = sd["data"]
            pointer = int(pointer)
            if len(obs) > self.cfg.capacity or (len(obs) < self.cfg.capacity and pointer != len(obs)):
                # another ring than the saved one (a run started from a clone with its own capacity): the rows in
                # order, oldest first, the newest that fit; the same ring resumes as it was
                order = np.roll(np.arange(len(obs)), -pointer)[-self.cfg.capacity :]
                obs, labels, pointer = obs[order], labels[order], len(order)
            self.size, self.pointer = len(obs), pointer % self.cfg.capacity
            self.data_obs[: self.size], self.data_label[: self.size] = obs, labels

    @property
    def has_demonstrations(self) -> bool:
        return False
