"""TD3 with a pluggable actor (Fujimoto et al., 2018; paper Section V-B).

``TD3(obs_dim, act_dim, actor, config)`` is the only learner: GDMTD3, TD3,
DDPG and the transformer variant differ solely in the ``actor`` module passed
in (and, for DDPG, three config flags). Actors map ``(B, obs_dim)`` float32
observations to ``(B, act_dim)`` actions in ``[-1, 1]``; an actor whose
``forward`` takes a ``generator`` keyword (the diffusion actor) draws its
noise from the learner's seeded generators, so runs are reproducible: the
training generator for updates and exploring actions, a separate evaluation
generator for ``act(explore=False)``, so evaluating never shifts the training
noise (how often a run evaluates does not change what it learns).
"""

from __future__ import annotations

import copy
import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from agents.base import evaluation_seed
from agents.checkpoint import atomic_save, load_checkpoint, load_optimizer_state
from agents.diffusion import DiffusionActor
from agents.networks import MLPActor, TransformerActor, TwinCritic, twin_critic
from agents.planner import is_step_size
from agents.residual import (
    _takes_generator,
    bc_error,
    bc_reach,
    bc_weight_at,
    bound,
    channel_mask,
    channel_scale,
    on_base,
    set_residual_ramp,
)

__all__ = ["TD3Config", "TD3", "make_gdmtd3", "make_td3", "make_ddpg", "make_transformer_td3"]


@dataclass(frozen=True)
class TD3Config:
    """Hyper-parameters; defaults follow the paper (Table III, Section VI-A).

    Noise scales are in normalised action units (actions live in [-1, 1]).
    """

    gamma: float = 0.90
    tau: float = 0.005
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    batch_size: int = 128
    policy_delay: int = 2
    policy_noise: float = 0.2
    noise_clip: float = 0.5
    exploration_noise: float = 0.1
    buffer_capacity: int = 2_000_000
    learning_starts: int = 10_000  # env steps of random actions before updates (training loop's job)
    actor_hidden: tuple[int, ...] = (256, 256)
    critic_hidden: tuple[int, ...] = (256, 256)
    twin: bool = True
    target_smoothing: bool = True
    bc_weight: float = 0.0
    """Behaviour cloning from demonstrations (TD3+BC, Fujimoto & Gu 2021; for the diffusion actor the
    Diffusion-QL idea of Wang et al. 2023 with the sampled action's squared error as the BC term): with
    demonstrations the actor minimises ``-Q / mean|Q| + bc_weight * mean (pi(s_d) - a_d)^2`` on a batch
    ``(s_d, a_d)`` of them; 0 (default) is plain TD3, ``-Q``."""
    bc_decay_updates: int = 0
    """> 0: the behaviour-cloning weight falls linearly from ``bc_weight`` to 0 over this many updates (TD3+BC
    lowered for online fine-tuning); 0 keeps it constant."""
    critic_warmup: int = 0
    """Updates before the actor's Q term starts: until then the actor steps on the behaviour-cloning term alone
    (with demonstrations and ``bc_weight > 0``) or not at all, so a fresh critic fits the returns of the policy
    it was given before it moves it (WSRL's warm start, DPPO's critic warm-up)."""
    demo_fraction: float = 0.0
    """Fraction of every update's batch drawn from the demonstrations, the rest from the replay buffer (RLPD's
    symmetric sampling is 0.5); 0 samples the replay buffer alone (where demonstrations are stored too)."""
    noise_scale: tuple[float, ...] = ()
    """Per action channel factor on the exploration and target-smoothing noise, tiled to the action's length
    (one UAV's channels to the swarm's): a formation offset needs millimetres of noise where the swarm's
    translation takes metres per second.  () is 1 on every channel."""
    residual_scale: tuple[float, ...] = ()
    """With a frozen base policy (:class:`agents.residual.ResidualActor`): the residual's reach per action
    channel in action units, tiled like ``noise_scale``; () is 1 on every channel."""
    residual_shift: tuple[float, ...] = ()
    """The centre of the residual's reach per channel (``base + shift + scale * r``), tiled like
    ``residual_scale``; () is 0 (a reach symmetric about the base).  ``|shift| = scale`` makes it one-sided."""
    bc_in_reach: bool = False
    """Measure the behaviour-cloning error of each channel in units of its residual reach (``residual_scale``;
    1 where that is 0 or empty): a channel the residual may move by a centimetre is then held as firmly as one it
    may move by 10 m/s (in action units the first one's error is 2,500 times smaller and the Q term overrides it)."""
    bc_free_channels: tuple[int, ...] = ()
    """Channels of one UAV's action (indices into ``residual_scale``, which they need) that the behaviour-cloning
    term leaves alone, so the Q term alone moves them: a residual anchored at its base cannot move a channel whose
    Q gain is a fraction of a percent of the mean ``|Q|`` (a climb: 2.5 of 180), as the anchor's pull, in reach units, is a
    hundred times the normalised Q term's (``studies/altitude.py``)."""
    bc_target: str = "demonstrations"
    """What the behaviour-cloning term pulls a residual actor towards on the demonstrations' observations:
    'demonstrations' (their actions, default) or 'base' (the frozen base's own action there, so the term is a
    penalty on the residual itself, ``mean (ramp (shift + scale r) / reach)^2``: where the teacher's actions lie
    beyond the residual's reach, cloning them drives the residual onto its bound; the base's are always inside).
    'base' needs a residual base (``residual_base``)."""
    wrap_channels: tuple[float, ...] = ()
    """Per action channel, 1 where it is an angle (the formation mode's phase, ``pi a``; tiled like
    ``noise_scale``): there a residual actor's action, the exploration noise and the target smoothing wrap around
    the Box (``(a + 1) mod 2 - 1``, :func:`agents.residual.bound`) instead of saturating at its bounds, where -1
    and 1 are one phase and a saturated swarm puts its UAVs in phase at the eavesdropper.  () wraps nothing.  An
    actor with no base bounds its own output (the diffusion chain's clamp), which no option here changes."""
    critic_layer_norm: bool = False
    """A LayerNorm before every hidden activation of the critics (RLPD's cure for a fresh critic's
    extrapolation to actions no transition shows)."""
    actor_objective: str = "q1"
    """What the actor ascends: 'q1' (TD3's first critic, default) or 'min' (the twins' minimum, the pessimistic
    objective SAC's actor takes: an action the two critics disagree on is valued at the lower, so the actor climbs
    less into what one critic overrates; ``studies/critic_fit.py`` measures both on one fitted critic)."""
    critic_arch: str = "mlp"
    """The critics' shape: 'mlp' (one MLP on the concatenated state and action, the paper's, default) or 'set'
    (:class:`agents.networks.SetCritic`: one network applied to every UAV's features and action, mean-pooled, then
    one on the pool and the rest of the state; the angle channels of ``wrap_channels`` enter as cos and sin).  'set'
    needs the state's UAV layout (``critic_layout``, which ``train`` passes from
    :func:`swarm_env.simulator.state_layout`)."""
    residual_ramp_updates: int = 0
    """> 0: the residual's share is 0 through the critic's warm-up (the policy is its base exactly, whatever the
    fresh residual network outputs, while the critic fits the base's returns), then rises linearly to 1 over this
    many updates; 0: the full residual from the start."""
    return_floor: bool = False
    """Floor every TD target at the discounted return-to-go its transition's own episode earned
    (:class:`agents.buffer.EpisodeReturns`; Cal-QL's calibration to the data's returns, Nakamoto et al. 2023):
    ``y = max(r + gamma Q'(s', a'), G)``.  A fresh one-step critic at gamma 0.97 had a mean Q of 156 after the
    mission's 4,000 updates where its returns are about 200 (``studies/altitude.py``); the floor hands it the
    returns the episodes measured.  The episode's time limit cuts ``G`` and the state holds no slot index, so near
    an episode's end the floor is low and it is not a function of the state.  The ctde setting, team reward."""
    n_step: int = 0
    """> 1: the critic's target reads ``n_step`` slots of the episode's measured reward before it bootstraps,
    ``sum_{j<m} gamma^j r_{t+j} + gamma^m (1 - done) min Q'(s_{t+m}, pi'(s_{t+m}))``, ``m = min(n_step, slots
    left)`` (the n-step returns of Rainbow and D4PG, uncorrected for the exploration: the episode's own actions
    after the first); rows of an episode still in flight and demonstrations take the one-step target.  m slots of
    measured reward propagate a return m times as fast as the one-step target, which at gamma 0.97 left a mean Q of
    156 against returns of about 200 after 4,000 updates (``studies/altitude.py``).  0 or 1: the one-step target of
    eq. (24).  The ctde setting, team reward
    (:class:`agents.buffer.EpisodeReturns`)."""
    q_gated_base: bool = False
    """IBRL's Q-gated proposal (Hu et al. 2023; needs a frozen base, ``residual_base``): act with whichever of the
    base's action and the actor's (its exploration noise on) has the higher Q1, and bootstrap the TD target from
    the larger of the two proposals' twin-minimum target Q; the actor itself trains as without it."""
    plan_candidates: int = 0
    """> 0 (the ctde setting, formation mode): :class:`agents.planner.SlotPlanner` between the actors and the env,
    in training and in evaluation: the swarm flies the best of the actors' joint action and this many translations
    of it on the slot's reward model, read from the global state.  The replay buffer holds the planned action, so
    the centralised critic learns the returns of what was flown."""
    plan_refine_steps: int = 0
    """The planner's Adam steps on every channel after its candidates (``SlotPlannerConfig.refine_steps``)."""
    plan_eval_refine_steps: int = -1
    """The planner's refinement steps when the policy is evaluated (deployed); -1: ``plan_refine_steps``."""
    plan_refine_lr: float = 1e-2
    """The refinement's Adam step size in action units (``SlotPlannerConfig.refine_lr``)."""
    plan_eval_refine_lr: float | None = None
    """The deployed policy's refinement step size; None: ``plan_refine_lr``."""
    plan_refine_vertical: bool = True
    """False: the refinement never moves the swarm's vertical vote (``SlotPlannerConfig.refine_vertical``)."""
    plan_clip_vertical: bool = False
    """True: the plan's vertical vote keeps the commanded formation inside the altitude range
    (``SlotPlannerConfig.clip_vertical``)."""
    model_weight: float = 0.0
    """> 0 (the ctde setting, formation mode): the actor step also ascends the slot's reward model
    (:class:`swarm_env.reward_model.FormationRewardModel`, eq. (20) averaged over the eavesdropper's next step) of
    the actors' joint action, ``- model_weight * mean r(s, pi(o))`` in reward units per slot, with the swarm's
    horizontal translation the batch's where a planner chose it: the critic's first slot, read from the paper's
    reward instead of fitted."""

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> ValueError:
            return ValueError(f"TD3Config.{name}={getattr(self, name)!r}: {why}")

        if not 0.0 <= self.gamma <= 1.0:
            raise bad("gamma", "must be in [0, 1]")
        if not 0.0 < self.tau <= 1.0:
            raise bad("tau", "must be in (0, 1]")
        for name in ("actor_lr", "critic_lr"):
            if not getattr(self, name) > 0.0:
                raise bad(name, "must be > 0")
        for name in ("batch_size", "policy_delay", "buffer_capacity"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise bad(name, "must be an integer >= 1")
        for name in (
            "learning_starts",
            "bc_decay_updates",
            "critic_warmup",
            "residual_ramp_updates",
            "plan_candidates",
            "plan_refine_steps",
            "n_step",
        ):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise bad(name, "must be an integer >= 0")
        v = self.plan_eval_refine_steps
        if not isinstance(v, int) or isinstance(v, bool) or v < -1:
            raise bad("plan_eval_refine_steps", "must be an integer >= -1 (-1: plan_refine_steps)")
        for name in ("plan_refine_vertical", "plan_clip_vertical"):
            if not isinstance(getattr(self, name), bool):
                raise bad(name, "must be a bool")
        for name in ("plan_refine_lr", "plan_eval_refine_lr"):
            if not (getattr(self, name) is None and name == "plan_eval_refine_lr") and not is_step_size(
                getattr(self, name)
            ):
                raise bad(name, "must be a finite number > 0")
        for name in ("plan_refine_steps", "plan_eval_refine_steps"):
            if self.plan_candidates == 0 and getattr(self, name) >= (1 if name == "plan_refine_steps" else 0):
                raise bad(name, "refines the slot planner's plan: it needs plan_candidates > 0")
        if not 0.0 <= self.demo_fraction < 1.0:
            raise bad("demo_fraction", "must be in [0, 1)")
        if self.critic_arch not in ("mlp", "set"):
            raise bad("critic_arch", "must be 'mlp' or 'set'")
        if self.actor_objective not in ("q1", "min"):
            raise bad("actor_objective", "must be 'q1' or 'min'")
        if self.bc_target not in ("demonstrations", "base"):
            raise bad("bc_target", "must be 'demonstrations' or 'base'")
        free = tuple(self.bc_free_channels)
        if any(not isinstance(c, int) or isinstance(c, bool) or not 0 <= c < len(self.residual_scale) for c in free):
            raise bad(
                "bc_free_channels", f"must be channel indices in [0, {len(self.residual_scale)}) of residual_scale"
            )
        object.__setattr__(self, "bc_free_channels", free)
        for name in ("noise_scale", "residual_scale", "residual_shift", "wrap_channels"):
            v = tuple(getattr(self, name))
            floor = -1.0 if name == "residual_shift" else 0.0
            if any(not isinstance(x, (int, float)) or isinstance(x, bool) or not x >= floor for x in v):
                raise bad(name, f"must be a tuple of numbers >= {floor:g}")
            object.__setattr__(self, name, tuple(float(x) for x in v))
        for name in ("policy_noise", "noise_clip", "exploration_noise", "bc_weight", "model_weight"):
            if not getattr(self, name) >= 0.0:
                raise bad(name, "must be >= 0")
        for name in ("actor_hidden", "critic_hidden"):
            v = getattr(self, name)
            if len(v) == 0 or any(not isinstance(h, int) or h < 1 for h in v):
                raise bad(name, "must be a non-empty tuple of positive ints")
            object.__setattr__(self, name, tuple(v))  # lists from YAML/JSON become tuples


class _FusedAdam(torch.optim.Adam):
    """``torch.optim.Adam(fused=True)`` whose steady-state ``step`` calls the fused kernel
    directly: the same kernel on the same tensors in the same order, so bit-identical
    results, without ``Adam.step``'s per-step regrouping and checks (~50 us a step on
    CPU, against ~90 us for the kernel itself on a 256x256 critic: TD3 runs 1.5 steps
    per update). The first step, a step with a missing gradient, a closure or any
    option the short path does not implement go through ``Adam.step``, as does
    everything once the kernel's signature is not the one expected (other torch versions).
    """

    def __init__(self, params: Any, lr: float) -> None:
        super().__init__(params, lr=lr, fused=True)
        self._lean: tuple[list[torch.Tensor], ...] | None = None
        self._lean_broken = False

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        super().load_state_dict(state_dict)
        self._lean = None  # the state tensors were replaced: gather them again

    def _gather_lean(self) -> None:
        g = self.param_groups[0] if len(self.param_groups) == 1 else None
        if (
            g is None
            or g["amsgrad"]
            or g["maximize"]
            or g["capturable"]
            or g["differentiable"]
            or g["decoupled_weight_decay"]
            or isinstance(g["lr"], torch.Tensor)
            or self._lean_broken
        ):
            return
        params = list(g["params"])
        states = [self.state.get(p, {}) for p in params]
        if any("step" not in st for st in states) or any(
            p.device.type != "cpu" or p.dtype != torch.float32 or p.is_sparse for p in params
        ):
            return
        self._lean = (
            params,
            [st["exp_avg"] for st in states],
            [st["exp_avg_sq"] for st in states],
            [st["step"] for st in states],
        )

    def step(self, closure: Any = None) -> Any:
        # (Optimizer wraps this method as it does Adam.step: step hooks still run around it.)
        unscaled = getattr(self, "grad_scale", None) is None and getattr(self, "found_inf", None) is None
        if closure is None and self._lean is not None and unscaled:
            params, exp_avgs, exp_avg_sqs, steps = self._lean
            grads = [p.grad for p in params]
            if all(gr is not None for gr in grads):
                g = self.param_groups[0]
                beta1, beta2 = g["betas"]
                try:
                    with torch.no_grad():
                        torch._foreach_add_(steps, 1)  # as torch's _fused_adam, before the kernel
                        torch._fused_adam_(
                            params,
                            grads,
                            exp_avgs,
                            exp_avg_sqs,
                            [],
                            steps,
                            amsgrad=False,
                            lr=g["lr"],
                            beta1=beta1,
                            beta2=beta2,
                            weight_decay=g["weight_decay"],
                            eps=g["eps"],
                            maximize=False,
                            grad_scale=None,
                            found_inf=None,
                        )
                    return None
                except (TypeError, RuntimeError, AttributeError):  # another kernel signature: stay on Adam.step
                    with torch.no_grad():
                        torch._foreach_sub_(steps, 1)
                    self._lean, self._lean_broken = None, True
        loss = super().step(closure)
        if self._lean is None:
            self._gather_lean()
        return loss


def _adam(params: Any, lr: float) -> torch.optim.Adam:
    """Fused Adam where available (same update rule, one kernel per step:
    ~10-15% faster TD3/GDMTD3 updates on CPU; :class:`_FusedAdam` trims the
    per-step Python around it); plain Adam on older torch (< 2.4 has no CPU
    fused kernel) or unsupported devices."""
    params = list(params)
    try:
        return _FusedAdam(params, lr=lr)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(params, lr=lr)


def smoothed_target_action(
    next_act: torch.Tensor,
    cfg: TD3Config,
    generator: torch.Generator,
    channel_scale: torch.Tensor | None = None,
    wrap: torch.Tensor | None = None,
) -> torch.Tensor:
    """Target policy smoothing (eq. 25): clipped Gaussian noise per action dimension, times ``channel_scale``
    (broadcast over the last dimension; :func:`channel_scale`) where given, wrapped on the ``wrap`` channels
    (:func:`agents.residual.bound`)."""
    if not (cfg.target_smoothing and cfg.policy_noise > 0):
        return next_act
    noise = torch.randn(next_act.shape, generator=generator, device=next_act.device)
    noise = (noise * cfg.policy_noise).clamp(-cfg.noise_clip, cfg.noise_clip)
    return bound(next_act + (noise if channel_scale is None else noise * channel_scale), wrap)


def td_target(
    critic_target: TwinCritic,
    next_obs: torch.Tensor,
    next_act: torch.Tensor,
    reward: torch.Tensor,
    done: torch.Tensor,
    gamma: float | torch.Tensor,
) -> torch.Tensor:
    """y = r + gamma (1 - done) min_i Q'_i(s', a') (eq. 24; one critic for DDPG); ``gamma`` a number or one
    discount per row ``(B,)`` (an n-step target's ``gamma^m``)."""
    tq1, tq2 = critic_target(next_obs, next_act)
    target_q = torch.minimum(tq1, tq2) if tq2 is not None else tq1
    return reward + gamma * (1.0 - done) * target_q


def critic_step(
    critic: TwinCritic, opt: torch.optim.Optimizer, obs: torch.Tensor, act: torch.Tensor, y: torch.Tensor
) -> dict[str, float]:
    """One Adam step on the critics' TD loss (eq. 27); returns critic_loss and q_mean."""
    q1, q2 = critic(obs, act)
    critic_loss = F.mse_loss(q1, y) + (F.mse_loss(q2, y) if q2 is not None else 0.0)
    opt.zero_grad(set_to_none=True)
    critic_loss.backward()
    opt.step()
    return {"critic_loss": critic_loss.item(), "q_mean": q1.mean().item()}


def actor_value(critic: nn.Module, obs: torch.Tensor, act: torch.Tensor, objective: str = "q1") -> torch.Tensor:
    """``(B,)``: the Q the actor ascends, Q1 (``objective='q1'``) or the twins' minimum (``'min'``; Q1 where the
    critic has no twin)."""
    if objective == "q1":
        return critic.q1(obs, act)
    q1, q2 = critic(obs, act)
    return q1 if q2 is None else torch.minimum(q1, q2)


def normalised_q_loss(q: torch.Tensor) -> torch.Tensor:
    """TD3+BC's Q term ``-mean Q / mean|Q|`` (the scale detached), so a behaviour-cloning weight does not
    depend on the reward's scale."""
    return -q.mean() / q.abs().mean().detach().clamp(min=1e-6)


class TD3:
    """Twin-critic, delayed, target-smoothed actor-critic learner.

    ``update`` expects a batch dict as produced by
    :meth:`agents.buffer.ReplayBuffer.sample`: ``obs``/``next_obs``
    ``(B, obs_dim)``, ``action`` ``(B, act_dim)``, ``reward``/``done`` ``(B,)``,
    with ``done`` = terminated (truncation must bootstrap).  ``critic_layout = (uav_index, global_index)``: where
    each UAV's features lie in the observation, for ``config.critic_arch='set'``
    (:func:`agents.networks.twin_critic`); ignored by the MLP critic.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        actor: nn.Module,
        config: TD3Config | None = None,
        seed: int = 0,
        device: str | torch.device = "cpu",
        critic_layout: tuple | None = None,
    ) -> None:
        self.cfg = config if config is not None else TD3Config()
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.device = torch.device(device)
        self.actor = actor.to(self.device)
        if self.cfg.q_gated_base and not hasattr(self.actor, "base"):
            raise ValueError("TD3Config.q_gated_base needs a frozen base policy to gate against (residual_base)")
        for name in ("plan_candidates", "model_weight", "return_floor", "n_step"):
            if getattr(self.cfg, name) > (1 if name == "n_step" else 0):
                raise ValueError(
                    f"TD3Config.{name}={getattr(self.cfg, name)!r} reads the global state: it is built for the ctde "
                    "setting's centralised learner (agents.multi_agent.CTDETD3), not this single-agent one"
                )
        with torch.random.fork_rng(devices=[]):  # seeded init without touching global RNG
            torch.manual_seed(seed)
            self.critic = twin_critic(
                self.cfg.critic_arch,
                obs_dim,
                act_dim,
                self.cfg.critic_hidden,
                self.cfg.twin,
                self.cfg.critic_layer_norm,
                critic_layout,
                self.cfg.wrap_channels,
            ).to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = _adam([p for p in self.actor.parameters() if p.requires_grad], self.cfg.actor_lr)
        self.critic_opt = _adam(self.critic.parameters(), self.cfg.critic_lr)
        self._actor_params = [p for p in self.actor.parameters() if p.requires_grad]  # not a frozen base's
        self._online_params = self._actor_params + list(self.critic.parameters())
        trained = [p.requires_grad for p in self.actor.parameters()]  # a frozen base has no target to track
        self._target_params = [p for p, t in zip(self.actor_target.parameters(), trained) if t] + list(
            self.critic_target.parameters()
        )
        self._actor_gen_kw = _takes_generator(self.actor)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self._eval_seed = evaluation_seed(seed)
        self.eval_generator = torch.Generator(device=self.device).manual_seed(self._eval_seed)
        self.num_updates = 0
        self.noise_scale = channel_scale(self.cfg.noise_scale, act_dim, self.device)
        self.wrap = channel_mask(self.cfg.wrap_channels, act_dim, self.device)
        self.bc_reach = bc_reach(self.cfg, act_dim, self.device)
        set_residual_ramp((self.actor, self.actor_target), self.cfg, 0)

    # ------------------------------------------------------------------ acting
    def _pi(self, module: nn.Module, obs: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        if not self._actor_gen_kw:
            return module(obs)
        return module(obs, generator=self.generator if generator is None else generator)

    def seed_evaluation(self) -> None:
        """Restart the evaluation noise stream at its seed, so an evaluation's actions
        depend only on the parameters, not on how many evaluations came before."""
        self.eval_generator.manual_seed(self._eval_seed)

    def act(self, obs: np.ndarray, explore: bool) -> np.ndarray:
        """Action(s) in [-1, 1] for ``obs`` of shape ``(obs_dim,)`` or ``(N, obs_dim)``.

        ``explore=True`` adds ``N(0, exploration_noise^2)`` per dimension and
        re-clips. A diffusion actor samples its chain in both modes: from the
        training generator when exploring, from the evaluation generator otherwise.
        """
        single = np.ndim(obs) == 1
        with torch.inference_mode():
            o = torch.as_tensor(obs, dtype=torch.float32, device=self.device).reshape(-1, self.obs_dim)
            a = self._pi(self.actor, o, self.generator if explore else self.eval_generator)
            if explore and self.cfg.exploration_noise > 0:
                noise = self.cfg.exploration_noise * torch.randn(a.shape, generator=self.generator, device=self.device)
                a = a + (noise if self.noise_scale is None else noise * self.noise_scale)
            a = bound(a, self.wrap)
            if self.cfg.q_gated_base:
                a = self._gate(self.critic.q1, o, self.actor.base(o), a)
            a = a.cpu().numpy()
        return a[0] if single else a

    def warm_up_action(self, obs: np.ndarray, uniform: np.ndarray) -> np.ndarray:
        """The random warm-up's action for ``obs`` from ``uniform`` draws in [-1, 1] (same shape as the action):
        those draws themselves, or with a residual actor (:class:`agents.residual.ResidualActor`) the same draws
        within its reach, ``base(obs) + shift + scale * uniform`` bounded as its actions are
        (:func:`agents.residual.bound`), so the warm-up explores the actions the policy can take."""
        actor = self.actor
        if not hasattr(actor, "base"):
            return uniform
        with torch.inference_mode():
            o = torch.as_tensor(obs, dtype=torch.float32, device=self.device).reshape(-1, self.obs_dim)
            u = torch.as_tensor(uniform, dtype=torch.float32, device=self.device).reshape(o.shape[0], -1)
            a = bound(actor.base(o) + actor.shift + actor.scale * u, self.wrap).cpu().numpy()
        return a.reshape(np.shape(uniform))

    def td_target(self, next_obs: torch.Tensor, reward: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        """``(B,)`` the TD target of eq. (24) from the target actor's smoothed action; with ``q_gated_base`` the
        larger of that and the same target from the frozen base's smoothed action (IBRL's bootstrap)."""
        cfg = self.cfg
        with torch.no_grad():
            next_act = smoothed_target_action(
                self._pi(self.actor_target, next_obs), cfg, self.generator, self.noise_scale, self.wrap
            )
            y = td_target(self.critic_target, next_obs, next_act, reward, done, cfg.gamma)
            if cfg.q_gated_base:
                base_act = smoothed_target_action(
                    self.actor.base(next_obs), cfg, self.generator, self.noise_scale, self.wrap
                )
                y = torch.maximum(y, td_target(self.critic_target, next_obs, base_act, reward, done, cfg.gamma))
        return y

    @staticmethod
    def _gate(q, obs: torch.Tensor, base_act: torch.Tensor, actor_act: torch.Tensor) -> torch.Tensor:
        """Row by row, whichever of the two actions ``q(obs, a)`` values higher (the base's on a tie)."""
        take_actor = (q(obs, actor_act) > q(obs, base_act)).reshape(-1, 1)
        return torch.where(take_actor, actor_act, base_act)

    # ---------------------------------------------------------------- learning
    def update(
        self, batch: Mapping[str, torch.Tensor], demo: Mapping[str, torch.Tensor] | None = None
    ) -> dict[str, float]:
        """One critic step, plus an actor step and soft target update every
        ``policy_delay`` calls. Returns ``critic_loss``, ``q_mean`` (online Q1
        on the batch) and, when the actor was updated, ``actor_loss`` (and ``bc_loss``
        when ``demo``, a batch of demonstrations ``obs (B, obs_dim)``, ``action (B, act_dim)``,
        is given and ``bc_weight > 0``)."""
        cfg = self.cfg
        obs, act, rew, next_obs, done = (
            batch[k].to(self.device) for k in ("obs", "action", "reward", "next_obs", "done")
        )
        y = self.td_target(next_obs, rew, done)
        info = critic_step(self.critic, self.critic_opt, obs, act, y)
        self.num_updates += 1
        set_residual_ramp((self.actor, self.actor_target), cfg, self.num_updates)

        if self.num_updates % cfg.policy_delay == 0:
            use_q = self.num_updates > cfg.critic_warmup
            bc_weight = bc_weight_at(cfg, self.num_updates) if demo is not None else 0.0
            if use_q or bc_weight > 0:
                q = actor_value(self.critic, obs, self._pi(self.actor, obs), cfg.actor_objective) if use_q else None
                if q is not None:
                    info["q_policy"] = q.mean().item()
                if bc_weight > 0:
                    d_obs, d_act = demo["obs"].to(self.device), demo["action"].to(self.device)
                    if cfg.bc_target == "base":
                        with torch.no_grad():
                            d_act = self.actor.base(d_obs)
                    bc_loss = bc_error(self._pi(self.actor, d_obs), d_act, self.bc_reach)
                    actor_loss = bc_weight * bc_loss if q is None else normalised_q_loss(q) + bc_weight * bc_loss
                    info["bc_loss"] = bc_loss.item()
                else:
                    actor_loss = -q.mean()
                # autograd.grad (not backward) so no critic weight gradients are computed or left behind.
                grads = torch.autograd.grad(actor_loss, self._actor_params)
                for p, g in zip(self._actor_params, grads):
                    p.grad = g
                self.actor_opt.step()
                info["actor_loss"] = actor_loss.item()
            with torch.no_grad():  # theta' <- tau theta + (1 - tau) theta', eqs. (31)-(32)
                torch._foreach_lerp_(self._target_params, self._online_params, cfg.tau)
        return info

    # ------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "num_updates": self.num_updates,
            "generator": self.generator.get_state(),
            "eval_seed": self._eval_seed,
            "config": dataclasses.asdict(self.cfg),
        }

    def load_state_dict(self, sd: Mapping[str, Any]) -> None:
        """Restore; the evaluation stream restarts at the saved learner's evaluation seed
        (its position is not saved: evaluations start it afresh anyway)."""
        for k in ("actor", "critic", "actor_target", "critic_target"):
            getattr(self, k).load_state_dict(sd[k])
        load_optimizer_state(self.actor_opt, sd["actor_opt"])
        load_optimizer_state(self.critic_opt, sd["critic_opt"])
        self.num_updates = int(sd["num_updates"])
        set_residual_ramp((self.actor, self.actor_target), self.cfg, self.num_updates)
        self.generator.set_state(
            sd["generator"].cpu() if isinstance(sd["generator"], torch.Tensor) else sd["generator"]
        )
        self._eval_seed = int(sd.get("eval_seed", self._eval_seed))  # older checkpoints: keep this learner's
        self.seed_evaluation()

    def save(self, path: str | os.PathLike[str]) -> None:
        """Atomically write :meth:`state_dict` (see :func:`agents.checkpoint.atomic_save`)."""
        atomic_save(self.state_dict(), path)

    def load(self, path: str | os.PathLike[str]) -> None:
        """Restore from :meth:`save`'s file; ``ValueError`` naming the path if unusable."""
        self.load_state_dict(load_checkpoint(path, map_location=self.device))


# ------------------------------------------------------------------ factories
def _build(factory, seed: int) -> nn.Module:  # type: ignore[no-untyped-def]
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed + 1)  # actor init stream distinct from the critic's
        return factory()


def make_td3(
    obs_dim: int,
    act_dim: int,
    config: TD3Config | None = None,
    seed: int = 0,
    device: str | torch.device = "cpu",
    base: nn.Module | None = None,
    critic_layout: tuple | None = None,
) -> TD3:
    """TD3 with an MLP actor (hidden sizes ``config.actor_hidden``); with ``base`` (a frozen policy of the same
    observation) the actor is a bounded residual on it (:func:`on_base`).  ``critic_layout``: the state's UAV
    layout a ``critic_arch='set'`` critic pools over (:class:`TD3`)."""
    cfg = config or TD3Config()
    actor = _build(lambda: on_base(MLPActor(obs_dim, act_dim, cfg.actor_hidden), base, cfg, act_dim), seed)
    return TD3(obs_dim, act_dim, actor, cfg, seed, device, critic_layout)


def make_gdmtd3(
    obs_dim: int,
    act_dim: int,
    config: TD3Config | None = None,
    seed: int = 0,
    device: str | torch.device = "cpu",
    denoising_steps: int = 4,
    schedule: str = "vp",
    beta_min: float = 0.1,
    beta_max: float = 10.0,
    base: nn.Module | None = None,
    diffusion_hidden: int = 256,
    critic_layout: tuple | None = None,
    diffusion_output: str = "clamp",
) -> TD3:
    """GDMTD3: TD3 whose actor is a :class:`DiffusionActor` (paper Section V); with ``base`` a bounded
    residual on that frozen policy (:func:`on_base`); ``critic_layout`` as for :func:`make_td3`;
    ``diffusion_output``: how the chain meets the action bounds (:data:`agents.diffusion.OUTPUTS`)."""
    cfg = config or TD3Config()
    actor = _build(
        lambda: on_base(
            DiffusionActor(
                obs_dim,
                act_dim,
                denoising_steps,
                schedule,
                beta_min,
                beta_max,
                hidden=diffusion_hidden,
                output=diffusion_output,
            ),
            base,
            cfg,
            act_dim,
        ),
        seed,
    )
    return TD3(obs_dim, act_dim, actor, cfg, seed, device, critic_layout)


def make_ddpg(
    obs_dim: int, act_dim: int, config: TD3Config | None = None, seed: int = 0, device: str | torch.device = "cpu"
) -> TD3:
    """DDPG: MLP actor, single critic, actor updated every step, no target smoothing."""
    cfg = dataclasses.replace(config or TD3Config(), twin=False, policy_delay=1, target_smoothing=False)
    actor = _build(lambda: MLPActor(obs_dim, act_dim, cfg.actor_hidden), seed)
    return TD3(obs_dim, act_dim, actor, cfg, seed, device)


def make_transformer_td3(
    obs_dim: int,
    act_dim: int,
    num_tokens: int,
    token_dim: int,
    global_dim: int,
    config: TD3Config | None = None,
    seed: int = 0,
    device: str | torch.device = "cpu",
    **transformer_kwargs: Any,
) -> TD3:
    """TD3 with a :class:`TransformerActor` (one token per UAV)."""
    actor = _build(
        lambda: TransformerActor(obs_dim, act_dim, num_tokens, token_dim, global_dim, **transformer_kwargs), seed
    )
    return TD3(obs_dim, act_dim, actor, config, seed, device)
