"""The causal controller's sample-average fallback (its part 3, :mod:`swarm_env.controllers.causal`).

Where the full end-fire line does not fit (the eavesdropper close to the BS direction) and in gathering slots,
the controller draws ``draws`` next eavesdropper positions from the Gauss-Markov model (from the observed
position and its own estimates of her speed, heading and mean heading, with its own seeded noise), ascends the
mean smooth team reward over them with Adam on the torch twin from several starting formations, and picks the
action whose exact mean reward (:func:`swarm_env.slot.slot_outcome`) over fresh draws is best.

:class:`SampleAverageFallback` is a mixin of :class:`~swarm_env.controllers.causal.CausalController`: it
reads the controller's configuration and formations (``cfg``, ``rng``, ``formation``, ``_reachable_formation``,
``_to_actions``, ...) and keeps the eavesdropper estimates on it.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from swarm_env import physics
from swarm_env.controllers.optimizer import adam_ascent
from swarm_env.eavesdropper import EveState, eve_position_3d, gauss_markov_step
from swarm_env.slot import slot_outcome, team_reward, velocity_move
from swarm_env.torch_physics import flight_power as torch_flight_power
from swarm_env.torch_physics import rates as torch_rates
from swarm_env.torch_physics import velocity_move as torch_velocity_move


class SampleAverageFallback:
    """The eavesdropper's estimates and the sample-average fallback (module docstring)."""

    # ------------------------------------------------------------- the eavesdropper
    def _observe_eve(self, eve_xy: np.ndarray) -> None:
        """Update the estimates of the eavesdropper's speed, heading and mean heading from her displacement."""
        cfg = self.cfg
        if self._prev_eve is not None:
            d = eve_xy - self._prev_eve
            dist = float(np.linalg.norm(d))
            self._speed = dist / cfg.slot_duration
            if dist > 1e-9:
                heading = math.atan2(d[1], d[0])
                unit = d / dist
                # After a reflection at a wall the model mirrors the mean heading too: mirror the
                # running mean when she is near a wall it points into and she now moves away from it.
                near = (cfg.eve_mean_speed + 3.0 * cfg.eve_speed_std) * cfg.slot_duration
                for axis, (lo, hi) in enumerate((cfg.eve_area_x, cfg.eve_area_y)):
                    m = self._mean_vec[axis]
                    if (eve_xy[axis] > hi - near and m > 0 > unit[axis]) or (
                        eve_xy[axis] < lo + near and m < 0 < unit[axis]
                    ):
                        self._mean_vec[axis] = -m
                self._mean_vec = self._mean_vec + unit
                self._heading = heading
        self._prev_eve = eve_xy.copy()

    def eve_draws(self, eve_xy: np.ndarray, n: int) -> np.ndarray:
        """``(n, 3)`` m: samples of the eavesdropper's next position from the Gauss-Markov model, started at
        the observed position with the estimated speed, heading and mean heading (uniform headings
        when nothing has been observed yet), with the controller's own standard-normal noise."""
        cfg = self.cfg
        if self._heading is None:
            heading = self.rng.uniform(-np.pi, np.pi, n)
            mean_heading = heading
        else:
            heading = np.full(n, self._heading)
            norm = np.linalg.norm(self._mean_vec)
            mean = math.atan2(self._mean_vec[1], self._mean_vec[0]) if norm > 1e-9 else self._heading
            # Keep the mean within pi of the heading (the model mixes the two linearly).
            mean = self._heading + (mean - self._heading + np.pi) % (2 * np.pi) - np.pi
            mean_heading = np.full(n, mean)
        speed = np.full(n, cfg.eve_mean_speed if self._speed is None else self._speed)
        state = EveState(np.broadcast_to(eve_xy, (n, 2)).copy(), speed, heading, mean_heading)
        noise = self.rng.standard_normal((n, 2))
        return eve_position_3d(gauss_markov_step(state, noise, cfg).position_xy)

    # -------------------------------------------------------------------- fallback
    def _surrogate(self, actions: torch.Tensor, positions: torch.Tensor, eve: torch.Tensor) -> torch.Tensor:
        """``(N,)``: the smooth team reward of ``actions (N, K, 4)`` averaged over the eavesdropper
        draws ``eve (M, 3)``: softplus for max(., 0), hinges for D_min and the area."""
        cfg = self.cfg
        new, outside = torch_velocity_move(positions, actions, cfg)
        weights = (actions[..., 3] + 1.0) * 0.5
        r_bs, r_eve = torch_rates(new.unsqueeze(1), weights.unsqueeze(1), eve.unsqueeze(0), cfg)  # (N, M)
        secrecy = torch.nn.functional.softplus(r_bs - r_eve, beta=8.0).mean(-1)
        energy = cfg.slot_duration * torch_flight_power((new - positions) / cfg.slot_duration, cfg) / cfg.energy_scale
        diff = new.unsqueeze(-2) - new.unsqueeze(-3)
        dist = torch.sqrt((diff * diff).sum(-1) + 1e-12)
        off = ~torch.eye(new.shape[-2], dtype=torch.bool)
        too_close = (torch.relu(cfg.min_separation + self.margin - dist) * off).sum(-1) / max(cfg.min_separation, 1e-9)
        uav_terms = (
            -cfg.energy_weight * energy - 10.0 * cfg.collision_penalty * too_close - cfg.out_of_area_penalty * outside
        )
        return team_reward(secrecy, uav_terms, cfg)

    def mean_rewards(self, positions: np.ndarray, actions: np.ndarray, eve_draws: np.ndarray) -> np.ndarray:
        """``(N,)``: the exact team reward of ``actions (N, K, 4)`` averaged over ``eve_draws (M, 3)``
        (:func:`swarm_env.slot.slot_outcome`, the env's own slot)."""
        n, m, k = actions.shape[0], eve_draws.shape[0], positions.shape[0]
        pos = np.broadcast_to(positions, (n, m, k, 3))
        act = np.broadcast_to(actions[:, None], (n, m, k, 4))
        _, _, outcome = slot_outcome(pos, act, np.broadcast_to(eve_draws, (n, m, 3)), self.cfg)
        return outcome.team_reward.mean(axis=-1)

    def _fallback(self, positions: np.ndarray, eve: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Sample-average optimisation from ``targets`` (the partial line, or a gathering move) and the
        lines with every number of zeroing factors (and the tilted full lines) that fit the area and
        ``fallback_length``, around the targets' centre and the swarm's, moved where every UAV reaches
        them in one slot, and from which the track's formation is reachable within two slots."""
        starts, labels = [targets], ["plan"]
        centres = [targets.mean(axis=0), positions.mean(axis=0)]
        u_e, u_b = physics.unit_vector(eve - centres[0]), physics.unit_vector(self.bs - centres[0])
        gamma = math.acos(float(np.clip(np.dot(u_e, u_b), -1.0, 1.0)))
        options = [(z, 0.0) for z in range(self.full_zeros, -1, -1)]
        options += [(self.full_zeros, f * gamma) for f in self.tilts]
        for z, tilt in options:
            for centre in centres:
                planned = self.formation(centre, eve, zeros=z, tilt=tilt)
                if planned is None or planned[1].length > self.fallback_length:
                    continue
                found = self._reachable_formation(positions, eve, planned, tilt)
                if (
                    found is not None
                    and self._reachable(found[0], self._track_targets, slots=2.0)
                    and not any(np.max(np.abs(found[0] - t)) < 1e-6 for t in starts)
                ):
                    starts.append(found[0])
                    labels.append(f"zeros={z}" + (f" tilt={tilt / gamma:g}gamma" if tilt else ""))
        start = self._to_actions(positions, np.stack(starts))
        draws = self.eve_draws(eve[:2], self.draws)
        pool = [start]
        if self.iterations > 0:
            pos_t = torch.as_tensor(positions, dtype=torch.float64)
            eve_t = torch.as_tensor(draws, dtype=torch.float64)
            pool.append(adam_ascent(lambda a: self._surrogate(a, pos_t, eve_t), start, self.iterations, self.lr))
        pool = np.concatenate(pool)
        # Hard constraints the smooth surrogate only leans on: inside the area (less half the margin),
        # and every pair D_min apart (the unrefined lines always are).
        end, _ = velocity_move(positions, pool, self.cfg)
        end = np.clip(end, self.low + 0.5 * self.margin, self.high - 0.5 * self.margin)
        pool = self._to_actions(positions, end, pool[..., 3])
        end, _ = velocity_move(positions, pool, self.cfg)
        gaps = physics.pairwise_distances(end) + np.where(np.eye(len(positions), dtype=bool), np.inf, 0.0)
        apart = gaps.min(axis=(-1, -2)) >= self.cfg.min_separation + 0.1 * self.margin
        if not apart.any():  # a gathering move that cannot keep them apart: the exact penalties decide
            apart[:] = True
        scores = self.mean_rewards(positions, pool, self.eve_draws(eve[:2], self.draws))
        # Descending is free but the climb back to the track is not: charge it now.
        climb_back = self.cfg.uav_weight * np.maximum(positions[None, :, 2] - end[..., 2], 0.0).sum(-1)
        scores = scores - self.cfg.energy_weight * climb_back / self.cfg.energy_scale
        best = int(np.argmax(np.where(apart, scores, -np.inf)))
        self.last_choice = labels[best % len(labels)] + (" +adam" if best >= len(labels) else "")
        return pool[best]


__all__ = ["SampleAverageFallback"]
