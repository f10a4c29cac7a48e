"""Reference ceiling: a per-step optimiser that plans with the exact current state.

At every slot it knows the UAV positions and the eavesdropper's current
position, and picks each UAV's velocity-mode action (the positions reachable
within one slot and the excitation weights) to maximise the slot's team reward
``w1 R_SE - w2 E / E_scale - r_P`` by Adam gradient ascent on the torch twin of
the physics (:mod:`agents.torch_physics`), from several random restarts in one
batch.  Candidates are ranked by the exact numpy reward.  It is not a policy a
UAV could run (it needs the eavesdropper's position and ~0.1 s of compute per
slot) but meant as the yardstick for "how close is learning to the achievable".
Caveat, measured: it plans against the eavesdropper's *current* position while the
reward is computed after the eavesdropper moves, and narrow nulls do not survive
that move; in one quick `deployments` run (K = 8) it scored 0.81 bps/Hz, below the
learned policies (1.09).  Planning against the predicted next position is open work.
"""

from __future__ import annotations

import numpy as np
import torch

from agents.torch_physics import flight_power, rates
from swarm_env import physics  # the physics API: the exact reward ranks the candidates


class PerStepOptimizer:
    """``act(positions (K, 3) m, eve_position (3,) m) -> action (K, 4)`` in [-1, 1] (velocity mode).

    config: the scenario's ``SwarmConfig`` (bounds, speed limits, reward weights).
    candidates: random actions scored by the exact reward (plus "hover, full weights");
    restarts: the best of them, refined together by gradient ascent;
    iterations, lr: Adam steps and step size on the action logits (0.01 moves a UAV ~0.1-0.2 m,
        the scale of the array's phase structure: lambda = 12.5 cm).
    """

    def __init__(self, config, candidates: int = 1024, restarts: int = 8, iterations: int = 100, lr: float = 0.01,
                 seed: int = 0) -> None:
        if config.action_mode != "velocity":
            raise ValueError("PerStepOptimizer plans velocity-mode actions; use action_mode='velocity'")
        if candidates < 1 or restarts < 1 or iterations < 1 or lr <= 0:
            raise ValueError(f"need candidates, restarts, iterations >= 1 and lr > 0; got {candidates}, "
                             f"{restarts}, {iterations}, {lr}")
        self.cfg = config
        self.candidates, self.restarts, self.iterations, self.lr = candidates, min(restarts, candidates + 1), iterations, lr
        self.generator = torch.Generator().manual_seed(seed)
        low, high = config.uav_bounds
        self.low = torch.tensor(low, dtype=torch.float64)
        self.high = torch.tensor(high, dtype=torch.float64)
        self.scale = torch.tensor([config.max_speed_horizontal] * 2 + [config.max_speed_vertical], dtype=torch.float64)

    def _apply(self, actions: torch.Tensor, positions: torch.Tensor):
        """The env's velocity-mode transition in torch: (new positions, weights, flown velocities,
        distance by which the unclipped move leaves the area)."""
        cfg = self.cfg
        velocity = actions[..., :3] * self.scale
        # sqrt(. + tiny): the norm's gradient is undefined at exactly zero velocity.
        horizontal = torch.sqrt((velocity[..., :2] ** 2).sum(-1, keepdim=True) + 1e-12)
        shrink = torch.clamp(cfg.max_speed_horizontal / horizontal, max=1.0)
        velocity = torch.cat([velocity[..., :2] * shrink, velocity[..., 2:]], dim=-1)
        desired = positions + velocity * cfg.slot_duration
        new = torch.maximum(torch.minimum(desired, self.high), self.low)
        outside = (torch.relu(desired - self.high) + torch.relu(self.low - desired)).sum(-1)
        weights = (actions[..., 3] + 1.0) * 0.5
        return new, weights, (new - positions) / cfg.slot_duration, outside

    def _surrogate(self, actions: torch.Tensor, positions: torch.Tensor, eve: torch.Tensor) -> torch.Tensor:
        """Smooth team reward per candidate: softplus for max(., 0), hinges for D_min and the area."""
        cfg = self.cfg
        new, weights, flown, outside = self._apply(actions, positions)
        r_bs, r_eve = rates(new, weights, eve.expand(new.shape[:-2] + (3,)), cfg)
        secrecy = torch.nn.functional.softplus(r_bs - r_eve, beta=8.0)
        energy = cfg.slot_duration * flight_power(flown, cfg).sum(-1) / cfg.energy_scale
        diff = new.unsqueeze(-2) - new.unsqueeze(-3)
        dist = torch.sqrt((diff * diff).sum(-1) + 1e-12)
        off = ~torch.eye(new.shape[-2], dtype=torch.bool)
        too_close = torch.relu(cfg.min_separation - dist)[..., off].sum(-1) / max(cfg.min_separation, 1e-9)
        return (cfg.secrecy_weight * secrecy - cfg.energy_weight * energy
                - 10.0 * cfg.collision_penalty * too_close - cfg.out_of_area_penalty * outside.sum(-1))

    def act(self, positions: np.ndarray, eve_position: np.ndarray) -> np.ndarray:
        """Best action found: random candidates ranked by the exact reward, the top ``restarts``
        refined by gradient ascent, the best of all returned."""
        pos = torch.as_tensor(np.asarray(positions, dtype=np.float64))
        eve = torch.as_tensor(np.asarray(eve_position, dtype=np.float64))
        k = pos.shape[0]
        random = torch.rand((self.candidates, k, 4), generator=self.generator, dtype=torch.float64) * 2 - 1
        hover = torch.zeros((1, k, 4), dtype=torch.float64)
        hover[..., 3] = 1.0
        start = torch.cat([hover, random])
        scores = self.exact_rewards(positions, eve_position, start.numpy())
        top = start[np.argsort(scores)[::-1][: self.restarts].copy()]
        logits = torch.atanh(top.clamp(-0.999, 0.999)).requires_grad_(True)
        opt = torch.optim.Adam([logits], lr=self.lr)
        positions_b = pos.expand((logits.shape[0],) + pos.shape)
        for _ in range(self.iterations):
            loss = -self._surrogate(torch.tanh(logits), positions_b, eve).sum()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        pool = torch.cat([top, torch.tanh(logits.detach())]).numpy()
        best = int(np.argmax(self.exact_rewards(positions, eve_position, pool)))
        return pool[best].astype(np.float32)

    def exact_rewards(self, positions: np.ndarray, eve_position: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``(N,)`` team rewards of ``actions (N, K, 4)`` with the numpy physics (eve at its current position)."""
        cfg = self.cfg
        with torch.no_grad():
            new, weights, flown, outside = self._apply(torch.as_tensor(actions, dtype=torch.float64),
                                                       torch.as_tensor(np.asarray(positions, dtype=np.float64)))
        new, weights, flown = new.numpy(), weights.numpy(), flown.numpy()
        secrecy = physics.secrecy_metrics(new, weights, eve_position, cfg).secrecy_rate
        energy = physics.flight_energy(flown, cfg) / cfg.energy_scale
        k = new.shape[-2]
        close = (physics.pairwise_distances(new) < cfg.min_separation) & ~np.eye(k, dtype=bool)
        clipped = (outside.numpy() > 1e-9).sum(-1)
        return (cfg.secrecy_weight * secrecy - cfg.energy_weight * energy
                - cfg.collision_penalty * close.sum((-1, -2)) - cfg.out_of_area_penalty * clipped)


__all__ = ["PerStepOptimizer"]
