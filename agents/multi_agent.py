"""Multi-agent TD3-family learners: one actor per UAV, centralised or independent critics.

Both learners take observations as a pair ``(state (S,), obs (K, D))``: the
global state for centralised critics and each UAV's own observation for its
actor.  Acting only ever reads ``obs``: execution is decentralised, UAV k's
action depends on row k alone.

- :class:`CTDETD3` (``setting="ctde"``): K actors (one shared network with a
  one-hot agent id appended, or K networks) and twin critics on the global
  state and the joint action.  Each agent's actor loss is MADDPG's:
  ``-Q1(s, a_1, .., pi_k(o_k), .., a_K)`` with the other agents' actions taken
  from the batch.  We chose that over replacing every action by the current
  policies at once (``-Q1(s, pi(o))``) because each agent's gradient then
  measures its own contribution against what its teammates actually did,
  which is the credit-assignment question the comparison asks.
- :class:`IndependentTD3` (``setting="independent"``): each UAV is its own
  TD3 learner whose critics see only its observation and action; with sharing,
  one learner (one-hot id appended) learns from every UAV's transitions.

TD3 mechanics are the single-agent learner's: target smoothing on every
agent's target action, delayed actor updates, soft target updates, the same
:class:`TwinCritic`, :class:`ReplayBuffer` and Adam set-up, the same
update-to-data schedule (:class:`agents.base.UpdateSchedule`: ``updates_per_step``
may be a fraction) and the same split of noise streams (evaluation's diffusion
chains draw from an evaluation generator, never from the training one).
"""

from __future__ import annotations

import copy
from typing import Any, Callable, Sequence

import numpy as np
import torch
from torch import nn

from agents.base import UpdateSchedule, evaluation_seed, mean_metrics
from agents.buffer import EpisodeReturns, ReplayBuffer
from agents.checkpoint import load_optimizer_state
from agents.networks import twin_critic
from agents.residual import (
    bc_error,
    bc_reach,
    bc_weight_at,
    bound,
    channel_mask,
    channel_scale,
    on_base,
    set_residual_ramp,
)
from agents.td3 import (
    TD3,
    TD3Config,
    _adam,
    _takes_generator,
    actor_value,
    critic_step,
    normalised_q_loss,
    smoothed_target_action,
    td_target,
)

#: ``(in_dim, act_dim) -> actor module``: how a multi-agent learner builds each actor.
ActorFactory = Callable[[int, int], nn.Module]


class SwarmActors(nn.Module):
    """K per-agent actors: ``forward(obs (B, K, D)) -> actions (B, K, A)``.

    ``share=True``: one network for all agents, whose input is the agent's
    observation with its one-hot id appended (``D + K``); ``share=False``: K
    independent networks on ``D`` inputs.
    """

    def __init__(self, make_actor: ActorFactory, num_agents: int, obs_dim: int, act_dim: int, share: bool) -> None:
        super().__init__()
        self.num_agents, self.obs_dim, self.act_dim, self.share = num_agents, obs_dim, act_dim, share
        if share:
            self.nets = nn.ModuleList([make_actor(obs_dim + num_agents, act_dim)])
        else:
            self.nets = nn.ModuleList([make_actor(obs_dim, act_dim) for _ in range(num_agents)])
        self.register_buffer("agent_ids", torch.eye(num_agents))
        self._gen_kw = _takes_generator(self.nets[0])

    def _run(self, net: nn.Module, x: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        return net(x, generator=generator) if self._gen_kw else net(x)

    def _shared_input(self, obs: torch.Tensor) -> torch.Tensor:
        """``(B, K, D)`` -> ``(B * K, D + K)``: each UAV's observation with its one-hot id, the shared network's rows."""
        b, k, d = obs.shape
        return torch.cat([obs, self.agent_ids.expand(b, k, k)], dim=-1).reshape(b * k, d + k)

    def forward(self, obs: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        b, k, _ = obs.shape
        if self.share:
            return self._run(self.nets[0], self._shared_input(obs), generator).reshape(b, k, self.act_dim)
        return torch.stack([self._run(self.nets[i], obs[:, i], generator) for i in range(k)], dim=1)

    def base_actions(self, obs: torch.Tensor) -> torch.Tensor:
        """``(B, K, A)``: the frozen base policy's actions under residual actors (:class:`agents.residual.ResidualActor`);
        ValueError where the actors have no base."""
        if not all(hasattr(net, "base") for net in self.nets):
            raise ValueError("base_actions: the actors are not residuals on a base policy (no residual_base)")
        b, k, _ = obs.shape
        with torch.no_grad():
            if self.share:
                return self.nets[0].base(self._shared_input(obs)).reshape(b, k, self.act_dim)
            return torch.stack([self.nets[i].base(obs[:, i]) for i in range(k)], dim=1)

    def agent_parameters(self, agent: int) -> list[nn.Parameter]:
        """The trainable parameters that produce ``agent``'s action (a frozen base policy's are left out)."""
        return [p for p in self.nets[0 if self.share else agent].parameters() if p.requires_grad]


class _MultiAgentBase:
    """Warm-up, replay and counters shared by both multi-agent learners."""

    def __init__(
        self,
        num_agents: int,
        obs_dim: int,
        state_dim: int,
        act_dim: int,
        cfg: TD3Config,
        updates_per_step: float,
        seed: int,
    ) -> None:
        UpdateSchedule(updates_per_step, type(self).__name__)  # validate before building any network
        self.num_agents, self.obs_dim, self.state_dim, self.act_dim = num_agents, obs_dim, state_dim, act_dim
        self.cfg = cfg
        self.updates_per_step = updates_per_step
        self.rng = np.random.default_rng(seed + 1)
        self.env_steps = 0

    def _split(self, observation: Any) -> tuple[np.ndarray, np.ndarray, bool]:
        """``(state (B, S), obs (B, K, D), batched)`` from one env's or B envs' observation."""
        state, obs = observation
        obs = np.asarray(obs, dtype=np.float32)
        batched = obs.ndim == 3
        obs = obs.reshape(-1, *obs.shape[-2:])
        if obs.shape[1:] != (self.num_agents, self.obs_dim):
            raise ValueError(
                f"obs must have shape ([B,] {self.num_agents}, {self.obs_dim}), got {np.shape(observation[1])}"
            )
        return np.asarray(state, dtype=np.float32).reshape(obs.shape[0], self.state_dim), obs, batched

    def _warming_up(self) -> bool:
        return self.env_steps < self.cfg.learning_starts

    @property
    def has_demonstrations(self) -> bool:
        return bool(getattr(self, "_demos", None))

    def _bc(self) -> bool:
        return self.cfg.bc_weight > 0 and self.has_demonstrations

    def _demo_rows(self, observation: Any, action: Any, reward: Any, next_observation: Any, terminated: Any):
        """Demonstrated transitions as ``(state, obs, action (N, K, A), reward (N,), next_state, next_obs, done (N,))``."""
        state, obs, _ = self._split(observation)
        next_state, next_obs, _ = self._split(next_observation)
        n = obs.shape[0]
        if n == 0:
            raise ValueError(f"{type(self).__name__}.add_demonstrations: no transitions given")
        reward = np.asarray(reward, dtype=np.float32).reshape(n, -1).mean(axis=1)
        return (
            state,
            obs,
            np.asarray(action, dtype=np.float32).reshape(n, self.num_agents, self.act_dim),
            reward,
            next_state,
            next_obs,
            np.asarray(terminated, dtype=np.float32).reshape(n),
        )

    def _random_actions(self, n: int) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, (n, self.num_agents, self.act_dim)).astype(np.float32)


class CTDETD3(_MultiAgentBase):
    """Centralised twin critics ``Q(s, a_1..a_K)``, decentralised actors ``pi_k(o_k)``.

    With ``per_agent_reward`` (difference rewards) the critics also take the
    agent's one-hot id and learn each agent's own return ``Q_k``; otherwise
    one team Q.  Replay stores ``(s, o_1..o_K)`` as one row.
    """

    def __init__(
        self,
        num_agents: int,
        obs_dim: int,
        state_dim: int,
        act_dim: int,
        make_actor: ActorFactory,
        cfg: TD3Config | None = None,
        share: bool = True,
        per_agent_reward: bool = False,
        updates_per_step: float = 1,
        seed: int = 0,
        device: str | torch.device = "cpu",
        critic_layout: tuple | None = None,
        planner: Any = None,
        model: Any = None,
    ) -> None:
        cfg = cfg or TD3Config()
        super().__init__(num_agents, obs_dim, state_dim, act_dim, cfg, updates_per_step, seed)
        if cfg.plan_candidates > 0 and planner is None:
            raise ValueError("CTDETD3: plan_candidates > 0 needs planner=, an agents.planner.SlotPlanner")
        if cfg.model_weight > 0 and model is None:
            raise ValueError("CTDETD3: model_weight > 0 needs model=, a swarm_env.reward_model.FormationRewardModel")
        self.planner = planner if cfg.plan_candidates > 0 else None
        self.eval_planner = None if self.planner is None else self.planner.evaluation_copy()
        self.model = model if cfg.model_weight > 0 else None
        self.device = torch.device(device)
        self.per_agent_reward = per_agent_reward
        k = num_agents
        with torch.random.fork_rng(devices=[]):  # seeded init without touching the global RNG
            torch.manual_seed(seed + 1)
            self.actors = SwarmActors(make_actor, k, obs_dim, act_dim, share).to(self.device)
            torch.manual_seed(seed)
            critic_in = state_dim + (k if per_agent_reward else 0)
            if critic_layout is not None and per_agent_reward:  # the agent's one-hot id follows the state
                uav_index, global_index = critic_layout
                ids = np.arange(state_dim, critic_in)
                critic_layout = (uav_index, np.concatenate([np.asarray(global_index), ids]))
            self.critic = twin_critic(
                cfg.critic_arch,
                critic_in,
                k * act_dim,
                cfg.critic_hidden,
                cfg.twin,
                cfg.critic_layer_norm,
                critic_layout,
                cfg.wrap_channels,
            ).to(self.device)
        self.actors_target = copy.deepcopy(self.actors).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        groups = [self.actors.agent_parameters(0)] if share else [self.actors.agent_parameters(i) for i in range(k)]
        self.actor_opts = [_adam(g, cfg.actor_lr) for g in groups]
        self.critic_opt = _adam(self.critic.parameters(), cfg.critic_lr)
        trained = [p.requires_grad for p in self.actors.parameters()]  # a frozen base has no target to track
        self._online = [p for p in self.actors.parameters() if p.requires_grad] + list(self.critic.parameters())
        self._target = [p for p, t in zip(self.actors_target.parameters(), trained) if t] + list(
            self.critic_target.parameters()
        )
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self._eval_seed = evaluation_seed(seed)
        self.eval_generator = torch.Generator(device=self.device).manual_seed(self._eval_seed)
        self.schedule = UpdateSchedule(updates_per_step, "CTDETD3")
        self.buffer = ReplayBuffer(
            state_dim + k * obs_dim,
            k * act_dim,
            cfg.buffer_capacity,
            seed=seed,
            device=self.device,
            reward_dim=k if per_agent_reward else 1,
        )
        self._demos: ReplayBuffer | None = None
        self.n_step = cfg.n_step if cfg.n_step > 1 else 0
        if (cfg.return_floor or self.n_step) and per_agent_reward:
            raise ValueError(
                "TD3Config.return_floor and n_step read a team critic's returns: not with per_agent_reward"
            )
        tracked = cfg.return_floor or self.n_step
        self._returns = EpisodeReturns(self.buffer, cfg.gamma, self.n_step) if tracked else None
        self._seed = seed
        self.num_updates = 0
        self.noise_scale = channel_scale(cfg.noise_scale, act_dim, self.device)  # one agent's channels
        self.wrap = channel_mask(cfg.wrap_channels, act_dim, self.device)
        self.bc_reach = bc_reach(cfg, act_dim, self.device)
        set_residual_ramp((self.actors, self.actors_target), cfg, 0)

    # ----------------------------------------------------------------- acting
    def act(self, observation: Any, explore: bool) -> np.ndarray:
        """``(K, A)`` actions in [-1, 1] (``(B, K, A)`` for B envs); row k from UAV k's own observation."""
        state, obs, batched = self._split(observation)
        if explore and self._warming_up():
            a = self._random_actions(obs.shape[0])
        else:
            with torch.inference_mode():
                t = self.actors(
                    torch.as_tensor(obs, device=self.device),
                    generator=self.generator if explore else self.eval_generator,
                )
                if explore and self.cfg.exploration_noise > 0:
                    noise = self.cfg.exploration_noise * torch.randn(
                        t.shape, generator=self.generator, device=self.device
                    )
                    t = t + (noise if self.noise_scale is None else noise * self.noise_scale)
                a = bound(t, self.wrap).cpu().numpy()
        if self.planner is not None:
            planner = self.planner if explore else self.eval_planner
            a = planner.plan(state, a.reshape(len(a), -1)).reshape(a.shape)
        return a if batched else a[0]

    def seed_evaluation(self) -> None:
        """Restart the evaluation noise stream (see :meth:`agents.td3.TD3.seed_evaluation`) and the evaluation
        planner's."""
        self.eval_generator.manual_seed(self._eval_seed)
        if self.eval_planner is not None:
            self.eval_planner.restart()

    def observe(
        self, observation: Any, action: Any, reward: Any, next_observation: Any, terminated: Any, truncated: Any
    ) -> dict[str, float]:
        """Store one env step (or B); once warm, ``floor(M * updates_per_step)`` updates after M env steps.
        ``reward``: the team reward (scalar, or (K,) of equal values) or per-agent (K,); (B,) / (B, K) for B envs."""
        state, obs, batched = self._split(observation)
        next_state, next_obs, _ = self._split(next_observation)
        n = obs.shape[0]
        reward = np.asarray(reward, dtype=np.float32).reshape(n, -1)
        stored = reward if self.per_agent_reward else reward.mean(axis=1)
        rows = self.buffer.add(
            np.concatenate([state, obs.reshape(n, -1)], axis=1),
            np.asarray(action).reshape(n, -1),
            stored,
            np.concatenate([next_state, next_obs.reshape(n, -1)], axis=1),
            np.asarray(terminated, dtype=np.float32).reshape(n),
        )
        if self._returns is not None:
            self._returns.track(rows, stored, np.logical_or(terminated, truncated))
        self.env_steps += n
        if len(self.buffer) < max(self.cfg.learning_starts, self.cfg.batch_size):
            return {}
        bs, fraction = self.cfg.batch_size, self.cfg.demo_fraction
        return mean_metrics(
            [
                self.update(
                    self.buffer.sample_mixed(bs, self._demos, fraction), self._demos.sample(bs) if self._bc() else None
                )
                for _ in range(self.schedule.due(n))
            ]
        )

    def add_demonstrations(
        self, observation: Any, action: Any, reward: Any, next_observation: Any, terminated: Any
    ) -> None:
        """Store demonstrated transitions (``observation = (state (N, S), obs (N, K, D))``, the team reward):
        in the replay buffer (DDPGfD) and in a buffer of their own that the behaviour-cloning term
        (``bc_weight > 0``) samples; not counted as env steps.  Team-reward critics only."""
        if self.per_agent_reward:
            raise ValueError("CTDETD3.add_demonstrations: demonstrations carry the team reward, not difference rewards")
        state, obs, action, reward, next_state, next_obs, done = self._demo_rows(
            observation, action, reward, next_observation, terminated
        )
        n = obs.shape[0]
        rows = (
            np.concatenate([state, obs.reshape(n, -1)], 1),
            action.reshape(n, -1),
            reward,
            np.concatenate([next_state, next_obs.reshape(n, -1)], 1),
            done,
        )
        self.buffer.add(*rows)
        if self._demos is None:
            self._demos = ReplayBuffer(
                self.buffer.obs_dim, self.buffer.act_dim, n, seed=self._seed + 7919, device=self.device
            )
        self._demos.add(*rows)

    # --------------------------------------------------------------- learning
    def _unpack(self, flat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b = flat.shape[0]
        return flat[:, : self.state_dim], flat[:, self.state_dim :].reshape(b, self.num_agents, self.obs_dim)

    def _critic_input(self, state: torch.Tensor) -> torch.Tensor:
        """``(B, S)`` -> ``(B, S)`` (team Q) or ``(B * K, S + K)`` (per-agent Q, agent-major)."""
        if not self.per_agent_reward:
            return state
        b, k = state.shape[0], self.num_agents
        ids = self.actors.agent_ids
        return torch.cat([state.unsqueeze(0).expand(k, b, -1), ids[:, None, :].expand(k, b, k)], -1).reshape(k * b, -1)

    def update(self, batch: dict[str, torch.Tensor], demo: dict[str, torch.Tensor] | None = None) -> dict[str, float]:
        """One critic step; every ``policy_delay`` calls an actor step (with the behaviour-cloning term on
        ``demo``, a batch of demonstrated rows, when ``bc_weight > 0``) and the soft target update."""
        cfg, k = self.cfg, self.num_agents
        state, obs = self._unpack(batch["obs"])
        next_state, next_obs = self._unpack(batch["next_obs"])
        action, reward, done = batch["action"], batch["reward"], batch["done"]
        b = state.shape[0]
        reps = k if self.per_agent_reward else 1
        with torch.no_grad():
            # Smoothing noise on every agent's target action.
            next_act = smoothed_target_action(
                self.actors_target(next_obs, generator=self.generator), cfg, self.generator, self.noise_scale, self.wrap
            )
            next_joint = next_act.reshape(b, k * self.act_dim).repeat(reps, 1)
            r = reward.T.reshape(-1) if self.per_agent_reward else reward
            y = td_target(
                self.critic_target, self._critic_input(next_state), next_joint, r, done.repeat(reps), cfg.gamma
            )
            if self.n_step:
                y = torch.where(batch["nstep_discount"] > 0, self._n_step_target(batch), y)
            if cfg.return_floor:
                y = torch.maximum(y, batch["return_floor"])
        info = critic_step(self.critic, self.critic_opt, self._critic_input(state), action.repeat(reps, 1), y)
        self.num_updates += 1
        set_residual_ramp((self.actors, self.actors_target), cfg, self.num_updates)
        if self.num_updates % cfg.policy_delay == 0:
            loss = self.actor_step(state, obs, action, range(k), demo=demo, info=info)
            if loss is not None:
                info["actor_loss"] = loss
            with torch.no_grad():
                torch._foreach_lerp_(self._target, self._online, cfg.tau)
        return info

    def _n_step_target(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """``(B,)`` the n-step target of ``batch``'s rows (:attr:`TD3Config.n_step`): their measured n-step return
        plus ``gamma^m`` times the target critics' smoothed value at the state m slots on."""
        tail_state, tail_obs = self._unpack(batch["nstep_next_obs"])
        tail_act = smoothed_target_action(
            self.actors_target(tail_obs, generator=self.generator),
            self.cfg,
            self.generator,
            self.noise_scale,
            self.wrap,
        )
        joint = tail_act.reshape(len(tail_state), self.num_agents * self.act_dim)
        return td_target(
            self.critic_target, tail_state, joint, batch["nstep_return"], batch["nstep_done"], batch["nstep_discount"]
        )

    def actor_step(
        self,
        state: torch.Tensor,
        obs: torch.Tensor,
        action: torch.Tensor,
        agents: Sequence[int],
        demo: dict[str, torch.Tensor] | None = None,
        info: dict[str, float] | None = None,
    ) -> float | None:
        """One actor step for ``agents``: agent i ascends ``Q1(s, a_-i from the batch, pi_i(o_i))``
        (with ``demo`` and ``bc_weight > 0``: ``-Q / mean|Q| + bc_weight * mean (pi(o_d) - a_d)^2``, as
        :class:`agents.td3.TD3`; ``bc_loss`` goes into ``info``).  Within the first ``critic_warmup`` updates
        the Q term is left out: the step is the behaviour-cloning term alone, or none.

        Returns the mean actor loss (None: no step).  Without sharing, only the listed agents'
        networks receive gradients and optimiser steps.
        """
        k, b, a_dim = self.num_agents, state.shape[0], self.act_dim
        agents = list(agents)
        use_q = self.num_updates > self.cfg.critic_warmup
        bc_weight = bc_weight_at(self.cfg, self.num_updates) if demo is not None else 0.0
        if not (use_q or bc_weight > 0):
            return None
        loss = torch.zeros((), device=self.device)
        if use_q:
            pi = self.actors(obs, generator=self.generator)  # (B, K, A)
            batch_joint = action.reshape(b, k, a_dim)
            losses, q_policy = [], []
            for i in agents:
                joint = torch.cat([batch_joint[:, :i], pi[:, i : i + 1], batch_joint[:, i + 1 :]], dim=1)
                if self.per_agent_reward:
                    ids = self.actors.agent_ids[i].expand(b, k)
                    critic_in = torch.cat([state, ids], -1)
                else:
                    critic_in = state
                q = actor_value(self.critic, critic_in, joint.reshape(b, k * a_dim), self.cfg.actor_objective)
                losses.append(normalised_q_loss(q) if bc_weight > 0 else -q.mean())
                q_policy.append(q.mean().item())
            loss = torch.stack(losses).mean()
            if info is not None:
                info["q_policy"] = float(np.mean(q_policy))
            if self.model is not None:
                model_reward = self._model_reward(state, pi, batch_joint)
                loss = loss - self.cfg.model_weight * model_reward.to(loss.dtype)
                if info is not None:
                    info["model_reward"] = model_reward.item()
        if bc_weight > 0:
            _, d_obs = self._unpack(demo["obs"].to(self.device))
            if self.cfg.bc_target == "base":
                d_act = self.actors.base_actions(d_obs)
            else:
                d_act = demo["action"].to(self.device).reshape(-1, k, a_dim)
            pi_d = self.actors(d_obs, generator=self.generator)
            bc = bc_error(pi_d[:, agents], d_act[:, agents], self.bc_reach)
            loss = loss + bc_weight * bc
            if info is not None:
                info["bc_loss"] = bc.item()
        params = [p for g in ([0] if self.actors.share else agents) for p in self.actors.agent_parameters(g)]
        grads = torch.autograd.grad(loss, params)  # no critic gradients are computed or left behind
        for p, g in zip(params, grads):
            p.grad = g
        for g in [0] if self.actors.share else agents:
            self.actor_opts[g].step()
            self.actor_opts[g].zero_grad(set_to_none=True)
        return loss.item()

    def _model_reward(self, state: torch.Tensor, pi: torch.Tensor, flown: torch.Tensor) -> torch.Tensor:
        """The reward model's mean expected team reward per slot of the actors' joint action ``pi (B, K, A)``
        in the batch's states; with a planner, the swarm's horizontal translation is the one it flew (``flown``),
        since the planner, not the actors, chose it."""
        if self.planner is not None:
            pi = torch.cat([flown[..., :2], pi[..., 2:]], dim=-1)
        return self.model(state, pi.reshape(len(pi), -1)).mean()

    # ------------------------------------------------------------ checkpoints
    def state_dict(self, include_buffer: bool = False) -> dict[str, Any]:
        sd = {
            "actors": self.actors.state_dict(),
            "actors_target": self.actors_target.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_opts": [o.state_dict() for o in self.actor_opts],
            "critic_opt": self.critic_opt.state_dict(),
            "generator": self.generator.get_state(),
            "rng": self.rng.bit_generator.state,
            "num_updates": self.num_updates,
            "env_steps": self.env_steps,
            "eval_seed": self._eval_seed,
            "update_schedule": self.schedule.state_dict(),
        }
        if include_buffer:
            sd["buffer"] = self.buffer.state_dict()
        if self._demos is not None:
            sd["demos"] = self._demos.state_dict()
        if self.planner is not None:
            sd["planner"] = self.planner.state_dict()
        if self.model is not None:
            sd["model_generator"] = self.model.generator.get_state()
        return sd

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        if self.planner is not None and "planner" in sd:
            self.planner.load_state_dict(sd["planner"])
        if self.model is not None and "model_generator" in sd:
            self.model.generator.set_state(sd["model_generator"])
        for name in ("actors", "actors_target", "critic", "critic_target"):
            getattr(self, name).load_state_dict(sd[name])
        for opt, osd in zip(self.actor_opts, sd["actor_opts"]):
            load_optimizer_state(opt, osd)
        load_optimizer_state(self.critic_opt, sd["critic_opt"])
        self.generator.set_state(sd["generator"])
        self.rng.bit_generator.state = sd["rng"]
        self.num_updates, self.env_steps = int(sd["num_updates"]), int(sd["env_steps"])
        set_residual_ramp((self.actors, self.actors_target), self.cfg, self.num_updates)
        self._eval_seed = int(sd.get("eval_seed", self._eval_seed))  # older checkpoints: keep this learner's
        self.seed_evaluation()
        self.schedule.load_state_dict(sd.get("update_schedule"))
        if "buffer" in sd:
            self.buffer.load_state_dict(sd["buffer"])
        if "demos" in sd:
            self._demos = ReplayBuffer.from_state_dict(sd["demos"], self.device)
            if "buffer" not in sd:  # the replay buffer restarts empty: it starts with the demonstrations again
                self.buffer.add(*self._demos.rows())


class IndependentTD3(_MultiAgentBase):
    """Each UAV learns alone: TD3 critics on its own ``(o_k, a_k)`` and reward ``r_k``.

    ``share=True``: one :class:`TD3` learner (one-hot id appended to the
    observation) and one replay buffer fed with every UAV's transitions;
    ``share=False``: K learners and K buffers.  Each learner makes
    ``updates_per_step`` updates per env step (a fraction: one per ``1 / updates_per_step`` steps).
    """

    def __init__(
        self,
        num_agents: int,
        obs_dim: int,
        state_dim: int,
        act_dim: int,
        make_learner: Callable[[int, int, int], TD3],
        cfg: TD3Config | None = None,
        share: bool = True,
        updates_per_step: float = 1,
        seed: int = 0,
    ) -> None:
        cfg = cfg or TD3Config()
        super().__init__(num_agents, obs_dim, state_dim, act_dim, cfg, updates_per_step, seed)
        self.share = share
        in_dim = obs_dim + num_agents if share else obs_dim
        n = 1 if share else num_agents
        # Distinct seeds per learner, or K unshared UAVs would start as identical clones.
        self.learners = [make_learner(in_dim, act_dim, seed + 7919 * i) for i in range(n)]
        self.buffers = [ReplayBuffer(in_dim, act_dim, cfg.buffer_capacity, seed=seed + 7919 * i) for i in range(n)]
        self.schedules = [UpdateSchedule(updates_per_step, "IndependentTD3") for _ in range(n)]
        self._ids = np.eye(num_agents, dtype=np.float32)
        self._demos: list[ReplayBuffer] | None = None
        self._seed = seed

    def add_demonstrations(
        self, observation: Any, action: Any, reward: Any, next_observation: Any, terminated: Any
    ) -> None:
        """Store demonstrated transitions (``observation = (state (N, S), obs (N, K, D))``, the team reward)
        as every UAV's own rows: in its learner's replay buffer and in a demonstration buffer that the
        behaviour-cloning term (``bc_weight > 0``) samples; not counted as env steps."""
        _, obs, action, reward, _, next_obs, done = self._demo_rows(
            observation, action, reward, next_observation, terminated
        )
        n, k = obs.shape[0], self.num_agents
        x, nx = self._inputs(obs), self._inputs(next_obs)
        if self.share:
            per_learner = [
                (
                    x.reshape(n * k, -1),
                    action.reshape(n * k, -1),
                    np.repeat(reward, k),
                    nx.reshape(n * k, -1),
                    np.repeat(done, k),
                )
            ]
        else:
            per_learner = [(x[:, i], action[:, i], reward, nx[:, i], done) for i in range(k)]
        if self._demos is None:
            self._demos = [
                ReplayBuffer(b.obs_dim, b.act_dim, len(rows[0]), seed=self._seed + 7919 * i + 1)
                for i, (b, rows) in enumerate(zip(self.buffers, per_learner))
            ]
        for buffer, demos, rows in zip(self.buffers, self._demos, per_learner):
            buffer.add(*rows)
            demos.add(*rows)

    @property
    def num_updates(self) -> int:
        return sum(learner.num_updates for learner in self.learners)

    def _inputs(self, obs: np.ndarray) -> np.ndarray:
        """``(B, K, D)`` -> ``(B, K, D + K)`` with the one-hot ids when shared."""
        if not self.share:
            return obs
        return np.concatenate([obs, np.broadcast_to(self._ids, (obs.shape[0],) + self._ids.shape)], axis=2)

    def act(self, observation: Any, explore: bool) -> np.ndarray:
        """``(K, A)`` actions (``(B, K, A)`` for B envs), each UAV from its own observation."""
        _, obs, batched = self._split(observation)
        n, k = obs.shape[0], self.num_agents
        if explore and self._warming_up():
            a = self._random_actions(n)
        elif self.share:
            a = self.learners[0].act(self._inputs(obs).reshape(n * k, -1), explore).reshape(n, k, self.act_dim)
        else:
            a = np.stack([self.learners[i].act(obs[:, i], explore) for i in range(k)], axis=1)
        return a if batched else a[0]

    def seed_evaluation(self) -> None:
        """Restart every learner's evaluation noise stream."""
        for learner in self.learners:
            learner.seed_evaluation()

    def observe(
        self, observation: Any, action: Any, reward: Any, next_observation: Any, terminated: Any, truncated: Any
    ) -> dict[str, float]:
        _, obs, _ = self._split(observation)
        _, next_obs, _ = self._split(next_observation)
        n, k = obs.shape[0], self.num_agents
        rewards = np.broadcast_to(np.asarray(reward, dtype=np.float32).reshape(n, -1), (n, k))
        x, nx = self._inputs(obs), self._inputs(next_obs)
        action = np.asarray(action).reshape(n, k, self.act_dim)
        done = np.broadcast_to(np.asarray(terminated, dtype=np.float32).reshape(n, 1), (n, k))
        if self.share:
            self.buffers[0].add(
                x.reshape(n * k, -1),
                action.reshape(n * k, -1),
                rewards.reshape(-1),
                nx.reshape(n * k, -1),
                done.reshape(-1),
            )
        else:
            for i in range(k):
                self.buffers[i].add(x[:, i], action[:, i], rewards[:, i], nx[:, i], done[:, i])
        self.env_steps += n
        infos = []
        bs = self.cfg.batch_size
        stored = self._demos or [None] * len(self.learners)
        demos = self._demos if self._bc() else [None] * len(self.learners)
        fraction = self.cfg.demo_fraction
        for learner, buffer, schedule, demo, mixed in zip(self.learners, self.buffers, self.schedules, demos, stored):
            if len(buffer) >= max(bs, self.cfg.learning_starts * (k if self.share else 1)):
                infos += [
                    learner.update(
                        buffer.sample_mixed(bs, mixed, fraction), demo.sample(bs) if demo is not None else None
                    )
                    for _ in range(schedule.due(n))
                ]
        return mean_metrics(infos) if infos else {}

    def state_dict(self, include_buffer: bool = False) -> dict[str, Any]:
        sd: dict[str, Any] = {
            "learners": [learner.state_dict() for learner in self.learners],
            "rng": self.rng.bit_generator.state,
            "env_steps": self.env_steps,
            "update_schedules": [s.state_dict() for s in self.schedules],
        }
        if include_buffer:
            sd["buffers"] = [b.state_dict() for b in self.buffers]
        if self._demos is not None:
            sd["demos"] = [d.state_dict() for d in self._demos]
        return sd

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        for learner, lsd in zip(self.learners, sd["learners"]):
            learner.load_state_dict(lsd)
        self.rng.bit_generator.state = sd["rng"]
        self.env_steps = int(sd["env_steps"])
        for schedule, ssd in zip(self.schedules, sd.get("update_schedules", [None] * len(self.schedules))):
            schedule.load_state_dict(ssd)
        for buffer, bsd in zip(self.buffers, sd.get("buffers", [])):
            buffer.load_state_dict(bsd)
        if "demos" in sd:
            self._demos = [ReplayBuffer.from_state_dict(dsd) for dsd in sd["demos"]]
            if not sd.get("buffers"):  # the replay buffers restart empty: they start with the demonstrations again
                for buffer, demos in zip(self.buffers, self._demos):
                    buffer.add(*demos.rows())


MULTI_AGENT_ALGORITHMS = ("gdmtd3", "td3")
MULTI_AGENT_SETTINGS = ("ctde", "independent")


def make_multi_agent(
    setting: str,
    algo: str,
    num_agents: int,
    obs_dim: int,
    state_dim: int,
    act_dim: int,
    seed: int = 0,
    overrides: dict[str, Any] | None = None,
    share: bool = True,
    per_agent_reward: bool = False,
    base: nn.Module | None = None,
    critic_layout: tuple | None = None,
    planner: Any = None,
    model: Any = None,
) -> CTDETD3 | IndependentTD3:
    """Build the ``setting`` learner with diffusion (``gdmtd3``) or MLP (``td3``) actors.

    ``overrides`` take the same keys as :func:`agents.registry.make_agent` for ``algo``.  ``base``: a frozen
    policy of the actor's input (the UAV's observation and, shared, its one-hot id), on which every actor is a
    bounded residual (:func:`agents.td3.on_base`).  ``critic_layout``: the global state's UAV layout
    (:func:`swarm_env.simulator.state_layout`) a ``critic_arch='set'`` centralised critic pools over (ctde only).
    ``planner`` / ``model``: the :class:`agents.planner.SlotPlanner` and reward model of the options
    ``plan_candidates`` / ``model_weight`` (ctde only: both read the global state).
    """
    from agents.diffusion import DiffusionActor
    from agents.networks import MLPActor
    from agents.registry import parse_overrides

    if setting not in MULTI_AGENT_SETTINGS:
        raise ValueError(f"unknown multi-agent setting {setting!r}; valid: {', '.join(MULTI_AGENT_SETTINGS)}")
    if algo not in MULTI_AGENT_ALGORITHMS:
        raise ValueError(f"{setting} supports the algorithms {', '.join(MULTI_AGENT_ALGORITHMS)}, not {algo!r}")
    cfg, values = parse_overrides(algo, overrides)
    if cfg.q_gated_base:
        raise ValueError(f"q_gated_base (IBRL's gate) is built for the flat setting only, not {setting!r}")
    if cfg.bc_target == "base" and base is None:
        raise ValueError("bc_target='base' clones the residual's base policy: it needs one (residual_base)")
    for name in ("plan_candidates", "model_weight", "return_floor", "n_step"):
        if getattr(cfg, name) > (1 if name == "n_step" else 0) and setting != "ctde":
            raise ValueError(f"{name} reads the global state: it is built for the ctde setting, not {setting!r}")
    if cfg.critic_arch == "set" and setting != "ctde":
        raise ValueError(f"critic_arch='set' pools the global state over the UAVs: ctde or flat, not {setting!r}")
    updates_per_step = values.get("updates_per_step", 1)
    if algo == "gdmtd3":
        diffusion = {
            key: values[key] for key in ("denoising_steps", "schedule", "beta_min", "beta_max") if key in values
        }
        if "diffusion_hidden" in values:
            diffusion["hidden"] = values["diffusion_hidden"]
        if "diffusion_output" in values:
            diffusion["output"] = values["diffusion_output"]

        def make_actor(in_dim: int, out_dim: int) -> nn.Module:
            return on_base(DiffusionActor(in_dim, out_dim, **diffusion), base, cfg, out_dim)
    else:

        def make_actor(in_dim: int, out_dim: int) -> nn.Module:
            return on_base(MLPActor(in_dim, out_dim, cfg.actor_hidden), base, cfg, out_dim)

    if setting == "ctde":
        return CTDETD3(
            num_agents,
            obs_dim,
            state_dim,
            act_dim,
            make_actor,
            cfg,
            share=share,
            per_agent_reward=per_agent_reward,
            updates_per_step=updates_per_step,
            seed=seed,
            critic_layout=critic_layout,
            planner=planner,
            model=model,
        )

    def make_learner(in_dim: int, out_dim: int, learner_seed: int) -> TD3:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(learner_seed + 1)
            actor = make_actor(in_dim, out_dim)
        return TD3(in_dim, out_dim, actor, cfg, seed=learner_seed)

    return IndependentTD3(
        num_agents,
        obs_dim,
        state_dim,
        act_dim,
        make_learner,
        cfg,
        share=share,
        updates_per_step=updates_per_step,
        seed=seed,
    )


__all__ = [
    "CTDETD3",
    "IndependentTD3",
    "MULTI_AGENT_ALGORITHMS",
    "MULTI_AGENT_SETTINGS",
    "SwarmActors",
    "make_multi_agent",
]
