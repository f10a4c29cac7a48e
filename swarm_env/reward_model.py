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
out-of-area flag is left out (the formation mode's rigid shift keeps the UAVs inside).
"""

from __future__ import annotations

import math

import torch

from swarm_env import torch_physics
from swarm_env.config import SwarmConfig
from swarm_env.slot import FORMATION_ACTION_DIM, team_reward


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

    def decode(self, states: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(positions (N, K, 3) m, eavesdropper (N, 3) m)`` from flat states ``(N, S)``."""
        k = self.cfg.num_uavs
        s = states.to(torch.float64)
        positions = self.low + (s[:, :3 * k].reshape(-1, k, 3) + 1.0) * 0.5 * self.span
        xy = self.eve_low + (s[:, 3 * k:3 * k + 2] + 1.0) * 0.5 * self.eve_span
        return positions, torch.cat([xy, torch.zeros_like(xy[:, :1])], dim=-1)

    def eve_draws(self, eve: torch.Tensor) -> torch.Tensor:
        """``(N, M, 3)`` m: where the eavesdropper seen at ``eve (N, 3)`` may be when the slot is paid."""
        cfg = self.cfg
        offset = torch.rand(1, generator=self.generator, dtype=torch.float64) * 2.0 * math.pi
        angles = offset + torch.arange(self.draws, dtype=torch.float64) * (2.0 * math.pi / self.draws)
        step = cfg.eve_mean_speed * cfg.slot_duration * torch.stack(
            [torch.cos(angles), torch.sin(angles), torch.zeros_like(angles)], dim=-1)  # (M, 3)
        return eve.unsqueeze(1) + step.unsqueeze(0)

    def __call__(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        positions, eve = self.decode(states)
        return self.expected_reward(positions, eve, actions, self.eve_draws(eve))

    def expected_reward(self, positions: torch.Tensor, eve: torch.Tensor, actions: torch.Tensor,
                        eves: torch.Tensor) -> torch.Tensor:
        """``(N,)``: the smooth team reward of ``actions (N, 11K)`` from ``positions (N, K, 3)`` m with the
        eavesdropper seen at ``eve (N, 3)`` m, averaged over her positions ``eves (N, M, 3)`` m at pay time."""
        cfg, k = self.cfg, self.cfg.num_uavs
        a = actions.to(torch.float64).reshape(-1, k, FORMATION_ACTION_DIM)
        new = torch_physics.formation_move(positions, a, eve, cfg)
        weights = (a[..., -1] + 1.0) * 0.5
        r_bs, r_eve = torch_physics.rates(new.unsqueeze(1), weights.unsqueeze(1), eves, cfg)  # (N, M)
        secrecy = torch.nn.functional.softplus(r_bs - r_eve, beta=self.beta).mean(-1)
        energy = cfg.slot_duration * torch_physics.flight_power((new - positions) / cfg.slot_duration, cfg)
        diff = new.unsqueeze(-2) - new.unsqueeze(-3)
        dist = torch.sqrt((diff * diff).sum(-1) + 1e-12)
        off = ~torch.eye(k, dtype=torch.bool)
        close = (torch.relu(cfg.min_separation + 0.01 - dist) * off).sum(-1) / max(cfg.min_separation, 1e-9)
        uav_terms = -cfg.energy_weight * energy / cfg.energy_scale - 10.0 * cfg.collision_penalty * close
        return team_reward(secrecy, uav_terms, cfg)


__all__ = ["FormationRewardModel"]
