"""The slot's team reward as a differentiable function of a flat state and a formation-mode action.

For learners that optimise through the physics (analytic policy gradients, as wireless learned beamforming
trains on the rate itself): :class:`FormationRewardModel` decodes the UAV positions and the eavesdropper from
the flat state (:meth:`swarm_env.simulator.SwarmSimulator.states`, float32 in [-1, 1]), flies the action with
the torch twin of the formation mode (:func:`swarm_env.torch_physics.formation_move`) and averages the team
reward of eq. (20) over draws of where she may be when the slot is paid.  Her next step is exogenous noise
the model samples: ``draws`` headings spread evenly around the circle (rotated by a random offset per call)
at the Gauss-Markov mean speed, so the gradient favours nulls that survive any step she may take.

The model is the env's slot up to three smooth stand-ins: ``R_SE = [R_bs - R_eve]^+`` is a softplus
(sharpness ``beta``), the collision count a hinge ``10 r_P (D_min + 1 cm - d)^+ / D_min`` per pair, and the
out-of-area flag (a commanded position outside the area, which the rigid shift then moves back) a ramp to the
full penalty over :data:`OUT_OF_AREA_RAMP_M` of excursion.  (Without that term the first APG runs learned to
command formations past the edge: 7-8 out-of-area events per episode against the clone's 1.4.)
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

from swarm_env import torch_physics
from swarm_env.config import SwarmConfig
from swarm_env.slot import FORMATION_ACTION_DIM, team_reward

#: m: the out-of-area stand-in ramps from 0 to the env's full penalty over this much excursion of a commanded
#: position (the env's flag is a step at 0; a ramp gives the gradient that pulls the formation back inside).
OUT_OF_AREA_RAMP_M = 0.05


class FormationRewardModel:
    """``model(states (N, S), actions (N, 11K)) -> (N,)`` expected team reward, differentiable in the actions.

    config: the scenario (``action_mode='formation'``); draws: eavesdropper steps averaged per state;
    beta: the softplus sharpness of ``[.]^+``; seed: the draws' rotation stream.
    """

    def __init__(self, config: SwarmConfig, draws: int = 16, beta: float = 8.0, seed: int = 0) -> None:
        if config.action_mode != "formation":
            raise ValueError(f"FormationRewardModel needs action_mode='formation', got {config.action_mode!r}")
        if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
            raise ValueError(f"FormationRewardModel.draws must be an integer >= 1, got {draws!r}")
        self.cfg, self.draws, self.beta = config, draws, float(beta)
        self.generator = torch.Generator().manual_seed(seed)
        low, high = (torch.tensor(b, dtype=torch.float64) for b in config.uav_bounds)
        self.low, self.span = low, high - low
        self.eve_low = torch.tensor([config.eve_area_x[0], config.eve_area_y[0]], dtype=torch.float64)
        self.eve_span = torch.tensor([config.eve_area_x[1], config.eve_area_y[1]], dtype=torch.float64) - self.eve_low
        self.bs = torch.tensor(config.bs_position, dtype=torch.float64)
        # m: the phase state's step scale, as SwarmSimulator.phase_features
        self.largest_step = (config.eve_mean_speed + 3.0 * config.eve_speed_std) * config.slot_duration

    def decode(self, states: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(positions (N, K, 3) m, eavesdropper (N, 3) m)`` from flat states ``(N, S)``."""
        k = self.cfg.num_uavs
        s = states.to(torch.float64)
        positions = self.low + (s[:, : 3 * k].reshape(-1, k, 3) + 1.0) * 0.5 * self.span
        xy = self.eve_low + (s[:, 3 * k : 3 * k + 2] + 1.0) * 0.5 * self.eve_span
        return positions, torch.cat([xy, torch.zeros_like(xy[:, :1])], dim=-1)

    def eve_draws(self, eve: torch.Tensor) -> torch.Tensor:
        """``(N, M, 3)`` m: where the eavesdropper seen at ``eve (N, 3)`` may be when the slot is paid."""
        cfg = self.cfg
        offset = torch.rand(1, generator=self.generator, dtype=torch.float64) * 2.0 * math.pi
        angles = offset + torch.arange(self.draws, dtype=torch.float64) * (2.0 * math.pi / self.draws)
        step = (
            cfg.eve_mean_speed
            * cfg.slot_duration
            * torch.stack([torch.cos(angles), torch.sin(angles), torch.zeros_like(angles)], dim=-1)
        )  # (M, 3)
        return eve.unsqueeze(1) + step.unsqueeze(0)

    def __call__(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        positions, eve = self.decode(states)
        return self.expected_reward(positions, eve, actions, self.eve_draws(eve))

    def expected_reward(
        self,
        positions: torch.Tensor,
        eve: torch.Tensor,
        actions: torch.Tensor,
        eves: torch.Tensor,
        count_outside: bool = False,
    ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """``(N,)``: the smooth team reward of ``actions (N, 11K)`` from ``positions (N, K, 3)`` m with the
        eavesdropper seen at ``eve (N, 3)`` m, averaged over her positions ``eves (N, M, 3)`` m at pay time.
        ``count_outside``: also ``(N,)``, how many UAVs the actions command outside the area, from the same move:
        the env's out-of-area count, a step where the model has a ramp (a plan the model prices at 2 % of the
        penalty for 1 mm of excursion the env charges in full)."""
        a = actions.to(torch.float64).reshape(-1, self.cfg.num_uavs, FORMATION_ACTION_DIM)
        new, outside = torch_physics.formation_move(positions, a, eve, self.cfg, excursion=True)
        reward = self.slot_reward(positions, new, (a[..., -1] + 1.0) * 0.5, eves, outside)
        return (reward, (outside > 0).sum(-1)) if count_outside else reward

    def slot_reward(
        self,
        positions: torch.Tensor,
        new: torch.Tensor,
        weights: torch.Tensor,
        eves: torch.Tensor,
        outside: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """``(N,)``: the smooth team reward of the move ``positions -> new (N, K, 3)`` m with excitation
        ``weights (N, K)``, averaged over the eavesdropper's positions ``eves (N, M, 3)`` m at pay time;
        ``outside (N, K)`` m: how far each commanded position lay outside the area (None: nowhere)."""
        cfg, k = self.cfg, self.cfg.num_uavs
        r_bs, r_eve = torch_physics.rates(new.unsqueeze(1), weights.unsqueeze(1), eves, cfg)  # (N, M)
        secrecy = torch.nn.functional.softplus(r_bs - r_eve, beta=self.beta).mean(-1)
        energy = cfg.slot_duration * torch_physics.flight_power((new - positions) / cfg.slot_duration, cfg)
        diff = new.unsqueeze(-2) - new.unsqueeze(-3)
        dist = torch.sqrt((diff * diff).sum(-1) + 1e-12)
        off = ~torch.eye(k, dtype=torch.bool)
        close = (torch.relu(cfg.min_separation + 0.01 - dist) * off).sum(-1) / max(cfg.min_separation, 1e-9)
        uav_terms = -cfg.energy_weight * energy / cfg.energy_scale - 10.0 * cfg.collision_penalty * close
        if outside is not None:
            uav_terms = uav_terms - cfg.out_of_area_penalty * torch.clamp(outside / OUT_OF_AREA_RAMP_M, max=1.0)
        return team_reward(secrecy, uav_terms, cfg)

    # ------------------------------------------------------------ multi-slot windows (phase observation)
    def encode(
        self, positions: torch.Tensor, weights: torch.Tensor, eve: torch.Tensor, previous_eve: torch.Tensor
    ) -> torch.Tensor:
        """The flat state ``(N, 5K + 6)`` of :meth:`swarm_env.simulator.SwarmSimulator.states` with
        ``observation='phase'``, differentiable: UAVs at ``positions (N, K, 3)`` m with ``weights (N, K)``, the
        eavesdropper at ``eve (N, 3)`` m, one slot after ``previous_eve (N, 3)`` m (float64)."""
        cfg = self.cfg
        q = 2.0 * (positions - self.low) / self.span - 1.0
        xy = 2.0 * (eve[:, :2] - self.eve_low) / self.eve_span - 1.0
        centre = positions.mean(dim=-2)
        g = torch_physics._unit(eve - centre) - torch_physics._unit(self.bs - centre)
        psi = cfg.phase_constant * torch.einsum("nkd,nd->nk", positions - centre.unsqueeze(-2), g)
        cos_psi, sin_psi = torch.cos(psi), torch.sin(psi)
        total = torch.clamp(weights.sum(-1, keepdim=True), min=1e-12)
        af = (
            torch.cat([(weights * cos_psi).sum(-1, keepdim=True), (weights * sin_psi).sum(-1, keepdim=True)], dim=-1)
            / total
        )
        step = (eve[:, :2] - previous_eve[:, :2]) / self.largest_step
        state = torch.cat([q.reshape(len(q), -1), xy, cos_psi, sin_psi, af, step], dim=-1)
        return torch.clamp(state, -1.0, 1.0)

    def eve_paths(self, states: torch.Tensor, horizon: int) -> torch.Tensor:
        """``(N, horizon, 3)`` m: sampled Gauss-Markov futures of the eavesdropper of ``states``, her speed and
        heading read from her last step (the mean heading, unobserved, taken as her heading; no wall
        reflection: a window of 8 slots moves her ~40 m in an area 440 m wide)."""
        cfg = self.cfg
        _, eve = self.decode(states)
        last = states[:, -2:].to(torch.float64) * self.largest_step
        speed = torch.linalg.vector_norm(last, dim=-1) / cfg.slot_duration
        heading = torch.atan2(last[:, 1], last[:, 0])
        mean_heading = heading
        a, scale = cfg.eve_memory, math.sqrt(1.0 - cfg.eve_memory**2)
        xy, path = eve[:, :2], []
        for _ in range(horizon):
            w = torch.randn((len(states), 2), generator=self.generator, dtype=torch.float64)
            speed = torch.clamp(a * speed + (1 - a) * cfg.eve_mean_speed + scale * cfg.eve_speed_std * w[:, 0], min=0.0)
            heading = a * heading + (1 - a) * mean_heading + scale * cfg.eve_heading_std * w[:, 1]
            xy = xy + cfg.slot_duration * speed.unsqueeze(-1) * torch.stack(
                [torch.cos(heading), torch.sin(heading)], -1
            )
            path.append(torch.cat([xy, torch.zeros_like(xy[:, :1])], dim=-1))
        return torch.stack(path, dim=1)

    def rollout(
        self,
        policy: Callable[[torch.Tensor], torch.Tensor],
        states: torch.Tensor,
        horizon: int,
        discount: float = 1.0,
        eve_path: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Fly ``policy`` (flat states ``(N, 5K + 6)`` float32 -> actions ``(N, 11K)`` in [-1, 1]) for ``horizon``
        slots from ``states`` through the twin, the eavesdropper on ``eve_path (N, horizon, 3)`` m (default
        :meth:`eve_paths`, sampled): returns (the discounted mean of the slots' smooth team rewards ``(N,)``,
        the UAV positions after each slot ``(N, horizon, K, 3)`` m).  Differentiable in the policy's parameters
        through every slot (the next state is the twin's, as in analytic policy gradients / SHAC)."""
        if self.cfg.observation != "phase" or self.cfg.num_eavesdroppers != 1:
            raise ValueError(
                "FormationRewardModel.rollout needs observation='phase' and one eavesdropper (the "
                f"state it re-encodes), got {self.cfg.observation!r} with {self.cfg.num_eavesdroppers}"
            )
        if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
            raise ValueError(f"FormationRewardModel.rollout: horizon must be an integer >= 1, got {horizon!r}")
        if eve_path is None:
            eve_path = self.eve_paths(states, horizon)
        positions, eve = self.decode(states)
        k, total, norm, trail = self.cfg.num_uavs, 0.0, 0.0, []
        state = states.to(torch.float32)
        for t in range(horizon):
            a = torch.clamp(policy(state), -1.0, 1.0).to(torch.float64).reshape(-1, k, FORMATION_ACTION_DIM)
            new, outside = torch_physics.formation_move(positions, a, eve, self.cfg, excursion=True)
            weights = (a[..., -1] + 1.0) * 0.5
            nxt = eve_path[:, t]
            total = total + discount**t * self.slot_reward(positions, new, weights, nxt.unsqueeze(1), outside)
            norm += discount**t
            state = self.encode(new, weights, nxt, eve).to(torch.float32)
            positions, eve = new, nxt
            trail.append(new)
        return total / norm, torch.stack(trail, dim=1)


__all__ = ["FormationRewardModel"]
