"""Reference ceiling: a per-step optimiser that plans with the exact state of the slot.

At every slot it knows the UAV positions and where the eavesdropper is when the
slot's reward is computed (``env.next_eve_position()``, an oracle), and picks
each UAV's velocity-mode action (a position reachable within one slot and an
excitation weight) to maximise that slot's team reward
``w1 R_SE - w2 E / E_scale - r_P``.  Three stages:

1. **Coarse moves**, scored as if the eavesdropper were nulled (``R_bs`` minus
   energy and penalties, exact numpy physics): hovering, rigid translations of
   the swarm and independent random moves, all at full weight.
2. **Null steering** of the best ``restarts`` of them.  The beam is steered at
   the BS from the array centre, so the eavesdropper sees
   ``AF = sum_k I_k exp(j c_p d_k . (u_E - u_B))``: moving UAV k by a few
   centimetres along ``u_E - u_B`` sets its phase there without touching the BS
   gain.  Equal weights with phases spread evenly over the circle give AF = 0;
   a few fixed-point sweeps absorb the centre's shift.
3. **Gradient ascent** (Adam, small steps) on the torch twin of the physics
   (:mod:`swarm_env.torch_physics`) from each steered candidate, for the cases the
   closed-form steering cannot reach (eavesdropper near the BS direction,
   clipped moves).

Everything is ranked by the exact numpy reward and the best action is returned.
It is not a policy a UAV could run (it needs the eavesdropper's future
position and ~0.1 s of compute per slot) but the yardstick for "how close is
learning to the achievable".  It is greedy: it does not plan flights over
several slots.
"""

from __future__ import annotations

import numpy as np
import torch

from swarm_env import physics  # the physics API: the exact reward ranks the candidates
from swarm_env.controllers.targeting import planning_config, target_eavesdropper
from swarm_env.slot import slot_outcome, team_reward, velocity_move
from swarm_env.torch_physics import flight_power, rates
from swarm_env.torch_physics import velocity_move as torch_velocity_move

_MAX_NULL_SHIFT_M = 2.0  # larger corrections (eavesdropper almost behind the BS) are left to the gradient


def adam_ascent(objective, actions: np.ndarray, iterations: int, lr: float) -> np.ndarray:
    """Adam ascent of ``objective(actions (N, K, 4) tensor) -> (N,)`` from ``actions``, each
    candidate independently (the sum's gradient), kept inside [-1, 1]; float64 throughout."""
    start = torch.as_tensor(actions, dtype=torch.float64)
    step = torch.zeros_like(start, requires_grad=True)
    opt = torch.optim.Adam([step], lr=lr)
    for _ in range(iterations):
        loss = -objective(torch.clamp(start + step, -1.0, 1.0)).sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return torch.clamp(start + step.detach(), -1.0, 1.0).numpy()


class PerStepOptimizer:
    """``act(positions (K, 3) m, eve_position (3,) m) -> action (K, 4)`` in [-1, 1] (velocity mode).

    - config: the scenario's ``SwarmConfig`` (bounds, speed limits, reward weights).
    - eve_position: where the eavesdropper is when the planned slot's reward is computed.
    - candidates: coarse moves scored (plus "hover, full weights");
    - restarts: the best of them, null-steered and refined by gradient ascent;
    - iterations, lr: Adam steps and step size in action units (1e-4 moves a UAV 2 mm
      horizontally, well below lambda = 12.5 cm);
    - sweeps: fixed-point sweeps of the null steering.
    """

    def __init__(
        self,
        config,
        candidates: int = 512,
        restarts: int = 8,
        iterations: int = 40,
        lr: float = 1e-4,
        sweeps: int = 4,
        seed: int = 0,
    ) -> None:
        if config.action_mode != "velocity":
            raise ValueError("PerStepOptimizer plans velocity-mode actions; use action_mode='velocity'")
        for name, value, minimum in (
            ("candidates", candidates, 1),
            ("restarts", restarts, 1),
            ("iterations", iterations, 0),
            ("sweeps", sweeps, 0),
        ):
            if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                raise ValueError(f"PerStepOptimizer.{name} must be an integer >= {minimum}, got {value!r}")
        if not np.isfinite(lr) or lr <= 0:
            raise ValueError(f"PerStepOptimizer.lr must be a finite number > 0, got {lr!r}")
        self.cfg = planning_config(config)
        self.candidates, self.restarts, self.iterations, self.lr, self.sweeps = (
            candidates,
            min(restarts, candidates + 1),
            iterations,
            lr,
            sweeps,
        )
        self.rng = np.random.default_rng(seed)
        low, high = config.uav_bounds
        self.low, self.high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
        self.scale = np.array([config.max_speed_horizontal] * 2 + [config.max_speed_vertical])
        self.bs = np.asarray(config.bs_position, dtype=np.float64)

    # ------------------------------------------------------------------ transition
    def _apply_numpy(self, actions: np.ndarray, positions: np.ndarray):
        """The env's velocity-mode transition: (new positions, weights, flown velocities, UAVs clipped)."""
        new, clipped = velocity_move(positions, actions, self.cfg)
        return new, (actions[..., 3] + 1.0) * 0.5, (new - positions) / self.cfg.slot_duration, clipped

    def _to_actions(self, positions: np.ndarray, targets: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """Velocity-mode actions that fly from ``positions`` to ``targets (N, K, 3)`` in one slot."""
        velocity = (targets - positions) / self.cfg.slot_duration
        return np.concatenate([np.clip(velocity / self.scale, -1.0, 1.0), 2.0 * weights[..., None] - 1.0], axis=-1)

    # ---------------------------------------------------------------------- scores
    def exact_rewards(
        self, positions: np.ndarray, eve_position: np.ndarray, actions: np.ndarray, assume_null: bool = False
    ) -> np.ndarray:
        """``(N,)`` team rewards of ``actions (N, K, 4)``: the env's own slot
        (:func:`swarm_env.slot.slot_outcome`) with the eavesdropper at ``eve_position``.
        ``assume_null``: score ``R_bs`` in place of the secrecy rate (the coarse stage)."""
        actions = np.asarray(actions, dtype=np.float64)
        positions = np.broadcast_to(np.asarray(positions, dtype=np.float64), actions.shape[:-1] + (3,))
        _, _, outcome = slot_outcome(positions, actions, eve_position, self.cfg)
        if assume_null:
            return team_reward(outcome.metrics.rate_bs, outcome.rewards, self.cfg)
        return outcome.team_reward

    # ---------------------------------------------------------------------- stages
    def _coarse(self, k: int) -> np.ndarray:
        """``(1 + candidates, K, 4)``: hover, then rigid translations and independent moves, full weight.
        Speeds stay below 80 % of the limits so that the null-steering shifts are not clipped."""
        n = self.candidates
        n_rigid = n // 2
        rigid = np.broadcast_to(self.rng.uniform(-0.55, 0.55, (n_rigid, 1, 3)), (n_rigid, k, 3))
        free = self.rng.uniform(-0.55, 0.55, (n - n_rigid, k, 3))
        moves = np.concatenate([np.zeros((1, k, 3)), rigid, free])
        return np.concatenate([moves, np.ones(moves.shape[:-1] + (1,))], axis=-1)

    def _steer_null(self, positions: np.ndarray, eve: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Null-steered copies of ``actions (N, K, 4)``: sub-wavelength shifts along ``u_E - u_B``."""
        k = positions.shape[-2]
        if k < 2 or self.sweeps == 0:
            return actions.copy()
        cp = self.cfg.phase_constant
        new, _, _, _ = self._apply_numpy(actions, positions)
        moved = new.copy()
        targets = None
        for _ in range(self.sweeps):
            centre = moved.mean(axis=-2, keepdims=True)
            delta = physics.unit_vector(eve - centre[:, 0]) - physics.unit_vector(self.bs - centre[:, 0])
            norm = np.linalg.norm(delta, axis=-1, keepdims=True)
            phase = cp * np.einsum("nkd,nd->nk", moved - centre, delta)
            if targets is None:
                # Evenly spread phases, assigned in the UAVs' current phase order (small shifts).
                order = np.argsort(np.mod(phase, 2 * np.pi), axis=-1)
                targets = np.empty_like(phase)
                np.put_along_axis(targets, order, np.broadcast_to(2 * np.pi * np.arange(k) / k, phase.shape), -1)
            # The common rotation is free: take the one closest to the current phases.
            rotation = np.angle(np.exp(1j * (phase - targets)).sum(-1, keepdims=True))
            error = np.angle(np.exp(1j * (targets + rotation - phase)))
            moved = (
                moved
                + (error / (cp * np.maximum(norm, 1e-12)))[..., None] * (delta / np.maximum(norm, 1e-12))[:, None, :]
            )
        ok = np.all(np.linalg.norm(moved - new, axis=-1) < _MAX_NULL_SHIFT_M, axis=-1)
        steered = self._to_actions(positions, moved, np.ones(moved.shape[:-1]))
        return np.where(ok[:, None, None], steered, actions)

    def _surrogate(self, actions: torch.Tensor, positions: torch.Tensor, eve: torch.Tensor) -> torch.Tensor:
        """Smooth team reward per candidate: softplus for max(., 0), hinges for D_min and the area."""
        cfg = self.cfg
        new, outside = torch_velocity_move(positions, actions, cfg)
        weights = (actions[..., 3] + 1.0) * 0.5
        r_bs, r_eve = rates(new, weights, eve.expand(new.shape[:-2] + (3,)), cfg)
        secrecy = torch.nn.functional.softplus(r_bs - r_eve, beta=8.0)
        energy = cfg.slot_duration * flight_power((new - positions) / cfg.slot_duration, cfg) / cfg.energy_scale
        diff = new.unsqueeze(-2) - new.unsqueeze(-3)
        dist = torch.sqrt((diff * diff).sum(-1) + 1e-12)
        off = ~torch.eye(new.shape[-2], dtype=torch.bool)
        too_close = (torch.relu(cfg.min_separation - dist) * off).sum(-1) / max(cfg.min_separation, 1e-9)
        uav_terms = (
            -cfg.energy_weight * energy - 10.0 * cfg.collision_penalty * too_close - cfg.out_of_area_penalty * outside
        )
        return team_reward(secrecy, uav_terms, cfg)

    def _refine(self, positions: np.ndarray, eve: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Adam ascent on the surrogate from each of ``actions (N, K, 4)``, kept inside [-1, 1]."""
        if self.iterations == 0:
            return actions.copy()
        pos = torch.as_tensor(positions, dtype=torch.float64).expand(actions.shape[:-1] + (3,))
        eve_t = torch.as_tensor(eve, dtype=torch.float64)
        return adam_ascent(lambda a: self._surrogate(a, pos, eve_t), actions, self.iterations, self.lr)

    # ------------------------------------------------------------------------- act
    def act(self, positions: np.ndarray, eve_position: np.ndarray) -> np.ndarray:
        """Best action found for the slot whose reward sees the eavesdropper at ``eve_position`` (``(E, 3)``:
        it plans against :func:`~swarm_env.controllers.targeting.target_eavesdropper`)."""
        positions = np.asarray(positions, dtype=np.float64)
        eve = target_eavesdropper(positions, eve_position, self.cfg)
        if positions.ndim != 2 or positions.shape[1] != 3 or eve.shape != (3,):
            raise ValueError(
                f"PerStepOptimizer.act needs positions (K, 3) and eve_position (3,), got "
                f"{positions.shape} and {eve.shape}"
            )
        if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(eve))):
            raise ValueError("PerStepOptimizer.act: positions and eve_position must be finite")
        coarse = self._coarse(positions.shape[0])
        scores = self.exact_rewards(positions, eve, coarse, assume_null=True)
        top = coarse[np.argsort(scores)[::-1][: self.restarts]]
        steered = self._steer_null(positions, eve, top)
        refined = self._refine(positions, eve, steered)
        pool = np.concatenate([top, steered, refined])
        best = int(np.argmax(self.exact_rewards(positions, eve, pool)))
        return pool[best].astype(np.float32)


__all__ = ["PerStepOptimizer", "adam_ascent"]
