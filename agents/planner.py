"""Decision-time planning on the slot's reward model around any policy's formation-mode action.

A policy (a learned actor, a clone, a controller) proposes an action; :class:`SlotPlanner` scores the proposal
and ``candidates`` variants of it on :class:`swarm_env.reward_model.FormationRewardModel` (the team reward of
eq. (20) through the torch twin, averaged over where the eavesdropper may be when the slot is paid) and acts
with the best, optionally after ``refine_steps`` of Adam on every channel.  Sampling-based planning with a
policy prior, as in TD-MPC's MPPI or PETS' CEM, here on the known model instead of a learned one: the score is
the paper's reward, so whatever the planner adds over its proposal is read from the reward.

The variants change only the swarm's horizontal translation (the first two channels of every UAV, whose mean
the formation mode flies): uniform in the disc of the horizontal speed limit.  The formation mode re-points
the formation around the new centre, so the proposal's offsets, phases and weights carry over; one slot's
reward is smooth in the action (docs "results", the smoothness probe), where a return over many slots is not.

Planning is myopic (one slot): the translation that pays this slot.  Flight power is even in the speed with a
maximum at hover, so a gradient from a hovering proposal is zero; sampled translations find the cruise.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from swarm_env.config import SwarmConfig
from swarm_env.reward_model import FormationRewardModel
from swarm_env.slot import FORMATION_ACTION_DIM, formation_targets

#: m: how far inside the altitude range ``clip_vertical`` aims the commanded formation (the env flags a commanded
#: position 1e-9 m outside).  The phase snap can move a UAV by up to a turn along ``u_E - u_B`` as the centre moves,
#: so the clipped plan ends 1 mm to a few cm inside (``tests/test_planner.py``).
VERTICAL_CLIP_MARGIN_M = 1e-3

__all__ = ["PlannedPolicy", "SlotPlanner", "SlotPlannerConfig", "is_step_size"]


@dataclass(frozen=True)
class SlotPlannerConfig:
    """candidates: translations tried beside the proposal (0: the proposal alone).  refine_steps: Adam steps
    on every channel of the best candidate, each kept only if the model pays it more; refine_lr: their step
    size in action units (the fine offset channel spans :data:`swarm_env.slot.FINE_OFFSET_M`, so 1e-2 is 5 mm; the
    main job's mission deploys at 3e-3, chosen on validation).  draws: the eavesdropper's steps the
    model averages over; seed: the planner's own random stream (candidates and the draws' rotation).
    eval_refine_steps / eval_refine_lr: the refinement of the evaluation copy (:meth:`SlotPlanner.evaluation_copy`),
    the policy deployed; None: ``refine_steps`` / ``refine_lr``.  refine_vertical: False: the refinement never moves
    the swarm's vertical vote (every UAV's third channel keeps the best candidate's).  A one-slot refinement buys
    null depth with vertical moves, and descending is free where climbing costs ``W v_z``, so the refined swarm
    ratchets down to the lowest line the area holds (about 103 m of the 100-120 m range; ``studies/altitude.py``).
    clip_vertical: True: the plan's vertical votes, every UAV's alike, are then moved by about the least that keeps the
    commanded formation inside the altitude range, so the swarm never commands itself through the ceiling or the
    floor (the env flags that as out of the area; a learner whose vertical vote the Q term alone moves climbed into
    the ceiling, 108 out-of-area events an episode).  At K = 8 on the project's 2-core machine 100 steps took 0.45-0.75 s a
    call (one thread, 20 states; 1 to 20 states cost about alike), so a deployment whose episodes are planned
    together can afford steps a training run cannot."""

    candidates: int = 32
    refine_steps: int = 0
    refine_lr: float = 1e-2
    draws: int = 16
    seed: int = 0
    eval_refine_steps: int | None = None
    eval_refine_lr: float | None = None
    refine_vertical: bool = True
    clip_vertical: bool = False

    def __post_init__(self) -> None:
        for name in ("refine_vertical", "clip_vertical"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"SlotPlannerConfig.{name} must be a bool, got {getattr(self, name)!r}")
        for name in ("candidates", "refine_steps", "draws", "seed", "eval_refine_steps"):
            value = getattr(self, name)
            if name == "eval_refine_steps" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < (1 if name == "draws" else 0):
                raise ValueError(
                    f"SlotPlannerConfig.{name} must be an integer >= {int(name == 'draws')}, got {value!r}"
                )
        for name in ("refine_lr", "eval_refine_lr"):
            value = getattr(self, name)
            if not (value is None and name == "eval_refine_lr") and not is_step_size(value):
                raise ValueError(f"SlotPlannerConfig.{name} must be a finite number > 0, got {value!r}")


def is_step_size(value: object) -> bool:
    """Whether ``value`` can be the refinement's Adam step size: a finite real number > 0 (not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0


class SlotPlanner:
    """``plan(states (N, 5K + 6), proposals (N, 11K)) -> (N, 11K)`` float32 formation-mode actions in [-1, 1].

    config: the scenario (``action_mode='formation'``, far field, one eavesdropper: the reward model's domain);
    states: flat states of :meth:`swarm_env.simulator.SwarmSimulator.states` (the flat env's observation).
    ``last_gain`` holds the model's expected reward of the plan less the proposal's, per state (reward units).
    """

    def __init__(self, config: SwarmConfig, planner: SlotPlannerConfig | None = None) -> None:
        self.cfg, self.opts = config, planner or SlotPlannerConfig()
        self.model = FormationRewardModel(config, draws=self.opts.draws, seed=self.opts.seed)
        self.rng = np.random.default_rng(self.opts.seed)
        self.width = config.num_uavs * FORMATION_ACTION_DIM
        self.last_gain = np.zeros(0)

    def _check(self, states: np.ndarray, proposals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        states, proposals = (
            np.atleast_2d(np.asarray(states, np.float64)),
            np.atleast_2d(np.asarray(proposals, np.float64)),
        )
        if proposals.shape[-1] != self.width or len(proposals) != len(states):
            raise ValueError(
                f"SlotPlanner.plan: proposals must be (N, {self.width}) for {len(states)} states, got {proposals.shape}"
            )
        for name, value in (("states", states), ("proposals", proposals)):
            if not np.all(np.isfinite(value)):
                raise ValueError(f"SlotPlanner.plan: {name} hold non-finite values")
        return states, np.clip(proposals, -1.0, 1.0)

    def candidates(self, proposals: np.ndarray) -> np.ndarray:
        """``(N, 1 + candidates, 11K)``: the proposal first, then its variants with the translation drawn
        uniformly in the disc of the horizontal speed limit (every UAV's translation channels set alike)."""
        n, k, c = len(proposals), self.cfg.num_uavs, self.opts.candidates
        radius = np.sqrt(self.rng.uniform(size=(n, c)))
        angle = self.rng.uniform(0.0, 2.0 * np.pi, size=(n, c))
        out = np.repeat(proposals.reshape(n, 1, k, FORMATION_ACTION_DIM), 1 + c, axis=1)
        out[:, 1:, :, 0] = (radius * np.cos(angle))[..., None]
        out[:, 1:, :, 1] = (radius * np.sin(angle))[..., None]
        return out.reshape(n, 1 + c, self.width)

    def plan(self, states: np.ndarray, proposals: np.ndarray) -> np.ndarray:
        states, proposals = self._check(states, proposals)
        n, m = len(states), 1 + self.opts.candidates
        positions, eve = self.model.decode(torch.as_tensor(states))
        eves = self.model.eve_draws(eve)  # one set of draws per state, shared by its candidates
        cands = torch.as_tensor(self.candidates(proposals))

        def score(actions: torch.Tensor, reps: int) -> torch.Tensor:
            flat = actions.reshape(n * reps, self.width)
            return self.model.expected_reward(
                positions.repeat_interleave(reps, 0),
                eve.repeat_interleave(reps, 0),
                flat,
                eves.repeat_interleave(reps, 0),
            ).reshape(n, reps)

        with torch.no_grad():
            scores = score(cands, m)
        best_i = scores.argmax(dim=1)
        best = cands[torch.arange(n), best_i].clone()
        best_score, start = scores[torch.arange(n), best_i].clone(), scores[:, 0]
        if self.opts.refine_steps:
            # A step is kept only if it commands no more UAVs outside the area than the best so far: the model's
            # out-of-area ramp prices a small excursion at a fraction of the env's full penalty.
            with torch.no_grad():
                _, best_outside = self.model.expected_reward(positions, eve, best, eves, count_outside=True)
            x = best.clone().requires_grad_(True)
            opt = torch.optim.Adam([x], lr=self.opts.refine_lr)
            for _ in range(self.opts.refine_steps):
                s, outside = self.model.expected_reward(positions, eve, torch.clamp(x, -1.0, 1.0), eves, True)
                better = (s.detach() > best_score) & (outside <= best_outside)
                best = torch.where(better.unsqueeze(-1), torch.clamp(x, -1.0, 1.0).detach(), best)
                best_score = torch.where(better, s.detach(), best_score)
                best_outside = torch.where(better, outside, best_outside)
                opt.zero_grad()
                (-s.sum()).backward()
                if not self.opts.refine_vertical:  # Adam moves nothing whose gradient is always zero
                    x.grad[:, 2::FORMATION_ACTION_DIM] = 0.0
                opt.step()
        self.last_gain = (best_score - start).numpy()
        plan = best.numpy()
        if self.opts.clip_vertical:
            plan = self.clip_vertical(positions.numpy(), eve.numpy(), plan)
        return plan.astype(np.float32)

    def clip_vertical(self, positions: np.ndarray, eve: np.ndarray, plans: np.ndarray) -> np.ndarray:
        """``plans (N, 11K)`` with every UAV's vertical vote moved alike by the least that keeps the commanded
        formation (:func:`swarm_env.slot.formation_targets`) :data:`VERTICAL_CLIP_MARGIN_M` inside the altitude
        range, from ``positions (N, K, 3)`` m and the observed eavesdropper ``eve (N, 3)`` m."""
        cfg, k = self.cfg, self.cfg.num_uavs
        low, high = (b[2] + s * VERTICAL_CLIP_MARGIN_M for b, s in zip(cfg.uav_bounds, (1.0, -1.0)))
        actions = np.array(plans, dtype=np.float64).reshape(len(plans), k, FORMATION_ACTION_DIM)
        for _ in range(3):  # the phase shifts depend a little on the centre: settle them
            z = formation_targets(positions, actions, eve, cfg)[..., 2]
            over = np.maximum(z.max(axis=-1) - high, 0.0) - np.maximum(low - z.min(axis=-1), 0.0)
            if not np.any(np.abs(over) > 0.0):
                break
            vote = actions[..., 2] - (over / (cfg.max_speed_vertical * cfg.slot_duration))[:, None]
            actions[..., 2] = np.clip(vote, -1.0, 1.0)
        return actions.reshape(plans.shape)

    def evaluation_copy(self) -> SlotPlanner:
        """A planner of the same scenario and options whose streams start at the seed: the one a learner
        evaluates with, restarted before every evaluation (:meth:`restart`), so an evaluation's plans depend on
        the policy alone and never draw from the training planner's streams.  It refines
        ``eval_refine_steps`` at ``eval_refine_lr`` where those are set."""
        steps = self.opts.refine_steps if self.opts.eval_refine_steps is None else self.opts.eval_refine_steps
        lr = self.opts.refine_lr if self.opts.eval_refine_lr is None else self.opts.eval_refine_lr
        deployed = dataclasses.replace(self.opts, refine_steps=steps, refine_lr=lr, eval_refine_steps=None)
        return SlotPlanner(self.cfg, dataclasses.replace(deployed, eval_refine_lr=None))

    def restart(self) -> None:
        """Both random streams back to the seed."""
        self.rng = np.random.default_rng(self.opts.seed)
        self.model.generator.manual_seed(self.opts.seed)

    def state_dict(self) -> dict:
        """The planner's random streams (its candidates' and the model's draws'): a checkpoint holding them
        resumes the plans an uninterrupted run would have made."""
        return {"rng": self.rng.bit_generator.state, "model_generator": self.model.generator.get_state()}

    def load_state_dict(self, sd: dict) -> None:
        self.rng.bit_generator.state = sd["rng"]
        self.model.generator.set_state(sd["model_generator"])


class PlannedPolicy:
    """``policy(obs (N, 5K + 6) | (5K + 6,)) -> action``: ``base``'s action planned by ``planner`` (flat setting,
    where the observation is the flat state)."""

    def __init__(self, base: Callable[[np.ndarray], np.ndarray], planner: SlotPlanner) -> None:
        self.base, self.planner = base, planner

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        single = obs.ndim == 1
        states = np.atleast_2d(obs)
        planned = self.planner.plan(states, np.atleast_2d(self.base(states)))
        return planned[0] if single else planned
